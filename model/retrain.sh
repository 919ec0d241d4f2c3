#!/usr/bin/env bash
# Retrain FPUNet from scratch, in one command, resumable:
#   model/retrain.sh            # data set, two widths side by side, export, int8
#   model/retrain.sh --resume   # continue both trainings from their checkpoints
# Makes the data set (`p2x dataset`, seeded, every source, three recording
# strategies), trains FPUNet at widths 8 and 12 side by side for the same
# wall time (one CPU thread each, so both cores work; a checkpoint every 3
# min), keeps the width named by KEEP, quantises it to int8, and copies the
# ONNX files and their metrics next to this script. Needs the Rust
# toolchain, Python 3.11 and ~6 GB for the PyTorch venv (outside the repo).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-../p2x-venv}
DATA=$(realpath -m "${DATA:-model/runs/data}")
MINUTES=${MINUTES:-55}
WIDTHS=${WIDTHS:-"8 12"}
KEEP=${KEEP:-8}
RESUME=()
[ "${1:-}" = "--resume" ] && RESUME=(--resume)
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/pip" install -q torch==2.15.0 numpy onnx onnxscript onnxruntime==1.31.1
[ -f "$DATA/test_y.npy" ] || cargo run --release --bin p2x -- dataset --out "$DATA"
cd model
mkdir -p runs
export OMP_NUM_THREADS=1
for w in $WIDTHS; do
    "$VENV/bin/python" train.py --data "$DATA" --arch fpunet --width "$w" --minutes "$MINUTES" --epochs 50 \
        --crop 64 --lr 1e-3 --threads 1 --out "runs/fpunet-w$w" "${RESUME[@]}" >> "runs/fpunet-w$w.log" 2>&1 &
done
wait
for w in $WIDTHS; do tail -n 1 "runs/fpunet-w$w.log"; done
cp "runs/fpunet-w$KEEP/fpunet.onnx" fpunet.onnx
cp "runs/fpunet-w$KEEP/metrics.json" fpunet.metrics.json
"$VENV/bin/python" quantize.py --model fpunet.onnx --data "$DATA" --out fpunet.int8.onnx --json fpunet.int8.json
