#!/usr/bin/env bash
# Retrain the built-in floor-plan model from scratch, in one command, resumable:
#   model/retrain.sh            # data set, training, export, int8
#   model/retrain.sh --resume   # continue the training from its checkpoint
# Makes kth's data set (`p2x dataset --sources kth`, seeded, three recording
# strategies, two clutter draws: 5871 / 1095 / 1518 windows for train / val /
# test; ~10 min on the 2-core machine), trains the six-level UNet of width 8
# (`--arch unet --width 8 --depth 5`, Adam at 1e-3, cosine over the wall
# time, at most 50 epochs, one CPU thread, a checkpoint every 3 min; 56 min
# here), quantises it to int8 and copies the ONNX files and their metrics
# next to this script as unet5.onnx / unet5.int8.onnx (the built-in
# models). FPUNet (`--arch fpunet`, model/fpunet.onnx) trains the same way.
# Needs the Rust toolchain, Python 3.11 and ~6 GB for the PyTorch venv
# (outside the repo).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-../p2x-venv}
DATA=$(realpath -m "${DATA:-model/runs/data-kth}")
MINUTES=${MINUTES:-70}
RESUME=()
[ "${1:-}" = "--resume" ] && RESUME=(--resume)
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/pip" install -q torch==2.15.0 numpy onnx onnxscript onnxruntime==1.31.1
[ -f "$DATA/test_y.npy" ] || cargo run --release --bin p2x -- dataset --out "$DATA" --sources kth \
    --strategies nbv,tsp,nearest --generated 60 --seed 1 --window 128 --clutter-draws 2 --per-run 32
cd model
mkdir -p runs
export OMP_NUM_THREADS=1
"$VENV/bin/python" train.py --data "$DATA" --arch unet --width 8 --depth 5 --minutes "$MINUTES" --epochs 50 \
    --crop 64 --lr 1e-3 --threads 1 --val-minutes 10 --out runs/unet5 "${RESUME[@]}" 2>&1 | tee -a runs/unet5.log
cp runs/unet5/unet.onnx unet5.onnx
cp runs/unet5/metrics.json unet5.metrics.json
"$VENV/bin/python" quantize.py --model unet5.onnx --data "$DATA" --out unet5.int8.onnx --limit 128 --json runs/unet5.int8.json
