"""Put one checkpoint's inverse dynamics into another checkpoint (the world model and everything else kept).

    python benchmarks/recipes/swap_inverse_dynamics.py --into outputs/wm_composed/train/checkpoints/last/pretrained_model \
        --from outputs/idm2/train/checkpoints/last/pretrained_model

The two parts never share parameters (`RoboDreamerConfig.train_parts`), so a world model trained in one stage and
an inverse dynamics trained in another combine exactly: every ``planner.inverse_dynamics.*`` tensor of ``--from``
replaces the one of ``--into``, in place. Refused unless both checkpoints build the same inverse dynamics (its
config fields and tensor shapes) and normalise state and actions with the same statistics (the same dataset, or one
that carries its statistics; the processors' other entries are not compared).
The IDM's optional inputs (``INPUT_FIELDS``: gap, keypoints, instruction) go with it: their fields are copied into
``--into``'s config.json, and so are the tensors they add. ``--into``'s training log, if any, gets a line saying what
was swapped in.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

PREFIX = "planner.inverse_dynamics."
IDM_FIELDS = ("frame_stride", "idm_backbone", "idm_hidden_dim", "input_features", "output_features")
INPUT_FIELDS = {"idm_gap_input": False, "idm_keypoints": 0, "idm_instruction": False}  # with their defaults
STATS = ("policy_preprocessor_step_6_normalizer_processor.safetensors",
         "policy_postprocessor_step_0_unnormalizer_processor.safetensors")


def swap(into: Path, source: Path) -> int:
    """Copy source's inverse-dynamics tensors into `into`'s model.safetensors; returns how many were replaced."""
    cfg_a, cfg_b = (json.loads((p / "config.json").read_text()) for p in (into, source))
    differ = [f for f in IDM_FIELDS if cfg_a.get(f) != cfg_b.get(f)]
    if differ:
        raise SystemExit(f"{into} and {source} build different inverse dynamics: {', '.join(differ)} differ.")
    # Only the normalised features' statistics must agree (state and action; images are not normalised): the other
    # entries (episode and frame indices, image quantiles) describe the dataset, and the processors never read them.
    normalised = [f"{key}." for key, ft in {**cfg_a.get("input_features", {}), **cfg_a.get("output_features", {})}.items()
                  if cfg_a.get("normalization_mapping", {}).get(ft.get("type"), "IDENTITY") != "IDENTITY"]
    for name in STATS:
        a, b = load_file(into / name), load_file(source / name)
        a, b = ({k: v for k, v in d.items() if k.startswith(tuple(normalised))} for d in (a, b))
        if a.keys() != b.keys() or any(not torch.equal(a[k], b[k]) for k in a):
            raise SystemExit(f"{name} differs in {', '.join(n.rstrip('.') for n in normalised)}: the checkpoints were "
                             "trained with other statistics (policy_recovery_demos.py --statistics checkpoint keeps them).")
    target, donor = load_file(into / "model.safetensors"), load_file(source / "model.safetensors")
    keys = sorted(k for k in donor if k.startswith(PREFIX))
    inputs = {f: cfg_b.get(f, default) for f, default in INPUT_FIELDS.items()}
    new_inputs = inputs != {f: cfg_a.get(f, default) for f, default in INPUT_FIELDS.items()}
    if new_inputs:  # the donor reads other inputs: its extra tensors come along, the target's own go
        for k in [k for k in target if k.startswith(PREFIX) and k not in donor]:
            del target[k]
    if not keys or (not new_inputs and sorted(k for k in target if k.startswith(PREFIX)) != keys):
        raise SystemExit(f"{into} and {source} hold different inverse-dynamics tensors.")
    bad = [k for k in keys if k in target and target[k].shape != donor[k].shape]
    if bad:
        raise SystemExit(f"inverse-dynamics tensors of other shapes: {bad[:4]}")
    target.update({k: donor[k] for k in keys})
    save_file(target, str(into / "model.safetensors"), metadata={"format": "pt"})
    if new_inputs:
        (into / "config.json").write_text(json.dumps({**cfg_a, **inputs}, indent=4) + "\n")
    log = into / "training_log.txt"
    if log.is_file():
        with log.open("a") as f:
            f.write(f"# inverse dynamics swapped in from {source} (benchmarks/recipes/swap_inverse_dynamics.py)\n")
    return len(keys)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--into", type=Path, required=True, help="checkpoint folder that keeps its world model")
    ap.add_argument("--from", dest="source", type=Path, required=True, help="checkpoint folder whose IDM is copied")
    args = ap.parse_args()
    print(f"replaced {swap(args.into, args.source)} inverse-dynamics tensors of {args.into}")


if __name__ == "__main__":
    main()
