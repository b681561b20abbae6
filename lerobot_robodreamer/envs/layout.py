"""Seeded initial layouts: where the bowl and the blocks start, chosen so that the task is solvable.

A layout is a pure function of (instruction, world spec, rng state). Rejection sampling enforces:
blocks apart and off the bowl, room for the open fingers around the grasped block and at its
destination, the destination inside the workspace and free, a clear straight corridor for pushes,
and an initial state that does not already satisfy the instruction.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from .tasks import (
    DIRECTION_TARGET_DIST,
    DIRECTIONS,
    NEAR_TARGET_DIST,
    Instruction,
    SceneState,
    check_success,
)
from .world import (
    BLOCK_HALF,
    BOWL_CENTER_HALF,
    BOWL_FLOOR,
    BOWL_OUTER_HALF,
    FINGER_HALF,
    FINGER_OPEN_GAP_HALF,
    TCP_XY_HALF,
    WORKSPACE_HALF,
    WorldSpec,
)

LAYOUT_SEEDS = ("episode", "instruction")  # how a reset seed draws the layout (RoboDreamerTabletopEnv's layout_seed)



MIN_BLOCK_SEP = 0.10  # centre distance between any two blocks at the start (a 2 cm gap)
TARGET_CLEARANCE = 0.12  # other blocks' distance from X's destination (room to put X down)
MIN_TRAVEL = 0.10  # X starts at least this far from its destination: every task shows real motion
BOWL_CLEARANCE = 0.03  # free gap between a block (or a pushed path) and the bowl's outer walls
# Open fingers reach FINGER_OPEN_GAP_HALF + 2 * finger half-thickness along x and a finger half-depth
# along y; a neighbour is in the way when its box overlaps that footprint (+5 mm).
FINGER_REACH_X = FINGER_OPEN_GAP_HALF + 2 * FINGER_HALF[0] + BLOCK_HALF + 0.005
FINGER_REACH_Y = FINGER_HALF[1] + BLOCK_HALF + 0.005
PUSH_CORRIDOR = 0.11  # other blocks keep this distance from the pushed path (block diagonals + margin)
NEAR_REF_CORRIDOR = 0.095  # ... except Y of a "near" push, which X ends 10 cm from
PUSHER_BACKOFF = 0.075  # TCP distance behind X where the expert's closed fingers come down to push
NEAR_MAX_ANGLE_FROM_Y = np.deg2rad(25.0)  # "near" targets lie front/behind Y: the fingers close along x,
# and at 10 cm a larger angle would overlap the two cubes
PUSH_MIN_LEG = 0.015  # push legs shorter than this are skipped (the success bands absorb them)
MAX_ATTEMPTS = 200  # layouts restarted from scratch
SPOT_TRIES = 64  # candidate positions drawn at once per block ...
SPOT_BATCHES = 4  # ... up to this many times before the layout restarts


@dataclass
class Layout:
    """Initial positions: block centres (3,) and the bowl centre (3,), in metres."""

    positions: dict[str, np.ndarray]
    bowl_pos: np.ndarray


def _fingers_clear(at: np.ndarray, others: list[np.ndarray]) -> bool:
    return all(abs(o[0] - at[0]) >= FINGER_REACH_X or abs(o[1] - at[1]) >= FINGER_REACH_Y for o in others)


def _off_bowl(p: np.ndarray, bowl: np.ndarray, margin: float) -> bool:
    return float(np.max(np.abs(p[:2] - bowl[:2]))) >= BOWL_OUTER_HALF + margin


def _segment_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def near_direction(x0: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Unit xy direction from Y to a "near" target: towards X, folded to within 45 deg of the y axis.

    The fingers close along x, so a neighbour straight left/right at 10 cm would be hit by the open
    fingers at release; front/behind leaves them room.
    """
    d = x0[:2] - y[:2]
    side = 1.0 if d[1] >= 0 else -1.0
    ang = float(np.clip(np.arctan2(d[0], side * d[1]), -NEAR_MAX_ANGLE_FROM_Y, NEAR_MAX_ANGLE_FROM_Y))
    return np.array([np.sin(ang), side * np.cos(ang)])


def expert_target(ins: Instruction, positions: dict[str, np.ndarray], bowl: np.ndarray) -> np.ndarray | None:
    """Where the expert brings X (xy, metres), inside every success threshold by a margin; None for pick."""
    rel = ins.relation
    if ins.verb == "pick":
        return None
    if rel == "into bowl":
        return np.asarray(bowl[:2], dtype=float).copy()
    y = np.asarray(positions[ins.ref][:2], dtype=float)
    if rel == "on":
        return y.copy()
    if rel == "near":
        return y + NEAR_TARGET_DIST * near_direction(positions[ins.obj], positions[ins.ref])
    return y + DIRECTION_TARGET_DIST * np.asarray(DIRECTIONS[rel])


def _segment_clear(ins: Instruction, positions: dict[str, np.ndarray], bowl: np.ndarray, a, b) -> bool:
    """Whether pushing X along a -> b (its centre path) hits no other block and stays off the bowl."""
    u = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
    pre = a - PUSHER_BACKOFF * u  # where the fingers come down behind X
    if np.any(np.abs(pre) > TCP_XY_HALF - 0.005):
        return False
    for n, p in positions.items():
        # "near" ends next to Y by design: Y only has to stay clear of the pushed block itself
        corridor = NEAR_REF_CORRIDOR if (ins.relation == "near" and n == ins.ref) else PUSH_CORRIDOR
        if n != ins.obj and _segment_dist(p[:2], pre, b) < corridor:
            return False
    return all(
        _off_bowl(np.r_[pre + t * (b - pre), 0.0], bowl, BLOCK_HALF + BOWL_CLEARANCE)
        for t in np.linspace(0.0, 1.0, 12)
    )


