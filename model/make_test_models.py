"""The small ONNX files the Rust tests load, made by our own code.

    ../p2x-venv/bin/python model/make_test_models.py   # writes onnx/testdata/context-tiny.onnx

`context-tiny.onnx`: an untrained (seeded, He-initialised) UNet of width 2 and 2 poolings
with the coarse-context input (`window` N×3×128×128, `context`
N×3×96×96, outputs `logits` and `probabilities`), 53 KB: enough for the
tests that a model's context is fed, that the backends agree on it, and
that its probabilities sum to one. Not a floor-plan predictor.
"""

from __future__ import annotations

from pathlib import Path

import torch

import nets
from export import export_onnx

HERE = Path(__file__).resolve().parent


def main() -> None:
    torch.manual_seed(5)
    model = nets.build("unet", 2, 2, context_margin=(96 - 128 // nets.CONTEXT_FACTOR) // 2)
    # variance-preserving weights: with PyTorch's default init the signal
    # fades through the layers and the context would hardly move the output
    for m in model.modules():
        if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
            torch.nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
    out = HERE.parent / "onnx" / "testdata" / "context-tiny.onnx"
    out.parent.mkdir(parents=True, exist_ok=True)
    export_onnx(model.eval(), out)
    print(f"wrote {out} ({out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
