"""Train FPUNet or the UNet baseline on a `p2x dataset` directory.

    python model/train.py --data DIR --arch fpunet --width 8 --epochs 6 --out model/runs/fpunet
    python model/train.py ... --minutes 90 --resume      # a time budget; continue a stopped run

Weighted cross-entropy (unknown 0.2, free 0.2, occupied 0.6), with each cell
that is unknown in the input weighted `--unknown-weight` times more (Algorithm
1 copies the observed cells anyway, so those are the cells that matter).
Adam at lr 2e-4 with cosine annealing (over the steps of `--epochs`, or over
the wall time of `--minutes`), random 90° rotations and flips, deep
supervision (the mean loss over FPUNet's heads). The validation split is
scored (wall F1 over the cells unknown in the input) after every epoch and
every `--val-minutes`, and the best model kept. A checkpoint (model,
optimiser, schedule, data order and RNG) is written atomically every
`--checkpoint-minutes`; `--resume` continues from it. At the end the best
model is scored on the test split, exported to ONNX and checked against ONNX
Runtime; everything measured goes to `metrics.json` in `--out`.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

import nets
import onnx_init
from export import export_onnx, check_onnx
from metrics import WallCounts

CLASS_WEIGHTS = (0.2, 0.2, 0.6)  # by code: unknown, free, occupied
CALIBRATION_BATCHES = 8  # training batches that set the BatchNorm statistics of an --init .onnx model


def load_split(data: Path, split: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs and labels of one split as uint8 N×H×W tensors."""
    x = np.load(data / f"{split}_x.npy")
    y = np.load(data / f"{split}_y.npy")
    if x.shape != y.shape or x.ndim != 3 or x.dtype != np.uint8:
        raise SystemExit(f"{data}: {split} inputs {x.shape} {x.dtype} and labels {y.shape} do not match")
    if x.max(initial=0) > 2 or y.max(initial=0) > 2:
        raise SystemExit(f"{data}: {split} holds codes above 2 (0 unknown, 1 free, 2 occupied)")
    return torch.from_numpy(x), torch.from_numpy(y)


def load_context(data: Path, split: str, n: int, size: int) -> torch.Tensor:
    """The coarse surroundings of one split's inputs (`p2x dataset --context`:
    `<split>_c.npy`, uint8 N×C×C) as a uint8 tensor, checked against the
    inputs' count and the window of `size` cells in their middle."""
    path = data / f"{split}_c.npy"
    if not path.is_file():
        raise SystemExit(f"{path}: missing (--context needs a set made by `p2x dataset --context N`)")
    c = np.load(path)
    if c.ndim != 3 or c.shape[0] != n or c.shape[1] != c.shape[2] or c.dtype != np.uint8 or c.max(initial=0) > 2:
        raise SystemExit(f"{path}: {c.shape} {c.dtype} is not N×C×C codes for {n} windows")
    inner = size // nets.CONTEXT_FACTOR
    if c.shape[1] < inner or (c.shape[1] - inner) % 2:
        raise SystemExit(f"{path}: {c.shape[1]} context cells cannot hold the {size}-cell window in the middle")
    return torch.from_numpy(c)


def one_hot(codes: torch.Tensor) -> torch.Tensor:
    """N×H×W codes → N×3×H×W float one-hot (channel k = code k)."""
    return F.one_hot(codes.long(), 3).permute(0, 3, 1, 2).float()


def augment(x: torch.Tensor, y: torch.Tensor, gen: torch.Generator, crop: int) -> tuple[torch.Tensor, torch.Tensor]:
    """A random one of the 8 rotations/flips per sample, and a random
    `crop`×`crop` part of it (the networks are fully convolutional: trained
    on crops, they run on whole windows)."""
    xs, ys = [], []
    size = x.shape[-1]
    for a, b in zip(x, y):
        if crop < size:
            r, c = (int(v) for v in torch.randint(0, size - crop + 1, (2,), generator=gen))
            a, b = a[r : r + crop, c : c + crop], b[r : r + crop, c : c + crop]
        k = int(torch.randint(0, 4, (1,), generator=gen))
        a, b = torch.rot90(a, k, (0, 1)), torch.rot90(b, k, (0, 1))
        if int(torch.randint(0, 2, (1,), generator=gen)):
            a, b = a.flip(1), b.flip(1)
        xs.append(a)
        ys.append(b)
    return torch.stack(xs), torch.stack(ys)