def plan_push(ins: Instruction, positions: dict[str, np.ndarray], bowl: np.ndarray) -> list[np.ndarray] | None:
    """Axis-aligned push path for X: the xy waypoints of its centre ([T] or [corner, T]), or None.

    Face-on pushes along x or y are stable with a flat paddle; a diagonal push slides the cube off it.
    The x-first L is tried before the y-first one; legs shorter than PUSH_MIN_LEG are dropped.
    """
    start = np.asarray(positions[ins.obj][:2], dtype=float)
    target = expert_target(ins, positions, bowl)
    for corner in (np.array([target[0], start[1]]), np.array([start[0], target[1]])):
        turn = min(float(np.linalg.norm(corner - start)), float(np.linalg.norm(target - corner)))
        points = [corner, target] if turn >= PUSH_MIN_LEG else [target]
        legs = list(zip([start, *points[:-1]], points, strict=True))
        if all(_segment_clear(ins, positions, bowl, a, b) for a, b in legs):
            return [p.copy() for p in points]
    return None


def _valid(ins: Instruction, positions: dict[str, np.ndarray], bowl: np.ndarray) -> bool:
    x = ins.obj
    others = [p for n, p in positions.items() if n != x]
    if not _fingers_clear(positions[x], others):
        return False
    target = expert_target(ins, positions, bowl)
    if target is not None:
        if np.any(np.abs(target) > WORKSPACE_HALF):
            return False
        if float(np.linalg.norm(target - positions[x][:2])) < MIN_TRAVEL:
            return False
        free = [p for n, p in positions.items() if n not in (x, ins.ref)]
        if ins.relation != "on":
            if any(float(np.linalg.norm(p[:2] - target)) < TARGET_CLEARANCE for p in free):
                return False
            if not _fingers_clear(np.r_[target, 0.0], [p for n, p in positions.items() if n != x]):
                return False
        if ins.relation != "into bowl" and not _off_bowl(np.r_[target, 0.0], bowl, BLOCK_HALF + BOWL_CLEARANCE):
            return False
        if ins.verb == "push" and plan_push(ins, positions, bowl) is None:
            return False
    state = SceneState(positions=positions, initial_positions=positions, bowl_pos=bowl)
    return not check_success(ins, state)


def _free_spots(rng, bowl: np.ndarray, placed: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Of SPOT_TRIES random table positions, those off the bowl and MIN_BLOCK_SEP from placed blocks."""
    xy = rng.uniform(-WORKSPACE_HALF, WORKSPACE_HALF, size=(SPOT_TRIES, 2))
    ok = np.max(np.abs(xy - bowl[:2]), axis=1) >= BOWL_OUTER_HALF + BLOCK_HALF + BOWL_CLEARANCE
    for q in placed.values():
        ok &= np.linalg.norm(xy - q[:2], axis=1) >= MIN_BLOCK_SEP
    return [np.r_[p, BLOCK_HALF] for p in xy[ok]]


def instruction_layout_rng(seed: int, instruction: str) -> np.random.Generator:
    """The layout's random stream under layout_seed="instruction": the seed and the instruction's text together, so
    colour-swapped instructions stop sharing a seed's geometry (crc32: str hash() is salted per process)."""
    return np.random.default_rng([seed, zlib.crc32(instruction.encode())])


def sample_layout(ins: Instruction, spec: WorldSpec, rng: np.random.Generator) -> Layout:
    """A random solvable layout for `ins`. Raises RuntimeError if none is found (a too-crowded world).

    The bowl and the instruction's blocks are drawn first until the task is solvable; the other blocks
    are then added one at a time, each re-drawn until it keeps the task solvable (not on the path,
    the destination or the fingers' room).
    """
    names = spec.block_names
    main = [n for n in (ins.obj, ins.ref) if n]
    for _ in range(MAX_ATTEMPTS):
        bowl = np.r_[rng.uniform(-BOWL_CENTER_HALF, BOWL_CENTER_HALF, size=2), 0.0]
        positions: dict[str, np.ndarray] = {}
        if ins.relation == "from bowl":
            positions[ins.obj] = np.r_[bowl[:2], BOWL_FLOOR + BLOCK_HALF]
        for name in main:
            if name not in positions and (spots := _free_spots(rng, bowl, positions)):
                positions[name] = spots[0]
        if len(positions) < len(main) or not _valid(ins, positions, bowl):
            continue
        for name in (n for n in names if n not in positions):
            spot = None
            for _ in range(SPOT_BATCHES):
                candidates = _free_spots(rng, bowl, positions)
                spot = next((p for p in candidates if _valid(ins, {**positions, name: p}, bowl)), None)
                if spot is not None:
                    break
            if spot is None:
                break
            positions[name] = spot
        if len(positions) == len(names):
            return Layout(positions={n: positions[n] for n in names}, bowl_pos=bowl)
    raise RuntimeError(
        f"Could not sample a solvable layout for {ins.text!r} with {len(names)} blocks in "
        f"{MAX_ATTEMPTS} attempts: the world is too crowded (use fewer distractors)."
    )
