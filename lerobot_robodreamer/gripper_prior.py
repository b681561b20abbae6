"""A gripper prior per verb, read off the demonstrations (not in the paper).

Some verbs are done with one gripper command throughout: the tabletop expert pushes with the gripper closed into a
paddle, in every step of every push. A learned decoder can still get it wrong: on plans that move a block without
drawing the gripper behind it, the inverse dynamics opens, grasps and carries, and a carried block fails "push"
(docs/results.md, sessions 22 and 26). `constant_gripper_verbs` finds, from a dataset's actions and tasks, the verbs
whose gripper command never changes; a policy configured with them holds that command for their instructions
(`hold_gripper`) and leaves the arm as learned.

Which verbs and which value come from the data alone (`benchmarks/recipes/gripper_prior.py` writes them into a
checkpoint's config); nothing here names a verb.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from functools import lru_cache

import numpy as np
from torch import Tensor

from lerobot_robodreamer.language import parse_instruction


def instruction_verb(components: Sequence[str]) -> str | None:
    """The verb of a parsed instruction: the first word of its first component, or None without components."""
    words = components[0].split() if components else []
    return words[0].lower() if words else None


def constant_gripper_verbs(gripper: np.ndarray, verbs: Iterable[str | None], min_fraction: float = 0.995,
                           min_steps: int = 100) -> dict[str, float]:
    """{verb: its gripper command} for the verbs whose command is one value in >= `min_fraction` of their steps.

    gripper: ``(N,)`` the gripper dimension of every step's action; verbs: the N steps' instruction verbs. A verb
    needs at least `min_steps` steps to count. Returns the most frequent value (raw action units) per such verb.
    """
    if not 0.5 < min_fraction <= 1.0:
        raise ValueError(f"min_fraction is the share of a verb's steps with one gripper command: expected in (0.5, 1], "
                         f"got {min_fraction}.")
    gripper = np.asarray(gripper, dtype=np.float64).reshape(-1)
    by_verb: dict[str, list[float]] = defaultdict(list)
    verbs = list(verbs)
    if len(verbs) != len(gripper):
        raise ValueError(f"{len(verbs)} verbs for {len(gripper)} gripper actions: expected one verb per step.")
    for verb, value in zip(verbs, gripper):
        if verb is not None:
            by_verb[verb].append(value)
    held = {}
    for verb, values in sorted(by_verb.items()):
        if len(values) < min_steps:
            continue
        unique, counts = np.unique(np.round(values, 6), return_counts=True)
        if counts.max() >= min_fraction * len(values):
            held[verb] = float(unique[counts.argmax()])
    return held


@lru_cache(maxsize=65_536)
def task_verb(task: str) -> str | None:
    """The verb of an instruction string, through the instruction parser (memoised: tasks repeat every step)."""
    return instruction_verb(parse_instruction(task))


def hold_gripper(actions: Tensor, row_verbs: Sequence[str | None], held: Mapping[str, float], dim: int = -1) -> Tensor:
    """actions ``(B, ..., A)``: a row whose instruction's verb is in `held` gets that verb's value in action dimension
    `dim` (the policy's normalised units); the other rows, and every other dimension, are returned unchanged."""
    if not held:
        return actions
    if len(row_verbs) != actions.shape[0]:
        raise ValueError(f"{len(row_verbs)} instructions for a batch of {actions.shape[0]} actions.")
    rows = [(i, held[v]) for i, v in enumerate(row_verbs) if v in held]
    if not rows:
        return actions
    out = actions.clone()
    for i, value in rows:
        out[i, ..., dim] = value
    return out
