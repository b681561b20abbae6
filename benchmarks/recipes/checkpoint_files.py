"""A saved LeRobot policy checkpoint's files, for the recipes that read a setting off the demonstrations and write it
into checkpoints' configs (gripper_prior.py, stall_replan.py): the normaliser statistics the checkpoint's processors
use, and an atomic update of its config.json."""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np
from safetensors.torch import load_file


def normaliser_statistics(checkpoint: Path, processor: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """The mean and std of feature `key` that the checkpoint's `processor` ("preprocessor" or "postprocessor")
    normalises or un-normalises with, as float64 arrays."""
    pattern = f"policy_{processor}_step_*_*normalizer_processor.safetensors"
    files = glob.glob(str(Path(checkpoint) / pattern))
    if not files:
        raise FileNotFoundError(f"{checkpoint} has no {pattern}: expected a saved LeRobot checkpoint (pretrained_model "
                                "directory).")
    stats = load_file(files[0])
    if f"{key}.mean" not in stats:
        raise ValueError(f"{files[0]} has no {key}.mean: the checkpoint's {key} is not MEAN_STD-normalised.")
    return stats[f"{key}.mean"].double().numpy(), stats[f"{key}.std"].double().numpy()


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
