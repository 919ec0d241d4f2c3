"""Tune the wall decision of an FPUNet ONNX model on the validation split.

    python model/calibrate.py --model model/fpunet.onnx --data DIR --out model/fpunet.onnx

The network's argmax calls a cell a wall when the occupied logit beats the
other two. Trained with class weights, that rule need not give the best
wall F1 on the cells that matter (unknown in the input): a model can be
precise and miss walls. This script finds the bias `b` added to the
occupied logit that maximises the unknown-cell wall F1 on the validation
split (never the test split), and writes the model with that bias as one
`Add` node on its `logits` output, so every consumer (p2x's Rust side,
tract, ONNX Runtime) decides the same way. The scores before and after,
on the validation windows used, go to `--json`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnx import helper, numpy_helper

UNKNOWN, OCCUPIED = 0, 2


def margins(model: Path, x: np.ndarray, batch: int, threads: int) -> np.ndarray:
    """Per cell, the occupied logit minus the larger of the other two."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    sess = ort.InferenceSession(str(model), opts, providers=["CPUExecutionProvider"])
    out = np.empty(x.shape, dtype=np.float32)
    for i in range(0, len(x), batch):
        codes = x[i : i + batch]
        onehot = np.eye(3, dtype=np.float32)[codes].transpose(0, 3, 1, 2)
        logits = sess.run(["logits"], {"window": onehot})[0]
        out[i : i + batch] = logits[:, OCCUPIED] - np.maximum(logits[:, 0], logits[:, 1])
    return out


def f1_by_bias(margin: np.ndarray, wall: np.ndarray, biases: np.ndarray) -> list[dict]:
    """Wall precision, recall and F1 when a cell is a wall iff margin + b > 0."""
    pos = np.sort(margin[wall])
    neg = np.sort(margin[~wall])
    rows = []
    for b in biases:
        tp = len(pos) - np.searchsorted(pos, -b, side="right")
        fp = len(neg) - np.searchsorted(neg, -b, side="right")
        fn = len(pos) - tp
        p = tp / (tp + fp) if tp + fp else 0.0
        r = tp / (tp + fn) if tp + fn else 0.0
        rows.append({"bias": float(b), "precision": p, "recall": r, "f1": 2 * p * r / (p + r) if p + r else 0.0})
    return rows


def with_bias(model: onnx.ModelProto, bias: float) -> onnx.ModelProto:
    """`model` with `bias` added to the occupied plane of its `logits`."""
    graph = model.graph
    (out,) = [o for o in graph.output if o.name == "logits"]
    for node in graph.node:
        node.output[:] = ["logits_raw" if n == "logits" else n for n in node.output]
        node.input[:] = ["logits_raw" if n == "logits" else n for n in node.input]
    graph.initializer.append(numpy_helper.from_array(np.array([0.0, 0.0, bias], dtype=np.float32).reshape(1, 3, 1, 1), "occupied_bias"))
    graph.node.append(helper.make_node("Add", ["logits_raw", "occupied_bias"], ["logits"], name="occupied_bias_add"))
    out.name = "logits"
    return model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True, help="a `p2x dataset` directory")
    ap.add_argument("--out", type=Path, required=True, help="the calibrated model (may be --model itself)")
    ap.add_argument("--limit", type=int, default=1024, help="validation windows used (seeded choice; 0 = all)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write the scores here")
    args = ap.parse_args()

    proto = onnx.load(str(args.model))
    if any(n.name == "occupied_bias_add" for n in proto.graph.node):
        raise SystemExit(f"{args.model} is calibrated already")
    x = np.load(args.data / "val_x.npy")
    y = np.load(args.data / "val_y.npy")
    if args.limit and len(x) > args.limit:
        keep = np.sort(np.random.default_rng(args.seed).choice(len(x), args.limit, replace=False))
        x, y = x[keep], y[keep]
    margin = margins(args.model, x, 16, args.threads)
    hidden = x == UNKNOWN
    wall = y == OCCUPIED
    biases = np.round(np.arange(-2.0, 4.0001, 0.05), 2)
    unknown = f1_by_bias(margin[hidden], wall[hidden], biases)
    best = max(unknown, key=lambda r: r["f1"])
    zero = next(r for r in unknown if r["bias"] == 0.0)
    whole = f1_by_bias(margin.ravel(), wall.ravel(), np.array([0.0, best["bias"]]))
    print(f"{args.model}: {len(x)} validation windows")
    print(f"  argmax:    unknown-cell wall P {zero['precision']:.3f} R {zero['recall']:.3f} F1 {zero['f1']:.3f}, whole F1 {whole[0]['f1']:.3f}")
    print(f"  bias {best['bias']:+.2f}: unknown-cell wall P {best['precision']:.3f} R {best['recall']:.3f} F1 {best['f1']:.3f}, whole F1 {whole[1]['f1']:.3f}")
    onnx.checker.check_model(with_bias(proto, best["bias"]))
    tmp = args.out.with_suffix(".tmp")
    onnx.save(proto, str(tmp))
    tmp.replace(args.out)
    if args.json:
        report = {"model": str(args.model), "windows": len(x), "bias": best["bias"], "argmax": {"unknown_cells": zero, "whole_window": whole[0]},
                  "calibrated": {"unknown_cells": best, "whole_window": whole[1]}, "curve": unknown}
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
