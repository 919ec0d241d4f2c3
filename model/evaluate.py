"""Table I scores of an exported model on a `p2x dataset` split, in Python.

    python model/evaluate.py --data DIR --model model/fpunet.onnx [--split test]

Runs the ONNX file through ONNX Runtime (the same library `p2x predict-eval`
loads), so the two give the same counts; with `--checkpoint` it scores the
PyTorch checkpoint instead.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from metrics import WallCounts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="test", choices=["train", "val", "test", "test_extra"])
    ap.add_argument("--model", type=Path, help="ONNX file")
    ap.add_argument("--checkpoint", type=Path, help="PyTorch state dict (with --arch, --width)")
    ap.add_argument("--arch", default="fpunet")
    ap.add_argument("--width", type=int, default=8)
    ap.add_argument("--depth", type=int, default=4, help="levels (fpunet) or poolings (unet)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    x = np.load(args.data / f"{args.split}_x.npy")
    y = np.load(args.data / f"{args.split}_y.npy")
    if args.model:
        import onnxruntime as ort

        sess = ort.InferenceSession(str(args.model), providers=["CPUExecutionProvider"])
        run = lambda batch: sess.run(None, {sess.get_inputs()[0].name: batch})[0]  # noqa: E731
    elif args.checkpoint:
        import torch

        import nets

        model = nets.build(args.arch, args.width, args.depth)
        model.load_state_dict(torch.load(args.checkpoint))
        model.eval()

        def run(batch: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return model(torch.from_numpy(batch)).numpy()
    else:
        raise SystemExit("give --model FILE.onnx or --checkpoint FILE.pt")
    counts = WallCounts()
    for i in range(0, len(x), args.batch):
        codes = x[i : i + args.batch]
        onehot = np.eye(3, dtype=np.float32)[codes].transpose(0, 3, 1, 2).copy()
        pred = run(onehot).argmax(axis=1)
        counts.add(codes, y[i : i + args.batch], pred)
    report = counts.report()
    report["windows"] = int(len(x))
    for key in ("unknown_cells", "whole_window"):
        s = report[key]
        print(f"{key:<14} precision {s['precision']:.3f}  recall {s['recall']:.3f}  F1 {s['f1']:.3f}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
