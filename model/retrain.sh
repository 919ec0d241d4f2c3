#!/usr/bin/env bash
# Retrain FPUNet and the UNet baseline from scratch, in one command:
#   model/retrain.sh
# Makes the data set (`p2x dataset`, seeded), trains both networks side by
# side (one CPU thread each, fixed seeds), exports and checks them, and copies
# the ONNX files and their metrics next to this script. Needs the Rust
# toolchain, Python 3.11 and ~6 GB for the PyTorch venv (outside the repo).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-../p2x-venv}
DATA=$(realpath -m "${DATA:-model/runs/data}")
EPOCHS=${EPOCHS:-5}
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/pip" install -q torch==2.15.0 numpy onnx onnxscript onnxruntime==1.31.1
[ -f "$DATA/test_y.npy" ] || cargo run --release --bin p2x -- dataset --out "$DATA"
cd model
mkdir -p runs
export OMP_NUM_THREADS=1
"$VENV/bin/python" train.py --data "$DATA" --arch fpunet --width 8 --epochs "$EPOCHS" --crop 64 --threads 1 --out runs/fpunet > runs/fpunet.log 2>&1 &
"$VENV/bin/python" train.py --data "$DATA" --arch unet --width 14 --epochs "$EPOCHS" --crop 64 --threads 1 --out runs/unet > runs/unet.log 2>&1 &
wait
for arch in fpunet unet; do
    tail -n 1 "runs/$arch.log"
    cp "runs/$arch/$arch.onnx" "$arch.onnx"
    cp "runs/$arch/metrics.json" "$arch.metrics.json"
done
