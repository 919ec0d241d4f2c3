"""Train FPUNet or the UNet baseline on a `p2x dataset` directory.

    python model/train.py --data DIR --arch fpunet --width 8 --epochs 6 --out model/runs/fpunet

Weighted cross-entropy (unknown 0.2, free 0.2, occupied 0.6), Adam at lr
2e-4 with cosine annealing per step, random 90° rotations and flips, deep
supervision (the mean loss over FPUNet's heads). After every epoch the
validation split is scored (wall F1 over the cells unknown in the input) and
the best checkpoint kept. At the end the best checkpoint is scored on the
test split, exported to ONNX and checked against ONNX Runtime; everything
measured goes to `metrics.json` in `--out`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

import nets
from export import export_onnx, check_onnx
from metrics import WallCounts

CLASS_WEIGHTS = (0.2, 0.2, 0.6)  # by code: unknown, free, occupied


def load_split(data: Path, split: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs and labels of one split as uint8 N×H×W tensors."""
    x = np.load(data / f"{split}_x.npy")
    y = np.load(data / f"{split}_y.npy")
    if x.shape != y.shape or x.ndim != 3 or x.dtype != np.uint8:
        raise SystemExit(f"{data}: {split} inputs {x.shape} {x.dtype} and labels {y.shape} do not match")
    if x.max(initial=0) > 2 or y.max(initial=0) > 2:
        raise SystemExit(f"{data}: {split} holds codes above 2 (0 unknown, 1 free, 2 occupied)")
    return torch.from_numpy(x), torch.from_numpy(y)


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


@torch.no_grad()
def predict(model: torch.nn.Module, x: torch.Tensor, batch: int = 64) -> torch.Tensor:
    """Argmax codes for N×H×W inputs."""
    model.eval()
    out = [model(one_hot(x[i : i + batch])).argmax(dim=1).to(torch.uint8) for i in range(0, len(x), batch)]
    return torch.cat(out)


def score(model: torch.nn.Module, x: torch.Tensor, y: torch.Tensor) -> dict:
    """Table I scores of `model` on (x, y)."""
    counts = WallCounts()
    counts.add(x.numpy(), y.numpy(), predict(model, x).numpy())
    return counts.report()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="a `p2x dataset` directory")
    ap.add_argument("--arch", choices=["fpunet", "unet"], default="fpunet")
    ap.add_argument("--width", type=int, default=8, help="channels of the first level")
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-train", type=int, default=0, help="use at most this many training windows (0 = all)")
    ap.add_argument("--crop", type=int, default=64, help="train on random crops of this size (128 = whole windows)")
    ap.add_argument("--val-limit", type=int, default=512, help="validate on this many fixed windows (0 = all)")
    ap.add_argument("--out", type=Path, required=True, help="directory for best.pt, the .onnx file and metrics.json")
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    train_x, train_y = load_split(args.data, "train")
    val_x, val_y = load_split(args.data, "val")
    test_x, test_y = load_split(args.data, "test")
    if args.max_train and len(train_x) > args.max_train:
        keep = torch.randperm(len(train_x), generator=gen)[: args.max_train]
        train_x, train_y = train_x[keep], train_y[keep]
    if args.val_limit and len(val_x) > args.val_limit:
        keep = torch.randperm(len(val_x), generator=torch.Generator().manual_seed(args.seed))[: args.val_limit]
        val_x, val_y = val_x[keep], val_y[keep]

    model = nets.build(args.arch, args.width)
    params, macs = nets.count_params(model), nets.count_macs(model)
    print(f"{args.arch} width {args.width}: {params / 1e6:.3f} M parameters, {macs / 1e9:.3f} GMACs per window", flush=True)
    print(f"train {len(train_x)}, val {len(val_x)}, test {len(test_x)} windows", flush=True)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    steps_per_epoch = (len(train_x) + args.batch - 1) // args.batch
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs * steps_per_epoch)
    weights = torch.tensor(CLASS_WEIGHTS)

    best_f1, best_epoch, history = -1.0, -1, []
    t0 = time.time()
    for epoch in range(args.epochs):
        model.train()
        order = torch.randperm(len(train_x), generator=gen)
        total, seen, te = 0.0, 0, time.time()
        for step in range(steps_per_epoch):
            idx = order[step * args.batch : (step + 1) * args.batch]
            x, y = augment(train_x[idx], train_y[idx], gen, args.crop)
            outs = model(one_hot(x))
            loss = sum(F.cross_entropy(o, y.long(), weight=weights) for o in outs) / len(outs)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
            seen += len(idx)
            if step % 50 == 0 or step == steps_per_epoch - 1:
                rate = seen / (time.time() - te)
                left = (steps_per_epoch - step - 1) * args.batch / rate
                print(f"epoch {epoch + 1}/{args.epochs} step {step + 1}/{steps_per_epoch} loss {total / seen:.4f} {rate:.1f} windows/s, {left / 60:.1f} min left in epoch", flush=True)
        val = score(model, val_x, val_y)
        f1 = val["unknown_cells"]["f1"]
        history.append({"epoch": epoch + 1, "train_loss": total / seen, "val": val, "elapsed_s": time.time() - t0})
        print(f"epoch {epoch + 1}: val wall F1 {f1:.4f} on unknown cells, {val['whole_window']['f1']:.4f} on windows", flush=True)
        if f1 > best_f1:
            best_f1, best_epoch = f1, epoch + 1
            torch.save(model.state_dict(), args.out / "best.pt")
    train_s = time.time() - t0

    model.load_state_dict(torch.load(args.out / "best.pt"))
    test = score(model, test_x, test_y)
    onnx_path = args.out / f"{args.arch}.onnx"
    export_onnx(model, onnx_path)
    agreement = check_onnx(model, onnx_path, one_hot(test_x[:32]))
    metrics = {
        "arch": args.arch,
        "width": args.width,
        "parameters": params,
        "macs": macs,
        "epochs": args.epochs,
        "best_epoch": best_epoch,
        "batch": args.batch,
        "crop": args.crop,
        "val_windows": len(val_x),
        "lr": args.lr,
        "seed": args.seed,
        "threads": args.threads,
        "train_windows": len(train_x),
        "train_wall_s": train_s,
        "val": history[best_epoch - 1]["val"],
        "test": test,
        "onnx": onnx_path.name,
        "onnx_bytes": onnx_path.stat().st_size,
        "onnx_argmax_agreement": agreement,
        "history": history,
    }
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    t = test["unknown_cells"]
    print(f"test wall P {t['precision']:.3f} R {t['recall']:.3f} F1 {t['f1']:.3f} (unknown cells); best epoch {best_epoch}; {train_s / 60:.1f} min", flush=True)


if __name__ == "__main__":
    main()
