"""Average the weights of policy checkpoints trained from one start (a "model soup"; not in the paper).

    python benchmarks/recipes/average_checkpoints.py OUT BASE OTHER [OTHER ...]

OUT gets BASE's files (config, processors, log) and BASE's weights, except that every float tensor in which the
checkpoints differ becomes their mean. Stages that trained one part from the same start (the world-model stage's
training seeds, world_model_push_stage_cpu.sh SEED=...) differ in that part only, so the inverse dynamics and the
autoencoder stay BASE's exactly. The checkpoints must hold the same tensors with the same shapes.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

WEIGHTS = "model.safetensors"


def average(out: Path, base: Path, others: list[Path]) -> list[str]:
    """Write the averaged checkpoint to `out` (which must not exist); returns the names of the averaged tensors."""
    if not others:
        raise ValueError("average_checkpoints needs BASE and at least one OTHER checkpoint to average with.")
    for ckpt in (base, *others):
        if not (ckpt / WEIGHTS).is_file():
            raise FileNotFoundError(f"{ckpt} holds no {WEIGHTS}: expected a policy checkpoint directory (pretrained_model).")
    if out.exists():
        raise FileExistsError(f"{out} exists; choose a new OUT (nothing was overwritten).")
    weights = [load_file(ckpt / WEIGHTS) for ckpt in (base, *others)]
    for ckpt, w in zip(others, weights[1:], strict=True):
        if set(w) != set(weights[0]) or any(w[k].shape != weights[0][k].shape for k in w):
            raise ValueError(f"{ckpt} and {base} build different networks (other tensor names or shapes): "
                             "only checkpoints of one architecture, trained from one start, can be averaged.")
    merged, averaged = {}, []
    for key, tensor in weights[0].items():
        stack = [w[key] for w in weights]
        if tensor.is_floating_point() and any(not torch.equal(tensor, t) for t in stack[1:]):
            merged[key] = torch.stack([t.double() for t in stack]).mean(0).to(tensor.dtype)
            averaged.append(key)
        else:
            merged[key] = tensor
    shutil.copytree(base, out)
    save_file(merged, out / WEIGHTS, metadata={"format": "pt"})
    return averaged


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("base", type=Path, help="its config and processors are kept")
    ap.add_argument("others", type=Path, nargs="+")
    args = ap.parse_args(argv)
    averaged = average(args.out, args.base, args.others)
    parts = sorted({".".join(k.split(".")[:3]) for k in averaged})
    print(f"wrote {args.out}: {len(averaged)} tensors averaged over {1 + len(args.others)} checkpoints ({', '.join(parts)})")


if __name__ == "__main__":
    main()
