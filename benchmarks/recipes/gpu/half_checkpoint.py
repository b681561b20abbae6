"""Copy a policy checkpoint directory with its weights in half precision, or back to fp32, for the GPU machine.

Only 64 MiB travel to the device and 16 MiB per file come back (`benchmarks/recipes/gpu/README.md`): the shipped
checkpoints' fp32 weights (17.4 MB each) fit neither way. float16 keeps 11 significant bits, a relative rounding of at
most 4.9e-4 per weight, far below what a training stage changes; the GPU run's starts and results are rounded so.

    python benchmarks/recipes/gpu/half_checkpoint.py half checkpoints/robodreamer_tabletop_cpu .gpu_send/robodreamer_tabletop_cpu
    python benchmarks/recipes/gpu/half_checkpoint.py full .gpu_send/robodreamer_tabletop_cpu outputs/gpu/start
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

WEIGHTS = "model.safetensors"


def convert(src: Path, dst: Path, dtype: torch.dtype) -> Path:
    """Copy checkpoint `src` to `dst` (which must not exist) with its float weights cast to `dtype`. Returns `dst`."""
    if not (src / WEIGHTS).is_file():
        raise FileNotFoundError(f"{src} holds no {WEIGHTS}: expected a policy checkpoint directory (pretrained_model).")
    if dst.exists():
        raise FileExistsError(f"{dst} exists; choose a new destination (nothing was overwritten).")
    dst.mkdir(parents=True)
    for f in src.iterdir():
        if f.is_file() and f.name != WEIGHTS:
            shutil.copy2(f, dst / f.name)
    weights = load_file(src / WEIGHTS)
    save_file({k: v.to(dtype) if v.is_floating_point() else v for k, v in weights.items()}, dst / WEIGHTS,
              metadata={"format": "pt"})  # fmt: skip
    return dst


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("direction", choices=["half", "full"], help="half: to float16; full: back to float32")
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    args = ap.parse_args(argv)
    convert(args.src, args.dst, torch.float16 if args.direction == "half" else torch.float32)


if __name__ == "__main__":
    main()
