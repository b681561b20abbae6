"""A saved LeRobot policy checkpoint's files, for the recipes that read a setting off the demonstrations and write it
into checkpoints' configs (gripper_prior.py, stall_replan.py): the normaliser statistics the checkpoint's processors
use, and an atomic update of its config.json.

As a command, it sets fields of checkpoints' configs (a shipped loop setting, e.g. the guidance scale):

    python benchmarks/recipes/checkpoint_files.py CHECKPOINT [CHECKPOINT ...] --set guidance_scale=2.0

Each value is a literal (``true``/``false``/``null`` as LeRobot's flags and JSON spell them, ``2.0``, ``[1, 2]``,
``{"push": 0.7}``; anything else stays a string). A key that neither the config nor its policy type's config class
holds is refused, so a misspelt field cannot be written silently (a field added to the class after the checkpoint
was saved can be set). `benchmarks/tabletop_paired_loop.py --set` reads its values the same way."""

from __future__ import annotations

import argparse
import ast
import glob
import json
from pathlib import Path

import numpy as np
from safetensors.torch import load_file


def normaliser_file(checkpoint: Path, processor: str) -> Path:
    """The checkpoint's `processor` ("preprocessor" or "postprocessor") (un)normaliser statistics file."""
    pattern = f"policy_{processor}_step_*_*normalizer_processor.safetensors"
    files = glob.glob(str(Path(checkpoint) / pattern))
    if not files:
        raise FileNotFoundError(f"{checkpoint} has no {pattern}: expected a saved LeRobot checkpoint (pretrained_model "
                                "directory).")
    return Path(files[0])


def normaliser_statistics(checkpoint: Path, processor: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """The mean and std of feature `key` that the checkpoint's `processor` ("preprocessor" or "postprocessor")
    normalises or un-normalises with, as float64 arrays."""
    path = normaliser_file(checkpoint, processor)
    stats = load_file(path)
    if f"{key}.mean" not in stats:
        raise ValueError(f"{path} has no {key}.mean: the checkpoint's {key} is not MEAN_STD-normalised.")
    return stats[f"{key}.mean"].double().numpy(), stats[f"{key}.std"].double().numpy()


def pin_dataset_statistics(root: Path, checkpoint: Path, keys: tuple[str, ...] = ("observation.state", "action")) -> None:
    """Replace `keys`' entries of the dataset's root/meta/stats.json with the checkpoint's normaliser statistics (every
    field it holds: mean, std, min, max, quantiles, count); the dataset's own go to meta/robodreamer_own_stats.json.
    Why: lerobot-train normalises with its dataset's statistics even in a stage that starts from a checkpoint, so an
    IDM stage on new demonstrations would otherwise learn in other units than the checkpoint it continues."""
    saved = load_file(normaliser_file(checkpoint, "preprocessor"))
    path = Path(root) / "meta" / "stats.json"
    stats = json.loads(path.read_text())
    pinned = {}
    for key in keys:
        fields = {name.removeprefix(f"{key}."): value for name, value in saved.items() if name.startswith(f"{key}.")}
        if "mean" not in fields or "std" not in fields:
            raise ValueError(f"{checkpoint}: its normaliser has no {key} mean and std to give {root}.")
        pinned[key] = {name: value.double().numpy().tolist() for name, value in fields.items()}
    (path.parent / "robodreamer_own_stats.json").write_text(json.dumps({k: stats[k] for k in keys}, indent=2) + "\n")
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({**stats, **pinned}, indent=4) + "\n")
    tmp.replace(path)


def config_file(checkpoint: Path) -> Path:
    """checkpoint/config.json, or a FileNotFoundError naming it."""
    path = Path(checkpoint) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: expected a saved policy directory.")
    return path


def write_config_fields(checkpoint: Path, fields: dict) -> None:
    """Set `fields` in the checkpoint's config.json, whole or not at all (temp file + rename)."""
    path = config_file(checkpoint)
    config = json.loads(path.read_text())
    config.update(fields)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(config, indent=4) + "\n")
    tmp.replace(path)


def parse_fields(items: list[str], known=None) -> dict:
    """["key=value", ...] -> {key: value}, each value a literal (`true`, `false` and `null` as in JSON; a bare word
    stays a string). With `known` (e.g. a config dict), a key not in it is refused."""
    literals = {"true": True, "false": False, "null": None}
    fields = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE, e.g. --set guidance_scale=2.0")
        if known is not None and key not in known:
            raise SystemExit(f"--set {item!r}: the config has no field {key!r} (expected one of its keys, e.g. "
                             "guidance_scale, replan_every, plan_lookahead).")
        if value.lower() in literals:
            fields[key] = literals[value.lower()]
            continue
        try:
            fields[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            fields[key] = value
    return fields


def known_fields(config: dict) -> set[str]:
    """The keys a checkpoint's config may hold: its own, and the fields of its policy type's config class."""
    import dataclasses

    import lerobot_policy_robodreamer  # noqa: F401  (registers the policy types)
    from lerobot.configs.policies import PreTrainedConfig

    try:
        cls = PreTrainedConfig.get_choice_class(config.get("type"))
    except KeyError:
        return set(config)
    return set(config) | {f.name for f in dataclasses.fields(cls)}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Set fields of saved checkpoints' config.json (atomically).")
    p.add_argument("checkpoints", nargs="+", type=Path)
    p.add_argument("--set", dest="fields", action="append", required=True, metavar="KEY=VALUE")
    args = p.parse_args(argv)
    updates = [(c, parse_fields(args.fields, known_fields(json.loads(config_file(c).read_text())))) for c in args.checkpoints]
    for checkpoint, fields in updates:  # every checkpoint checked before any is written
        write_config_fields(checkpoint, fields)
        print(f"{checkpoint}: " + ", ".join(f"{k} = {v!r}" for k, v in fields.items()))


if __name__ == "__main__":
    main()
