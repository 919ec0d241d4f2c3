"""int8 quantisation of an exported FPUNet, and what it costs and wins.

    python model/quantize.py --model model/unet5.onnx --data DIR --out model/unet5.int8.onnx [--json OUT]

Static quantisation with ONNX Runtime's tools (QDQ format, per-channel int8
weights, uint8 activations calibrated on `--calibration` windows of the
`train` split), then, for the float and the int8 file: the wall scores of
Table I on `--split` (unknown cells and whole window), the argmax agreement
of int8 with float on those windows, and the time per window at batch 16 for
each graph optimisation level and 1 and 2 intra-op threads.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
from onnxruntime.quantization.shape_inference import quant_pre_process

from metrics import WallCounts


def one_hot(codes: np.ndarray) -> np.ndarray:
    """N×H×W codes → N×3×H×W float32 one-hot."""
    return np.eye(3, dtype=np.float32)[codes].transpose(0, 3, 1, 2).copy()


class Windows(CalibrationDataReader):
    """Calibration batches of one-hot windows."""

    def __init__(self, x: np.ndarray, batch: int = 8) -> None:
        self.batches = [one_hot(x[i : i + batch]) for i in range(0, len(x), batch)]

    def get_next(self) -> dict | None:
        return {"window": self.batches.pop()} if self.batches else None


LEVELS = {
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}


def session(path: Path, threads: int, level: str = "all") -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = LEVELS[level]
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def argmax_codes(sess: ort.InferenceSession, x: np.ndarray, batch: int = 16) -> np.ndarray:
    return np.concatenate([sess.run(None, {"window": one_hot(x[i : i + batch])})[0].argmax(axis=1).astype(np.uint8) for i in range(0, len(x), batch)])


def ms_per_window(sess: ort.InferenceSession, x: np.ndarray, batch: int = 16, reps: int = 5) -> float:
    feed = {"window": one_hot(x[:batch])}
    sess.run(None, feed)
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        sess.run(None, feed)
        times.append(time.perf_counter() - t)
    return float(np.median(times)) * 1000 / batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, required=True, help="the float ONNX file")
    ap.add_argument("--data", type=Path, required=True, help="a `p2x dataset` directory")
    ap.add_argument("--out", type=Path, required=True, help="the int8 ONNX file to write")
    ap.add_argument("--split", default="test")
    ap.add_argument("--calibration", type=int, default=256, help="training windows to calibrate on")
    ap.add_argument("--limit", type=int, default=0, help="score on at most this many windows (0 = all)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    train_x = np.load(args.data / "train_x.npy", mmap_mode="r")
    pick = np.random.default_rng(1).choice(len(train_x), size=min(args.calibration, len(train_x)), replace=False)
    prepped = args.out.with_suffix(".prep.onnx")
    quant_pre_process(str(args.model), str(prepped), skip_symbolic_shape=True)
    quantize_static(
        str(prepped),
        str(args.out),
        Windows(np.asarray(train_x[np.sort(pick)])),
        quant_format=QuantFormat.QDQ,
        per_channel=True,
        weight_type=QuantType.QInt8,
        activation_type=QuantType.QUInt8,
        # the probabilities stay a float softmax of the dequantized logits
        nodes_to_exclude=[n.name for n in onnx.load(str(prepped)).graph.node if n.op_type == "Softmax"],
    )
    prepped.unlink()
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes; float {args.model.stat().st_size})", flush=True)

    x = np.load(args.data / f"{args.split}_x.npy")
    y = np.load(args.data / f"{args.split}_y.npy")
    if args.limit:
        x, y = x[: args.limit], y[: args.limit]
    report: dict = {"split": args.split, "windows": int(len(x)), "models": {}}
    preds = {}
    for name, path in (("float", args.model), ("int8", args.out)):
        preds[name] = argmax_codes(session(path, 2), x)
        counts = WallCounts()
        counts.add(x, y, preds[name])
        timing = {f"{level}_{t}t": ms_per_window(session(path, t, level), x) for level in LEVELS for t in (1, 2)}
        report["models"][name] = {"file": path.name, "bytes": path.stat().st_size, "scores": counts.report(), "ms_per_window_batch16": timing}
        s = counts.report()
        print(f"{name}: wall F1 {s['unknown_cells']['f1']:.4f} (unknown cells) {s['whole_window']['f1']:.4f} (whole window); ms/window {timing}", flush=True)
    agree = float((preds["float"] == preds["int8"]).mean())
    hidden = x == 0
    report["argmax_agreement"] = {"all_cells": agree, "unknown_cells": float((preds["float"] == preds["int8"])[hidden].mean())}
    print(f"int8 argmax = float argmax on {agree:.4%} of cells", flush=True)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
