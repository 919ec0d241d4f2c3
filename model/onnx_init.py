"""Weights of an exported ONNX file back into a trainable network, so that
training can fine-tune from a committed model (`train.py --init FILE.onnx`).

The exporter folds each BatchNorm into the convolution before it, so the
file holds one weight and one bias per convolution. They are put back
into the network exactly for inference: the convolution takes the folded
weight, its BatchNorm becomes the folded bias. For training, each
BatchNorm's scale and shift are then set from the statistics of its
input on a few training batches (`calibrate`), so that normalising by
batch statistics again gives what the folded layer gave; the eval-mode
output is unchanged by that, exactly.

    python model/onnx_init.py --arch unet --width 8 --depth 5 --onnx model/unet5.onnx --out init.pt

writes a `best.pt`-style state dict (without calibration).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import torch

import nets

# '/net/down.0/down.0.0/down.0.0.0/Conv_output_0' -> 'down.0.0.0'
_MODULE = re.compile(r"^/net/(?:.*/)?([^/]+)/(?:Conv|ConvTranspose)(?:_\d+)?_output_0$")


def _initialisers(path: Path) -> tuple[dict[str, np.ndarray], list[tuple[str, list[str]]]]:
    import onnx
    from onnx import numpy_helper

    graph = onnx.load(str(path)).graph
    inits = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    convs = []
    for node in graph.node:
        if node.op_type not in ("Conv", "ConvTranspose"):
            continue
        weight = node.input[1]
        m = _MODULE.match(node.output[0])
        if weight.startswith("net.") and weight.endswith(".weight"):
            name = weight[len("net.") : -len(".weight")]  # an unfolded layer keeps its parameter's name
        elif m is not None:
            name = m.group(1)
        else:
            raise SystemExit(f"{path}: cannot tell which module made {node.output[0]}")
        convs.append((name, list(node.input[1:])))
    return inits, convs


def load_onnx(model: torch.nn.Module, path: Path) -> None:
    """Set `model`'s weights from the exported `path` (same arch, width and
    depth), BatchNorms as identities carrying the folded bias: exact in
    eval mode. Raises SystemExit when a layer is missing or misshapen."""
    inits, convs = _initialisers(path)
    modules = dict(model.named_modules())
    names = list(modules)
    seen = set()
    for name, inputs in convs:
        conv = modules.get(name)
        if not isinstance(conv, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
            raise SystemExit(f"{path}: {name} is not a convolution of this network")
        w = torch.from_numpy(inits[inputs[0]].copy())
        b = torch.from_numpy(inits[inputs[1]].copy()) if len(inputs) > 1 else torch.zeros(w.shape[0])
        if w.shape != conv.weight.shape:
            raise SystemExit(f"{path}: {name} has weight {tuple(w.shape)}, the network {tuple(conv.weight.shape)}")
        with torch.no_grad():
            conv.weight.copy_(w)
            if conv.bias is not None:
                conv.bias.copy_(b)
            else:
                bn = _batchnorm_after(name, modules, names)
                bn.weight.fill_(1.0)
                bn.bias.copy_(b)
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
        seen.add(name)
    missing = [n for n, m in modules.items() if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)) and n not in seen]
    if missing:
        raise SystemExit(f"{path}: no weights for {', '.join(missing)}")


def _batchnorm_after(name: str, modules: dict[str, torch.nn.Module], names: list[str]) -> torch.nn.BatchNorm2d:
    """The BatchNorm that follows the bias-free convolution `name` (its
    sibling `…k+1` in the Sequential)."""
    head, _, last = name.rpartition(".")
    bn = modules.get(f"{head}.{int(last) + 1}" if last.isdigit() else "")
    if not isinstance(bn, torch.nn.BatchNorm2d):
        raise SystemExit(f"convolution {name} has no bias and no BatchNorm after it")
    return bn


def calibrate(model: torch.nn.Module, batches: list[torch.Tensor]) -> None:
    """Give every BatchNorm (as `load_onnx` leaves it) the mean and variance
    of its input over `batches` as running statistics, and a scale and
    shift that undo them: eval-mode outputs stay the same, and train-mode
    normalisation by batch statistics starts close to them."""
    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    sums: dict[int, list[torch.Tensor]] = {id(m): [] for m in bns}

    def hook(m: torch.nn.Module, inp: tuple[torch.Tensor, ...], _out: torch.Tensor) -> None:
        x = inp[0].double()
        sums[id(m)].append(torch.stack([x.mean(dim=(0, 2, 3)), (x * x).mean(dim=(0, 2, 3))]))

    handles = [m.register_forward_hook(hook) for m in bns]
    model.eval()
    with torch.no_grad():
        for x in batches:
            model(x)
    for h in handles:
        h.remove()
    with torch.no_grad():
        for m in bns:
            s = torch.stack(sums[id(m)]).mean(dim=0)
            mean, var = s[0], (s[1] - s[0] ** 2).clamp(min=0.0)
            # eval: weight * (x - mean) / sqrt(var + eps) + bias == x + old bias
            m.bias.add_(mean.float())
            m.weight.copy_(torch.sqrt(var + m.eps).float())
            m.running_mean.copy_(mean.float())
            m.running_var.copy_(var.float())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", choices=["fpunet", "unet"], required=True)
    ap.add_argument("--width", type=int, required=True)
    ap.add_argument("--depth", type=int, default=4)
    ap.add_argument("--onnx", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    model = nets.build(args.arch, args.width, args.depth)
    load_onnx(model, args.onnx)
    torch.save(model.state_dict(), args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
