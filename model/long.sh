#!/usr/bin/env bash
# The long training of issue 30, in pieces across sessions and machines:
#
#   model/long.sh run    # resume from model/checkpoints/unet5-long (or start it), in the background
#   model/long.sh save   # copy the run's checkpoint and best weights back there, to commit
#
# One run of 600 minutes of training (cosine over the wall time: the
# learning rate follows the whole run, not a session), fine-tuned from the
# built-in model (`--init unet5.onnx`) on kth's windows of two seeds
# (`p2x dataset --seed 1`, and `--seed 2 --split-seed 1` for more training
# windows of the same split), one CPU thread, a checkpoint every 3 min. A
# session runs it in the background for as long as it lasts; a kill loses
# at most 3 minutes, and `save` before the session ends keeps the rest
# (model/checkpoints/unet5-long: checkpoint.pt holds the weights, Adam's
# state, the data order and the RNG; best.pt the best weights by
# validation F1). `train.py --resume` then goes on exactly where it
# stopped, on any machine (`--device cuda` too). The data sets are made
# again from ../shared/data when missing (seeded: the same windows).
# Settings by environment: VENV (../p2x-venv), MINUTES (600).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=$(realpath -m "${VENV:-../p2x-venv}")
MINUTES=${MINUTES:-600}
RUN=model/runs/unet5-long
SAVED=model/checkpoints/unet5-long
D1=model/runs/data-kth
D2=model/runs/data-kth-s2
case "${1:-}" in
    run)
        [ -x "$VENV/bin/python" ] || { echo "no training venv at $VENV (model/retrain.sh makes it)" >&2; exit 1; }
        mkdir -p "$RUN"
        if [ ! -f "$RUN/checkpoint.pt" ] && [ -f "$SAVED/checkpoint.pt" ]; then
            cp "$SAVED/checkpoint.pt" "$SAVED/best.pt" "$RUN/"
        fi
        common=(dataset --sources kth --strategies nbv,tsp,nearest --generated 60 --window 128 --clutter-draws 2 --per-run 32)
        [ -f "$D1/test_y.npy" ] || cargo run --release --bin p2x -- "${common[@]}" --out "$D1" --seed 1
        [ -f "$D2/train_y.npy" ] || cargo run --release --bin p2x -- "${common[@]}" --out "$D2" --seed 2 --split-seed 1
        cd model
        export OMP_NUM_THREADS=1
        nohup "$VENV/bin/python" -u train.py --data "../$D1" --more-train "../$D2" --arch unet --width 8 --depth 5 \
            --init unet5.onnx --minutes "$MINUTES" --epochs 100000 --crop 64 --lr 3e-4 --threads 1 --val-minutes 10 \
            --checkpoint-minutes 3 --out "../$RUN" --resume >> "../$RUN.log" 2>&1 &
        echo "training in the background (pid $!), log: $RUN.log"
        ;;
    save)
        [ -f "$RUN/checkpoint.pt" ] || { echo "no $RUN/checkpoint.pt yet" >&2; exit 1; }
        mkdir -p "$SAVED"
        cp "$RUN/checkpoint.pt" "$RUN/best.pt" "$SAVED/"
        grep -E "val wall F1|resumed|time up" "$RUN.log" | tail -3
        echo "saved to $SAVED: commit it"
        ;;
    *)
        echo "usage: model/long.sh run|save" >&2
        exit 2
        ;;
esac
