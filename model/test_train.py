"""A resumed training continues exactly where it stopped, and the one-run
script trains from a packed data set to an ONNX file (tiny runs).

    ../p2x-venv/bin/python model/test_train.py

Trains a width-2 FPUNet on 24 synthetic 32×32 windows for 2 epochs twice:
once straight through, once stopped after 5 steps (`--max-steps`) and
continued with `--resume`. The final weights must be identical, and the
resumed run must count every step once. Then packs the windows
(`pack.py`) and runs `train.sh --device cpu` on the packed folder for a few
seconds, fine-tuning from the first run's weights: its ONNX file and
metrics must come out. Last, `--more-train` adds a second set's training
windows when its `split.json` is the same, and refuses it otherwise; and a
UNet with the coarse-context input (`--context`) trains, resumes exactly
and exports both inputs.
Needs PyTorch (the training venv).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent


def synthetic(data: Path, n: int, split: str, rng: np.random.Generator) -> None:
    """Rooms of free cells with walls; the input hides a random half."""
    y = np.ones((n, 32, 32), dtype=np.uint8)
    y[:, :, 0] = y[:, :, -1] = y[:, 0, :] = y[:, -1, :] = 2
    for k in range(n):
        y[k, :, rng.integers(8, 24)] = 2
    x = y.copy()
    for k in range(n):
        x[k, :, rng.integers(4, 28) :] = 0
    np.save(data / f"{split}_x.npy", x)
    np.save(data / f"{split}_y.npy", y)


def train(data: Path, out: Path, *extra: str) -> str:
    cmd = [sys.executable, str(HERE / "train.py"), "--data", str(data), "--out", str(out), "--arch", "fpunet",
           "--width", "2", "--epochs", "2", "--batch", "4", "--crop", "32", "--threads", "1", "--val-limit", "0", *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        data = root / "data"
        data.mkdir()
        rng = np.random.default_rng(3)
        for split, n in (("train", 24), ("val", 8), ("test", 8)):
            synthetic(data, n, split, rng)
        train(data, root / "straight")
        first = train(data, root / "pieces", "--max-steps", "5")
        assert "continue with --resume" in first, first
        second = train(data, root / "pieces", "--resume")
        assert "resumed at epoch 1 step 5" in second, second
        a = torch.load(root / "straight" / "checkpoint.pt", weights_only=False)
        b = torch.load(root / "pieces" / "checkpoint.pt", weights_only=False)
        assert a["state"]["done_steps"] == b["state"]["done_steps"] == 12, (a["state"]["done_steps"], b["state"]["done_steps"])
        assert b["state"]["resumed"] == 1
        for name, tensor in a["model"].items():
            assert torch.equal(tensor, b["model"][name]), f"{name} differs after resuming"
        print("ok: the resumed run ends with the same weights as the straight one (12 steps, 1 resume)")
        packed = root / "packed"
        subprocess.run([sys.executable, str(HERE / "pack.py"), "pack", str(data), str(packed)], check=True, capture_output=True)
        assert sorted(p.name for p in packed.glob("*.npy.xz"))[:2] == ["test_x.npy.xz", "test_y.npy.xz"]
        out = root / "script"
        cmd = [str(HERE / "train.sh"), "--data", str(packed), "--device", "cpu", "--minutes", "0.05", "--out", str(out),
               "--width", "2", "--batch", "4", "--crop", "32", "--val-limit", "0", "--init", str(root / "straight" / "best.pt")]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env={**os.environ, "PYTHON": sys.executable})
        assert done.returncode == 0, done.stdout + done.stderr
        assert "initialised from" in done.stdout, done.stdout
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["device"] == "cpu" and metrics["onnx_argmax_agreement"] > 0.99, metrics
        assert (out / "fpunet.onnx").stat().st_size > 0
        print("ok: train.sh trained from the packed set and exported fpunet.onnx")
        # more windows of the same split join the training split; another split is refused
        (data / "split.json").write_text(json.dumps({"train": ["a"], "val": ["b"], "test": ["c"]}))
        more = root / "more"
        more.mkdir()
        synthetic(more, 16, "train", rng)
        (more / "split.json").write_text((data / "split.json").read_text())
        joined = train(data, root / "joined", "--epochs", "1", "--more-train", str(more))
        assert "train 40, val 8, test 8 windows" in joined, joined
        (more / "split.json").write_text(json.dumps({"train": ["b"], "val": ["a"], "test": ["c"]}))
        cmd = [sys.executable, str(HERE / "train.py"), "--data", str(data), "--out", str(root / "refused"), "--more-train", str(more)]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert done.returncode != 0 and "split.json differs" in done.stderr + done.stdout, done.stdout + done.stderr
        cmd[-1] = str(root / "nowhere")
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert done.returncode != 0 and "no split.json" in done.stderr + done.stdout, done.stdout + done.stderr
        print("ok: --more-train adds the train split of a set with the same split, and refuses another or none")
        onnx_init_round_trip(data, root)
        context_network(data, root)


def onnx_init_round_trip(data: Path, root: Path) -> None:
    """A trained UNet exported to ONNX and read back (`onnx_init`) gives the
    ONNX file's logits, before and after its BatchNorms are calibrated; a
    training run starts from the file and scores it first."""
    sys.path.insert(0, str(HERE))
    import onnxruntime as ort

    import nets
    import onnx_init

    out = root / "unet"
    cmd = [sys.executable, str(HERE / "train.py"), "--data", str(data), "--out", str(out), "--arch", "unet", "--width", "4",
           "--depth", "2", "--epochs", "1", "--batch", "4", "--crop", "32", "--threads", "1", "--val-limit", "0"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    path = out / "unet.onnx"
    x = torch.nn.functional.one_hot(torch.from_numpy(np.load(data / "test_x.npy")).long(), 3).permute(0, 3, 1, 2).float()
    ref = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(["logits"], {"window": x.numpy()})[0]
    model = nets.build("unet", 4, 2)
    onnx_init.load_onnx(model, path)
    model.eval()
    with torch.no_grad():
        got = model(x).numpy()
    assert np.abs(got - ref).max() < 1e-4, np.abs(got - ref).max()
    onnx_init.calibrate(model, [x[:4], x[4:]])
    model.eval()
    with torch.no_grad():
        got = model(x).numpy()
    assert np.abs(got - ref).max() < 1e-4, np.abs(got - ref).max()
    wrong = nets.build("unet", 8, 2)
    try:
        onnx_init.load_onnx(wrong, path)
        raise AssertionError("a network of another width took the file's weights")
    except SystemExit as e:
        assert "has weight" in str(e), e
    tuned = train(data, root / "tuned", "--arch", "unet", "--width", "4", "--depth", "2", "--epochs", "1", "--init", str(path))
    assert "BatchNorm calibrated" in tuned and "init: val wall F1" in tuned, tuned
    print("ok: an exported UNet read back gives the file's logits (calibrated or not), and a training run starts from it")


def context_network(data: Path, root: Path) -> None:
    """A UNet with the coarse-context input (`--context`) trains on crops
    with their surroundings, resumes to the same weights, starts from a
    plain UNet's weights as that network, and exports an ONNX file with the
    inputs `window` and `context`; a set without `<split>_c.npy` is
    refused."""
    import onnxruntime as ort

    for split in ("train", "val", "test"):
        y = np.load(data / f"{split}_y.npy")
        # 16 context cells of 4 × 4: the 32-cell window in the middle 8, 4 beyond each side
        coarse = y.reshape(len(y), 8, 4, 8, 4).max(axis=(2, 4))
        np.save(data / f"{split}_c.npy", np.pad(coarse, ((0, 0), (4, 4), (4, 4))).astype(np.uint8))
    common = ("--arch", "unet", "--width", "4", "--depth", "2", "--context", "--crop", "16", "--epochs", "2")
    train(data, root / "ctx", *common)
    train(data, root / "ctx-pieces", *common, "--max-steps", "5")
    train(data, root / "ctx-pieces", *common, "--resume")
    a = torch.load(root / "ctx" / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(root / "ctx-pieces" / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.equal(t, b[k]) for k, t in a.items()), "a resumed context run differs"
    metrics = json.loads((root / "ctx" / "metrics.json").read_text())
    assert metrics["context_cells"] == 16 and metrics["onnx_argmax_agreement"] > 0.99, metrics
    sess = ort.InferenceSession(str(root / "ctx" / "unet.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["window", "context"], [i.name for i in sess.get_inputs()]
    # started from the plain UNet's weights it scores what they score, whatever the context
    plain = json.loads((root / "unet" / "metrics.json").read_text())["val"]["unknown_cells"]["f1"]
    warm = train(data, root / "ctx-warm", *common, "--epochs", "1", "--init", str(root / "unet" / "best.pt"))
    assert "widened with zeros" in warm and f"init: val wall F1 {plain:.4f}" in warm, (plain, warm)
    (data / "val_c.npy").unlink()
    cmd = [sys.executable, str(HERE / "train.py"), "--data", str(data), "--out", str(root / "ctx-refused"), *common]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode != 0 and "val_c.npy: missing" in done.stdout + done.stderr, done.stdout + done.stderr
    print("ok: a context UNet trains on crops with their surroundings, resumes exactly and exports window + context")


if __name__ == "__main__":
    main()
