"""Give a committed ONNX model per-cell probabilities: a `Softmax` over the
class axis of `logits`, as a second output `probabilities` (N×3×S×S,
0 unknown, 1 free, 2 occupied), the graph otherwise untouched (so the
argmax, and everything planned on it, stays the same). New exports
(`export.py`) have the output already; this brings the files trained before.

    python model/probabilities.py model/unet5.onnx model/unet5.int8.onnx model/fpunet.onnx model/unet.onnx

Then checks each file in ONNX Runtime: the probabilities sum to 1 per cell
and their argmax is the logits'.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import onnx
from onnx import helper

OUTPUT = "probabilities"


def add_probabilities(path: Path) -> bool:
    """Add the output to the model at `path` in place; False when it has it."""
    model = onnx.load(str(path))
    graph = model.graph
    if any(o.name == OUTPUT for o in graph.output):
        return False
    logits = next(o for o in graph.output if o.name == "logits")
    graph.node.append(helper.make_node("Softmax", ["logits"], [OUTPUT], name="probabilities_softmax", axis=1))
    out = onnx.ValueInfoProto()
    out.CopyFrom(logits)
    out.name = OUTPUT
    graph.output.append(out)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return True


def check(path: Path) -> tuple[float, float]:
    """(largest |sum − 1| over cells, argmax agreement with the logits) on random windows."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    codes = np.random.default_rng(1).integers(0, 3, (4, 128, 128))
    x = np.eye(3, dtype=np.float32)[codes].transpose(0, 3, 1, 2).copy()
    logits, probs = sess.run(["logits", OUTPUT], {"window": x})
    return float(np.abs(probs.sum(axis=1) - 1).max()), float((probs.argmax(axis=1) == logits.argmax(axis=1)).mean())


def main() -> None:
    for arg in sys.argv[1:]:
        path = Path(arg)
        added = add_probabilities(path)
        worst, agree = check(path)
        print(f"{path}: {'added' if added else 'had'} `{OUTPUT}`; |sum - 1| <= {worst:.2e}, argmax agreement {agree:.4f}")


if __name__ == "__main__":
    main()
