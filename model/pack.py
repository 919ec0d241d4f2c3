"""Pack a `p2x dataset` folder small enough to carry to a GPU machine, and
unpack it there (Python's own lzma: nothing to install).

    python model/pack.py pack DIR PACKED      # DIR/*.npy → PACKED/*.npy.xz, the rest copied
    python model/pack.py unpack PACKED DIR    # and back

kth's windows (`p2x dataset --sources kth`, 8,900 windows, 266 MB) pack to
about 2 MB: the codes 0 / 1 / 2 compress well.
"""

from __future__ import annotations

import argparse
import lzma
import shutil
from pathlib import Path


def pack(src: Path, dst: Path) -> None:
    """Every `.npy` of `src` xz-compressed into `dst`, every other file copied."""
    dst.mkdir(parents=True, exist_ok=True)
    for f in sorted(src.iterdir()):
        if f.suffix == ".npy":
            with open(f, "rb") as i, lzma.open(dst / (f.name + ".xz"), "wb", preset=6) as o:
                shutil.copyfileobj(i, o, 1 << 22)
        elif f.is_file():
            shutil.copy2(f, dst / f.name)
        print(f"{f.name}", flush=True)


def unpack(src: Path, dst: Path) -> None:
    """The inverse of [`pack`]: `.npy.xz` files decompressed, the rest copied."""
    dst.mkdir(parents=True, exist_ok=True)
    for f in sorted(src.iterdir()):
        if f.name.endswith(".npy.xz"):
            with lzma.open(f, "rb") as i, open(dst / f.name[: -len(".xz")], "wb") as o:
                shutil.copyfileobj(i, o, 1 << 22)
        elif f.is_file():
            shutil.copy2(f, dst / f.name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["pack", "unpack"])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    args = ap.parse_args()
    if not args.src.is_dir():
        raise SystemExit(f"{args.src}: not a folder")
    (pack if args.what == "pack" else unpack)(args.src, args.dst)


if __name__ == "__main__":
    main()
