"""ONNX export of a trained network, and a check against ONNX Runtime.

    python model/export.py --arch fpunet --width 8 --checkpoint best.pt --out fpunet.onnx

The file is self-contained (weights inside, no `.onnx.data`), takes
`window` N×3×128×128 float32 (one-hot, channel k = code k) with a dynamic
batch axis and returns `logits` N×3×128×128 (the argmax over dim 1 is the
predicted code: 0 unknown, 1 free, 2 occupied) and `probabilities`, their
softmax over dim 1 (the per-cell class probabilities).
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np
import torch

import nets

OPSET = 17


class WithProbabilities(torch.nn.Module):
    """The net's logits and their softmax over the class axis."""

    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor, *context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = self.net(x, *context)
        return logits, torch.softmax(logits, dim=1)


def export_onnx(model: torch.nn.Module, path: Path, size: int = 128, fuse: bool = True) -> None:
    """Write `model` (eval mode) to one self-contained ONNX file; with
    `fuse`, FPUNet's anisotropic blocks in their fused form (same outputs,
    fewer operations: `nets.fuse_for_inference`)."""
    model.eval()
    if fuse:
        model = nets.fuse_for_inference(copy.deepcopy(model)).eval()
    cells = model.context_cells(size) if isinstance(model, nets.UNet) else 0
    inputs = (torch.zeros(1, 3, size, size),) + ((torch.zeros(1, 3, cells, cells),) if cells else ())
    names = ["window"] + (["context"] if cells else [])
    torch.onnx.export(
        WithProbabilities(model).eval(),
        inputs,
        str(path),
        input_names=names,
        output_names=["logits", "probabilities"],
        dynamic_axes={**{n: {0: "batch"} for n in names}, "logits": {0: "batch"}, "probabilities": {0: "batch"}},
        opset_version=OPSET,
        dynamo=False,
    )
    if path.with_suffix(".onnx.data").exists() or any(path.parent.glob(path.name + ".data")):
        raise SystemExit(f"{path}: the export wrote external data; it must be one file")


def check_onnx(model: torch.nn.Module, path: Path, x: torch.Tensor, context: torch.Tensor | None = None) -> float:
    """Fraction of cells whose argmax ONNX Runtime and PyTorch agree on
    (`context`: the one-hot surroundings a context network takes)."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feed = {"window": x.numpy().astype(np.float32)}
    if context is not None:
        feed["context"] = context.numpy().astype(np.float32)
    ours = sess.run(["logits"], feed)[0].argmax(axis=1)
    model.eval()
    with torch.no_grad():
        theirs = model(x, *([] if context is None else [context])).argmax(dim=1).numpy()
    return float((ours == theirs).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", choices=["fpunet", "unet"], required=True)
    ap.add_argument("--width", type=int, required=True)
    ap.add_argument("--depth", type=int, default=4, help="levels (fpunet) or poolings (unet)")
    ap.add_argument("--context", type=int, default=0, help="context cells a side of a --context UNet (`p2x dataset --context N`; 0 = none)")
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    margin = (args.context - 128 // nets.CONTEXT_FACTOR) // 2 if args.context else 0
    model = nets.build(args.arch, args.width, args.depth, margin)
    model.load_state_dict(torch.load(args.checkpoint))
    export_onnx(model, args.out)
    hot = lambda n: torch.nn.functional.one_hot(torch.randint(0, 3, (4, n, n)), 3).permute(0, 3, 1, 2).float()  # noqa: E731
    agreement = check_onnx(model, args.out, hot(128), hot(args.context) if args.context else None)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes); argmax agreement with ONNX Runtime {agreement:.4f}")


if __name__ == "__main__":
    main()