def augment_with_context(
    x: torch.Tensor, y: torch.Tensor, ctx: torch.Tensor, gen: torch.Generator, crop: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """[`augment`] with each window's coarse surroundings: the crop starts on
    a context cell's edge, its context is cut around it with the same margin
    (so the two stay concentric and the network's margin fits every crop),
    and both turn and flip together."""
    f = nets.CONTEXT_FACTOR
    size, cells = x.shape[-1], ctx.shape[-1]
    margin = (cells - size // f) // 2
    xs, ys, cs = [], [], []
    for a, b, c in zip(x, y, ctx):
        if crop < size:
            r, q = (f * int(v) for v in torch.randint(0, (size - crop) // f + 1, (2,), generator=gen))
            a, b = a[r : r + crop, q : q + crop], b[r : r + crop, q : q + crop]
            c = c[r // f : r // f + crop // f + 2 * margin, q // f : q // f + crop // f + 2 * margin]
        k = int(torch.randint(0, 4, (1,), generator=gen))
        a, b, c = (torch.rot90(t, k, (0, 1)) for t in (a, b, c))
        if int(torch.randint(0, 2, (1,), generator=gen)):
            a, b, c = a.flip(1), b.flip(1), c.flip(1)
        xs.append(a)
        ys.append(b)
        cs.append(c)
    return torch.stack(xs), torch.stack(ys), torch.stack(cs)


@torch.no_grad()
def predict(model: torch.nn.Module, x: torch.Tensor, ctx: torch.Tensor | None = None, batch: int = 64) -> torch.Tensor:
    """Argmax codes for N×H×W inputs (on the CPU), with their coarse
    surroundings `ctx` for a context network, inferred on the model's device."""
    model.eval()
    device = next(model.parameters()).device
    out = []
    for i in range(0, len(x), batch):
        extra = [] if ctx is None else [one_hot(ctx[i : i + batch]).to(device)]
        out.append(model(one_hot(x[i : i + batch]).to(device), *extra).argmax(dim=1).to(torch.uint8).cpu())
    return torch.cat(out)


def score(model: torch.nn.Module, x: torch.Tensor, y: torch.Tensor, ctx: torch.Tensor | None = None) -> dict:
    """Table I scores of `model` on (x, y)."""
    counts = WallCounts()
    counts.add(x.numpy(), y.numpy(), predict(model, x, ctx).numpy())
    return counts.report()


def weighted_loss(outs: list[torch.Tensor], x: torch.Tensor, y: torch.Tensor, class_w: torch.Tensor, unknown_w: float) -> torch.Tensor:
    """Mean over FPUNet's heads of the class- and cell-weighted cross-entropy:
    a cell unknown in the input `x` weighs `unknown_w` times more."""
    target = y.long()
    cell_w = torch.where(x == 0, unknown_w, 1.0) * class_w[target]
    norm = cell_w.sum().clamp_min(1e-9)
    return sum((F.cross_entropy(o, target, reduction="none") * cell_w).sum() / norm for o in outs) / len(outs)


def save_atomic(state: dict, path: Path) -> None:
    """torch.save to a temporary file, then rename (a kill never leaves half a file)."""
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="a `p2x dataset` directory (its val and test splits are the ones scored)")
    ap.add_argument("--more-train", type=Path, nargs="*", default=[], help="more `p2x dataset` directories whose train split is added (`p2x dataset --seed 2 --split-seed 1`: the same scenes)")
    ap.add_argument("--arch", choices=["fpunet", "unet"], default="fpunet")
    ap.add_argument("--width", type=int, default=8, help="channels of the first level")
    ap.add_argument("--depth", type=int, default=4, help="levels (fpunet) or poolings (unet): the reach of the network")
    ap.add_argument("--epochs", type=int, default=6, help="epochs (with --minutes: at most this many)")
    ap.add_argument("--minutes", type=float, default=0, help="train for this wall time (0 = by --epochs)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-4)
    ap.add_argument("--unknown-weight", type=float, default=4.0, help="loss weight of cells unknown in the input, relative to observed cells")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu", help="cpu, or cuda (cuda:N) on a GPU machine")
    ap.add_argument("--init", type=Path, help="start from these weights (a best.pt, or an exported .onnx file, of the same arch, width and depth): fine-tuning; the start is validated first, so the best model is never worse than it")
    ap.add_argument("--context", action="store_true", help="a UNet that also takes each window's coarse surroundings (`<split>_c.npy` of `p2x dataset --context N`)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-train", type=int, default=0, help="use at most this many training windows (0 = all)")
    ap.add_argument("--crop", type=int, default=64, help="train on random crops of this size (128 = whole windows)")
    ap.add_argument("--val-limit", type=int, default=512, help="validate on this many fixed windows (0 = all)")
    ap.add_argument("--val-minutes", type=float, default=15, help="also validate this often within an epoch")
    ap.add_argument("--checkpoint-minutes", type=float, default=3, help="write checkpoint.pt this often")
    ap.add_argument("--resume", action="store_true", help="continue from checkpoint.pt in --out")
    ap.add_argument("--max-steps", type=int, default=0, help="stop after this many steps in this run, checkpointed (0 = no limit): train in pieces")
    ap.add_argument("--out", type=Path, required=True, help="directory for best.pt, checkpoint.pt, the .onnx file and metrics.json")
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    train_x, train_y = load_split(args.data, "train")
    size = int(train_x.shape[-1])
    train_c = load_context(args.data, "train", len(train_x), size) if args.context else None
    for more in args.more_train:
        for d in (args.data, more):
            if not (d / "split.json").is_file():
                raise SystemExit(f"{d}: no split.json (--more-train needs `p2x dataset` directories)")
        if json.loads((more / "split.json").read_text()) != json.loads((args.data / "split.json").read_text()):
            raise SystemExit(f"{more}: split.json differs from {args.data}'s (make it with --split-seed)")
        mx, my = load_split(more, "train")
        train_x, train_y = torch.cat([train_x, mx]), torch.cat([train_y, my])
        if train_c is not None:
            train_c = torch.cat([train_c, load_context(more, "train", len(mx), size)])
    val_x, val_y = load_split(args.data, "val")
    test_x, test_y = load_split(args.data, "test")
    val_c = load_context(args.data, "val", len(val_x), size) if args.context else None
    test_c = load_context(args.data, "test", len(test_x), size) if args.context else None
    if args.max_train and len(train_x) > args.max_train:
        keep = torch.randperm(len(train_x), generator=torch.Generator().manual_seed(args.seed))[: args.max_train]
        train_x, train_y = train_x[keep], train_y[keep]
        train_c = None if train_c is None else train_c[keep]
    if args.val_limit and len(val_x) > args.val_limit:
        keep = torch.randperm(len(val_x), generator=torch.Generator().manual_seed(args.seed))[: args.val_limit]
        val_x, val_y = val_x[keep], val_y[keep]
        val_c = None if val_c is None else val_c[keep]
    if args.context and args.arch != "unet":
        raise SystemExit("--context takes --arch unet")
    margin = (int(train_c.shape[-1]) - size // nets.CONTEXT_FACTOR) // 2 if train_c is not None else 0
    if args.context and (args.crop % nets.CONTEXT_FACTOR or margin <= 0):
        raise SystemExit(f"--context needs a --crop that is a multiple of {nets.CONTEXT_FACTOR} and a context wider than the window")

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit(f"--device {args.device}: PyTorch sees no CUDA device here")
    device = torch.device(args.device)
    model = nets.build(args.arch, args.width, args.depth, margin)
    if args.init and args.init.suffix == ".onnx" and args.context:
        raise SystemExit("--init FILE.onnx cannot start a --context network (use a best.pt of one)")
    if args.init and args.init.suffix == ".onnx":
        # an exported model: its folded weights back, BatchNorms calibrated on training crops
        onnx_init.load_onnx(model, args.init)
        cal_gen = torch.Generator().manual_seed(args.seed + 1)
        picks = [torch.randint(0, len(train_x), (args.batch,), generator=cal_gen) for _ in range(CALIBRATION_BATCHES)]
        onnx_init.calibrate(model, [one_hot(augment(train_x[i], train_y[i], cal_gen, args.crop)[0]) for i in picks])
        print(f"initialised from {args.init} (BatchNorm calibrated on {CALIBRATION_BATCHES} batches)", flush=True)
    elif args.init and args.context:
        widened = nets.init_context_from(model, torch.load(args.init, map_location="cpu"))
        print(f"initialised from {args.init} (a plain UNet's weights; {widened} widened with zeros for the context, which starts fresh)", flush=True)
    elif args.init:
        model.load_state_dict(torch.load(args.init, map_location="cpu"))
        print(f"initialised from {args.init}", flush=True)
    params, macs = nets.count_params(model), nets.count_macs(model)
    model.to(device)
    print(f"{args.arch} width {args.width} depth {args.depth}: {params / 1e6:.3f} M parameters, {macs / 1e9:.3f} GMACs per window", flush=True)
    print(f"train {len(train_x)}, val {len(val_x)}, test {len(test_x)} windows", flush=True)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    steps_per_epoch = (len(train_x) + args.batch - 1) // args.batch
    total_steps = args.epochs * steps_per_epoch
    class_w = torch.tensor(CLASS_WEIGHTS, device=device)
    ckpt_path = args.out / "checkpoint.pt"

    # the whole training state; a checkpoint is this dict
    st = {"epoch": 0, "step": 0, "done_steps": 0, "train_s": 0.0, "best_f1": -1.0, "best_at": None,
          "history": [], "order": None, "loss_sum": 0.0, "seen": 0, "resumed": 0}
    if args.resume and ckpt_path.exists():
        ck = torch.load(ckpt_path, weights_only=False, map_location="cpu")  # the optimiser moves its state to the device
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        gen.set_state(ck["gen"])
        st = ck["state"]
        st["resumed"] += 1
        print(f"resumed at epoch {st['epoch'] + 1} step {st['step']} after {st['train_s'] / 60:.1f} min", flush=True)
    elif args.resume:
        print(f"no {ckpt_path}: starting afresh", flush=True)

    def lr_now() -> float:
        frac = st["train_s"] / (args.minutes * 60) if args.minutes else st["done_steps"] / max(total_steps, 1)
        return args.lr * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0)))

    def checkpoint() -> None:
        save_atomic({"model": model.state_dict(), "opt": opt.state_dict(), "gen": gen.get_state(), "state": st, "args": vars(args)}, ckpt_path)

    def validate(tag: str) -> None:
        val = score(model, val_x, val_y, val_c)
        f1 = val["unknown_cells"]["f1"]
        st["history"].append({"epoch": st["epoch"] + 1, "step": st["step"], "at": tag, "train_loss": st["loss_sum"] / max(st["seen"], 1), "val": val, "elapsed_s": st["train_s"]})
        print(f"{tag}: val wall F1 {f1:.4f} on unknown cells, {val['whole_window']['f1']:.4f} on windows", flush=True)
        if f1 > st["best_f1"]:
            st["best_f1"], st["best_at"] = f1, len(st["history"]) - 1
            save_atomic(model.state_dict(), args.out / "best.pt")

    steps_at_start = st["done_steps"]

    def out_of_time() -> bool:
        if args.max_steps and st["done_steps"] - steps_at_start >= args.max_steps:
            return True
        return bool(args.minutes) and st["train_s"] >= args.minutes * 60

    last_ckpt = last_val = st["train_s"]
    if args.init and not st["history"]:
        validate("init")
    while st["epoch"] < args.epochs and not out_of_time():
        if st["order"] is None:
            st["order"] = torch.randperm(len(train_x), generator=gen)
            st["loss_sum"], st["seen"] = 0.0, 0
        model.train()
        while st["step"] < steps_per_epoch and not out_of_time():
            t_step = time.time()
            idx = st["order"][st["step"] * args.batch : (st["step"] + 1) * args.batch]
            if train_c is None:
                x, y = augment(train_x[idx], train_y[idx], gen, args.crop)
                extra = []
            else:
                x, y, c = augment_with_context(train_x[idx], train_y[idx], train_c[idx], gen, args.crop)
                extra = [one_hot(c).to(device)]
            x, y = x.to(device), y.to(device)
            for g in opt.param_groups:
                g["lr"] = lr_now()
            loss = weighted_loss(model(one_hot(x), *extra), x, y, class_w, args.unknown_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            st["loss_sum"] += loss.item() * len(idx)
            st["seen"] += len(idx)
            st["step"] += 1
            st["done_steps"] += 1
            st["train_s"] += time.time() - t_step
            if st["step"] % 100 == 0:
                left = f"{(args.minutes * 60 - st['train_s']) / 60:.1f} min left" if args.minutes else f"step {st['done_steps']}/{total_steps}"
                print(f"epoch {st['epoch'] + 1} step {st['step']}/{steps_per_epoch} loss {st['loss_sum'] / st['seen']:.4f} lr {lr_now():.2e}, {left}", flush=True)
            if st["train_s"] - last_val >= args.val_minutes * 60 and st["step"] < steps_per_epoch:
                validate(f"epoch {st['epoch'] + 1} step {st['step']}")
                model.train()
                last_val = st["train_s"]
            if st["train_s"] - last_ckpt >= args.checkpoint_minutes * 60:
                checkpoint()
                last_ckpt = st["train_s"]
        validate(f"epoch {st['epoch'] + 1}" + (" (time up)" if st["step"] < steps_per_epoch else ""))
        last_val = st["train_s"]
        if st["step"] >= steps_per_epoch:
            st["epoch"] += 1
            st["step"], st["order"] = 0, None
        checkpoint()
    if args.max_steps and st["epoch"] < args.epochs and not (args.minutes and st["train_s"] >= args.minutes * 60):
        print(f"stopped after {args.max_steps} steps at epoch {st['epoch'] + 1} step {st['step']}; continue with --resume", flush=True)
        return

    model.load_state_dict(torch.load(args.out / "best.pt", map_location=device))
    test = score(model, test_x, test_y, test_c)
    model.cpu()  # exported and checked on the CPU
    onnx_path = args.out / f"{args.arch}.onnx"
    export_onnx(model, onnx_path, size=size)
    agreement = check_onnx(model, onnx_path, one_hot(test_x[:32]), None if test_c is None else one_hot(test_c[:32]))
    best = st["history"][st["best_at"]]
    metrics = {
        "arch": args.arch,
        "width": args.width,
        "depth": args.depth,
        "context_cells": int(train_c.shape[-1]) if train_c is not None else 0,
        "parameters": params,
        "macs": macs,
        "epochs": args.epochs,
        "minutes": args.minutes,
        "best": {k: best[k] for k in ("epoch", "step", "at", "elapsed_s")},
        "batch": args.batch,
        "crop": args.crop,
        "unknown_weight": args.unknown_weight,
        "val_windows": len(val_x),
        "lr": args.lr,
        "seed": args.seed,
        "threads": args.threads,
        "device": args.device,
        "init": str(args.init) if args.init else None,
        "train_windows": len(train_x),
        "train_steps": st["done_steps"],
        "train_wall_s": st["train_s"],
        "resumed": st["resumed"],
        "val": best["val"],
        "test": test,
        "onnx": onnx_path.name,
        "onnx_bytes": onnx_path.stat().st_size,
        "onnx_argmax_agreement": agreement,
        "history": st["history"],
    }
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    t, w = test["unknown_cells"], test["whole_window"]
    print(f"test wall P {t['precision']:.3f} R {t['recall']:.3f} F1 {t['f1']:.3f} (unknown cells), F1 {w['f1']:.3f} (whole window); best at {best['at']}; {st['train_s'] / 60:.1f} min", flush=True)


if __name__ == "__main__":
    main()
