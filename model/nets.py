"""FPUNet and the plain UNet baseline (PyTorch).

Both take a one-hot 3×128×128 window (channel k = cells with code k: 0
unknown, 1 free, 2 occupied) and return 3-class logits in the same code order,
so the argmax is the predicted code.

FPUNet follows the paper (Sec. II-A): a UNet++ backbone (nested, dense skip
pathways) with deep supervision, whose blocks carry an anisotropic
convolution: 1×k and k×1 kernels for k in {3, 5, 7}, mixed per pixel by
learned softmax weights, added back residually. `width` sets the channels of
the first level (level i has width·2^i); the paper's model is far wider.
"""

from __future__ import annotations

import torch
from torch import nn

KERNELS = (3, 5, 7)


def softmax_channels(x: torch.Tensor) -> torch.Tensor:
    """Softmax over dim 1, written out so it exports as plain element-wise
    ONNX ops (tract runs those much faster than its channel Softmax)."""
    e = torch.exp(x - x.amax(dim=1, keepdim=True))
    return e / e.sum(dim=1, keepdim=True)


class AnisotropicConv(nn.Module):
    """Unidirectional kernels of several sizes, mixed per pixel.

    Branches: 1×k and k×1 convolutions for every k in `KERNELS`. A 1×1
    convolution predicts one weight per branch and pixel (softmax over the
    branches); the mixture is added to the input (residual)."""

    def __init__(self, channels: int):
        super().__init__()
        branches = []
        for k in KERNELS:
            branches.append(nn.Conv2d(channels, channels, (1, k), padding=(0, k // 2), bias=False))
            branches.append(nn.Conv2d(channels, channels, (k, 1), padding=(k // 2, 0), bias=False))
        self.branches = nn.ModuleList(branches)
        self.gate = nn.Conv2d(channels, len(branches), 1)
        self.norm = nn.BatchNorm2d(channels)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        w = softmax_channels(self.gate(x))
        mix = sum(w[:, i : i + 1] * b(x) for i, b in enumerate(self.branches))
        return self.act(self.norm(x + mix))


class FusedAnisotropicConv(nn.Module):
    """The same function as an `AnisotropicConv`, in fewer operations for
    inference: the three 1×k kernels zero-padded to 1×7 and stacked into one
    convolution, the k×1 ones likewise, and the softmax mixture as one
    multiply and one sum over a branch axis (two convolutions, one Mul and
    one ReduceSum in ONNX instead of six, six and five)."""

    def __init__(self, a: AnisotropicConv):
        super().__init__()
        c, kmax, nk = a.norm.num_features, max(KERNELS), len(KERNELS)
        self.channels = c
        self.h = nn.Conv2d(c, c * nk, (1, kmax), padding=(0, kmax // 2), bias=False)
        self.v = nn.Conv2d(c, c * nk, (kmax, 1), padding=(kmax // 2, 0), bias=False)
        self.gate = nn.Conv2d(c, 2 * nk, 1)
        # branch order here: all 1×k, then all k×1
        order = [2 * j for j in range(nk)] + [2 * j + 1 for j in range(nk)]
        with torch.no_grad():
            self.h.weight.zero_()
            self.v.weight.zero_()
            for j, k in enumerate(KERNELS):
                off = (kmax - k) // 2
                self.h.weight[j * c : (j + 1) * c, :, :, off : off + k] = a.branches[2 * j].weight
                self.v.weight[j * c : (j + 1) * c, :, off : off + k, :] = a.branches[2 * j + 1].weight
            self.gate.weight.copy_(a.gate.weight[order])
            self.gate.bias.copy_(a.gate.bias[order])
        self.norm, self.act = a.norm, a.act

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        w = softmax_channels(self.gate(x))
        n, _, hh, ww = x.shape
        branches = torch.cat([self.h(x), self.v(x)], dim=1).reshape(n, w.shape[1], self.channels, hh, ww)
        mix = (branches * w.unsqueeze(2)).sum(dim=1)
        return self.act(self.norm(x + mix))


def fuse_for_inference(model: nn.Module) -> nn.Module:
    """Replace every anisotropic block by its fused form, in place (same
    outputs to float rounding; for export, not for training)."""
    for m in model.modules():
        if isinstance(m, FpBlock) and isinstance(m.aniso, AnisotropicConv):
            m.aniso = FusedAnisotropicConv(m.aniso)
    return model


def conv_bn_relu(cin: int, cout: int, dilation: int = 1) -> nn.Sequential:
    """3×3 convolution (dilated by `dilation`), batch norm, ReLU."""
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=dilation, dilation=dilation, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


CONTEXT_FACTOR = 4  # map cells per side of a context cell (`p2x dataset --context`)
CONTEXT_LEVEL = 2  # UNet level (poolings) whose cells are context cells: 2² = CONTEXT_FACTOR


class ContextBranch(nn.Module):
    """The coarse surroundings of a window (`p2x dataset --context`: cells of
    4 × 4 map cells, the window in the middle, `margin` context cells beyond
    it each side) through dilated 3×3 convolutions (dilations 1, 2, 4, 8: a
    reach of 31 context cells, 24.8 m), then cut to the window's own context
    cells, one per cell of the UNet's level 2."""

    def __init__(self, margin: int, width: int = 16):
        super().__init__()
        self.margin = margin
        self.width = width
        self.convs = nn.Sequential(conv_bn_relu(3, width), *(conv_bn_relu(width, width, d) for d in (2, 4, 8)))

    def forward(self, c: torch.Tensor) -> torch.Tensor:
        f = self.convs(c)
        m = self.margin
        return f[:, :, m : f.shape[2] - m, m : f.shape[3] - m]


class FpBlock(nn.Module):
    """FPUNet node: a 3×3 convolution to `cout`, then an anisotropic block."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = conv_bn_relu(cin, cout)
        self.aniso = AnisotropicConv(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.aniso(self.conv(x))


class UNetBlock(nn.Sequential):
    """Plain UNet node: two 3×3 convolutions."""

    def __init__(self, cin: int, cout: int):
        super().__init__(conv_bn_relu(cin, cout), conv_bn_relu(cout, cout))


class FPUNet(nn.Module):
    """UNet++ of `depth` levels with FpBlock nodes and deep supervision.

    Node X[i][j] (level i, j-th on its skip path) sees X[i][0..j] and the
    upsampled X[i+1][j-1]. Heads on X[0][1..depth-1]; in training all head
    logits are returned (deep supervision), in eval mode their mean."""

    def __init__(self, width: int = 8, depth: int = 4, classes: int = 3):
        super().__init__()
        ch = [width * 2**i for i in range(depth)]
        self.depth = depth
        self.pool = nn.MaxPool2d(2)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.nodes = nn.ModuleDict()
        for i in range(depth):
            self.nodes[f"{i}_0"] = FpBlock(3 if i == 0 else ch[i - 1], ch[i])
        for j in range(1, depth):
            for i in range(depth - j):
                self.nodes[f"{i}_{j}"] = FpBlock(ch[i] * j + ch[i + 1], ch[i])
        self.heads = nn.ModuleList(nn.Conv2d(ch[0], classes, 1) for _ in range(1, depth))

    def forward(self, x: torch.Tensor):
        grid: dict[tuple[int, int], torch.Tensor] = {}
        for i in range(self.depth):
            grid[(i, 0)] = self.nodes[f"{i}_0"](x if i == 0 else self.pool(grid[(i - 1, 0)]))
        for j in range(1, self.depth):
            for i in range(self.depth - j):
                inputs = [grid[(i, k)] for k in range(j)] + [self.up(grid[(i + 1, j - 1)])]
                grid[(i, j)] = self.nodes[f"{i}_{j}"](torch.cat(inputs, dim=1))
        outs = [h(grid[(0, j)]) for j, h in zip(range(1, self.depth), self.heads)]
        if self.training:
            return outs
        return torch.stack(outs).mean(dim=0)


class UNet(nn.Module):
    """Plain 4-level UNet (Ronneberger 2015) with batch norm: the baseline.
    With `context_margin` > 0 it takes a second input, the window's coarse
    surroundings ([`ContextBranch`]), joined to the input of level 2."""

    def __init__(self, width: int = 16, depth: int = 4, classes: int = 3, context_margin: int = 0):
        super().__init__()
        ch = [width * 2**i for i in range(depth + 1)]
        self.context = ContextBranch(context_margin) if context_margin > 0 else None
        if self.context is not None and depth < CONTEXT_LEVEL:
            raise ValueError(f"a context input needs at least {CONTEXT_LEVEL} poolings, got depth {depth}")
        extra = [self.context.width if self.context is not None and i == CONTEXT_LEVEL else 0 for i in range(depth + 1)]
        self.down = nn.ModuleList(UNetBlock((3 if i == 0 else ch[i - 1]) + extra[i], ch[i]) for i in range(depth + 1))
        self.upconv = nn.ModuleList(nn.ConvTranspose2d(ch[i + 1], ch[i], 2, stride=2) for i in range(depth))
        self.upblock = nn.ModuleList(UNetBlock(2 * ch[i], ch[i]) for i in range(depth))
        self.pool = nn.MaxPool2d(2)
        self.head = nn.Conv2d(ch[0], classes, 1)

    def context_cells(self, size: int) -> int:
        """Side of the context input for a `size`-cell window (0: none)."""
        return size // CONTEXT_FACTOR + 2 * self.context.margin if self.context is not None else 0

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None):
        skips = []
        for i, block in enumerate(self.down):
            x = x if i == 0 else self.pool(x)
            if self.context is not None and i == CONTEXT_LEVEL:
                if context is None:
                    raise ValueError("this network takes a context input")
                x = torch.cat([x, self.context(context)], dim=1)
            x = block(x)
            skips.append(x)
        x = skips.pop()
        for i in reversed(range(len(self.upconv))):
            x = self.upblock[i](torch.cat([skips[i], self.upconv[i](x)], dim=1))
        out = self.head(x)
        return [out] if self.training else out


def init_context_from(model: "UNet", plain: dict[str, torch.Tensor]) -> str:
    """Start a context UNet from a plain UNet's weights (`best.pt` of the
    same width and depth): every tensor copied, the convolution that joins
    the context widened with zero weights for its channels, so the network
    starts as the plain one exactly (whatever the context); the context
    branch starts fresh. Returns the widened tensor's name; raises
    SystemExit when the weights do not fit."""
    if model.context is None:
        raise SystemExit("init_context_from needs a context UNet")
    own = model.state_dict()
    widened = None
    for name, tensor in plain.items():
        if name not in own:
            raise SystemExit(f"the plain weights have {name}, which the context network lacks")
        target = own[name]
        if target.shape == tensor.shape:
            target.copy_(tensor)
        elif target.dim() == 4 and target.shape[0] == tensor.shape[0] and target.shape[1] > tensor.shape[1] and target.shape[2:] == tensor.shape[2:]:
            target.zero_()
            target[:, : tensor.shape[1]] = tensor  # the context's channels come last
            widened = name
        else:
            raise SystemExit(f"{name}: {tuple(tensor.shape)} does not fit {tuple(target.shape)}")
    missing = [n for n in own if n not in plain and not n.startswith("context.")]
    if missing or widened is None:
        raise SystemExit(f"the plain weights lack {missing[:3]} or have no layer to widen")
    model.load_state_dict(own)
    return widened


def build(arch: str, width: int, depth: int = 4, context_margin: int = 0) -> nn.Module:
    """The network named `arch` ("fpunet" or "unet") at `width` and `depth`
    (FPUNet: `depth` levels; UNet: `depth` poolings, so `depth + 1` levels;
    4 for the committed models); a UNet with `context_margin` > 0 takes the
    window's coarse surroundings too."""
    if arch == "fpunet":
        if context_margin:
            raise ValueError("only the UNet takes a context input")
        return FPUNet(width=width, depth=depth)
    if arch == "unet":
        return UNet(width=width, depth=depth, context_margin=context_margin)
    raise ValueError(f"unknown architecture {arch!r} (fpunet, unet)")


def count_params(model: nn.Module) -> int:
    """Trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def count_macs(model: nn.Module, size: int = 128) -> int:
    """Multiply-accumulates of one forward pass on a 1×3×size×size input,
    counted over convolutions (incl. transposed) by forward hooks."""
    total = 0

    def hook(m: nn.Module, _inp, out: torch.Tensor) -> None:
        nonlocal total
        kh, kw = m.kernel_size
        per_out = (m.in_channels // m.groups) * kh * kw
        if isinstance(m, nn.ConvTranspose2d):
            per_out //= m.stride[0] * m.stride[1]  # each output sees k²/s² taps
        total += out.numel() * per_out

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d))]
    was_training = model.training
    model.eval()
    with torch.no_grad():
        cells = model.context_cells(size) if isinstance(model, UNet) else 0
        model(torch.zeros(1, 3, size, size), *([torch.zeros(1, 3, cells, cells)] if cells else []))
    model.train(was_training)
    for h in handles:
        h.remove()
    return total
