"""Helpers of the tabletop tests (a uniquely named module: test folders have no __init__.py)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from lerobot_robodreamer.envs.tasks import Instruction, all_instructions

EPISODES_PER_TEMPLATE = 5
SAMPLE_SEED = 100  # reset seeds SAMPLE_SEED + k; well below the demonstrations' DEMO_SEED_BASE


def template(ins: Instruction) -> tuple[str, str | None]:
    """A template is a verb with a relation type (the objects vary): 16 in all."""
    return ins.verb, ins.relation


def by_template() -> dict[tuple[str, str | None], list[Instruction]]:
    groups: dict[tuple[str, str | None], list[Instruction]] = defaultdict(list)
    for ins in all_instructions():
        groups[template(ins)].append(ins)
    return dict(groups)


def downsample(frame: np.ndarray, factor: int = 2) -> np.ndarray:
    """Area-average downsampling (what a policy does to reach 32x32 from the 64x64 render)."""
    h, w, c = frame.shape
    return frame.reshape(h // factor, factor, w // factor, factor, c).mean(axis=(1, 3)).round().astype(np.uint8)
