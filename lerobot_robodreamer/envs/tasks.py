"""Instruction templates and their exact geometric success checks.

An instruction is a verb phrase on one block plus at most one relation phrase:

    pick X                      pick X from bowl
    move X {near | to the left of | to the right of | in front of | behind} Y
    push X {near | to the left of | to the right of | in front of | behind} Y
    put X {on Y | into bowl}    place X {on Y | into bowl}

with X != Y among the instruction colours (red, green, blue, yellow). The verb says how the expert
acts (pick/move/put/place carry the block, push slides it) and, for ``push``, is also checked: a
pushed block must never leave the table. The relation is checked on the final simulator state.
Directions are in the camera's view (world frame, see `world`): left = -x, right = +x,
in front of = -y (towards the camera), behind = +y.

Every success check is a small function of a `SceneState` with its thresholds as named constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .world import BLOCK_COLORS, BLOCK_HALF, BOWL_FLOOR, BOWL_INNER_HALF, BOWL_RIM_Z

VERBS = ("pick", "move", "push", "put", "place")
DIRECTIONS: dict[str, tuple[float, float]] = {
    "to the left of": (-1.0, 0.0),
    "to the right of": (1.0, 0.0),
    "in front of": (0.0, -1.0),
    "behind": (0.0, 1.0),
}
# verb -> the relations it combines with (None = no relation phrase). "into bowl"/"from bowl" have no Y.
VERB_RELATIONS: dict[str, tuple[str | None, ...]] = {
    "pick": (None, "from bowl"),
    "move": ("near", *DIRECTIONS),
    "push": ("near", *DIRECTIONS),
    "put": ("on", "into bowl"),
    "place": ("on", "into bowl"),
}
BOWL_RELATIONS = ("into bowl", "from bowl")

# --- Success thresholds (metres, m/s) --------------------------------------------------------------
NEAR_MAX_DIST = 0.12  # "near": centre distance <= 12 cm (a gap of at most 4 cm between 8 cm cubes)
DIRECTION_MIN_DIST = 0.085  # "left of" etc.: centres at least a block apart (no overlap) ...
DIRECTION_MAX_DIST = 0.16  # ... and at most 16 cm apart (adjacent, not "anywhere to the left")
DIRECTION_MAX_ANGLE_DEG = 30.0  # angle between (X - Y) and the relation's direction
ON_MAX_XY_OFFSET = 0.03  # "on": X's centre within 3 cm of Y's centre horizontally ...
ON_Z_TOL = 0.015  # ... and resting one block height above Y (+- 1.5 cm)
BOWL_XY_TOL = 0.005  # "into bowl": X's centre inside the free floor, with 5 mm slack for contact ...
BOWL_MAX_Z = BOWL_FLOOR + BLOCK_HALF + 0.015  # ... and resting on the floor (not on the rim)
LIFT_MIN_HEIGHT = 0.12  # "pick": the block's bottom at least 12 cm above the table (clearly visible)
FROM_BOWL_CLEARANCE = 0.05  # "pick from bowl": the bottom at least 5 cm above the bowl's rim
REST_Z_TOL = 0.01  # a block is "on the table" when its centre is within 1 cm of BLOCK_HALF
SETTLED_MAX_SPEED = 0.05  # placement checks need the block at rest (not sliding or falling)
PUSH_MAX_LIFT = 0.02  # a pushed block's bottom never rose more than 2 cm above the table
REFERENCE_MAX_SHIFT = 0.05  # the reference block Y may be nudged, but by at most 5 cm
# Where the expert puts X (inside the thresholds above by a margin).
NEAR_TARGET_DIST = 0.10  # "near": 10 cm from Y
DIRECTION_TARGET_DIST = 0.5 * (DIRECTION_MIN_DIST + DIRECTION_MAX_DIST)  # centre of the allowed band

COLOR_WORDS = tuple(BLOCK_COLORS)


@dataclass(frozen=True)
class Instruction:
    """One task: `verb` acts on block `obj`; `relation` (None, a bowl relation, or one with `ref`)."""

    verb: str
    obj: str
    relation: str | None = None
    ref: str | None = None

    @property
    def text(self) -> str:
        vp = f"{self.verb} {self.obj} block"
        if self.relation is None:
            return vp
        if self.relation in BOWL_RELATIONS:
            return f"{vp} {self.relation}"
        return f"{vp} {self.relation} {self.ref} block"

    @property
    def components(self) -> list[str]:
        """The parser's components: [verb phrase] or [verb phrase, relation phrase]."""
        vp = f"{self.verb} {self.obj} block"
        return [vp] if self.relation is None else [vp, self.text[len(vp) + 1 :]]

    def __str__(self) -> str:
        return self.text


def all_instructions() -> list[Instruction]:
    """Every instruction of the template set, in a fixed order (160 with the four colours)."""
    out = []
    for verb, relations in VERB_RELATIONS.items():
        for obj in COLOR_WORDS:
            for rel in relations:
                if rel is None or rel in BOWL_RELATIONS:
                    out.append(Instruction(verb, obj, rel))
                else:
                    out.extend(Instruction(verb, obj, rel, ref) for ref in COLOR_WORDS if ref != obj)
    return out


_BY_TEXT: dict[str, Instruction] = {}


def parse_task(text: str) -> Instruction:
    """The template instruction whose text is `text` (case and spacing normalised).

    Raises ValueError naming the input and the expected form when `text` is not a template instruction.
    """
    if not _BY_TEXT:
        _BY_TEXT.update({ins.text: ins for ins in all_instructions()})
    key = " ".join(str(text).lower().split())
    if key not in _BY_TEXT:
        raise ValueError(
            f"Unknown tabletop instruction {text!r}. Expected one of the templates "
            "'pick X [from bowl]', 'move|push X near|to the left of|to the right of|in front of|behind Y', "
            "'put|place X on Y|into bowl', with X != Y in {red, green, blue, yellow} followed by 'block', "
            "e.g. 'move red block near blue block'."
        )
    return _BY_TEXT[key]


@dataclass
class SceneState:
    """What the checks read from the simulator. Positions are block centres (3,) in metres."""

    positions: dict[str, np.ndarray]
    initial_positions: dict[str, np.ndarray]
    bowl_pos: np.ndarray  # (3,) bowl centre on the table
    grasped: str | None = None  # block welded to the gripper, if any
    speeds: dict[str, float] = field(default_factory=dict)  # linear speed (m/s) per block
    max_bottom: dict[str, float] = field(default_factory=dict)  # highest bottom height so far (m)


def _xy(p: np.ndarray) -> np.ndarray:
    return np.asarray(p, dtype=float)[:2]


def on_table(s: SceneState, name: str) -> bool:
    """Resting on the table surface (not lifted, not on another block, not in the bowl)."""
    return abs(float(s.positions[name][2]) - BLOCK_HALF) <= REST_Z_TOL


def settled(s: SceneState, name: str) -> bool:
    """Released by the gripper and not moving."""
    return s.grasped != name and s.speeds.get(name, 0.0) <= SETTLED_MAX_SPEED


def is_near(s: SceneState, x: str, y: str) -> bool:
    """X's centre within NEAR_MAX_DIST of Y's (horizontally), both resting on the table."""
    d = float(np.linalg.norm(_xy(s.positions[x]) - _xy(s.positions[y])))
    return d <= NEAR_MAX_DIST and on_table(s, x) and on_table(s, y)


def is_direction(s: SceneState, x: str, y: str, relation: str) -> bool:
    """X beside Y in `relation`'s direction: distance in [MIN, MAX], angle <= MAX_ANGLE, on the table."""
    d = _xy(s.positions[x]) - _xy(s.positions[y])
    dist = float(np.linalg.norm(d))
    if not DIRECTION_MIN_DIST <= dist <= DIRECTION_MAX_DIST:
        return False
    cos = float(np.dot(d, DIRECTIONS[relation])) / dist
    return cos >= math.cos(math.radians(DIRECTION_MAX_ANGLE_DEG)) and on_table(s, x) and on_table(s, y)


def is_on(s: SceneState, x: str, y: str) -> bool:
    """X stacked on Y: centred within ON_MAX_XY_OFFSET and one block height above (+- ON_Z_TOL)."""
    off = float(np.linalg.norm(_xy(s.positions[x]) - _xy(s.positions[y])))
    dz = float(s.positions[x][2] - s.positions[y][2])
    return off <= ON_MAX_XY_OFFSET and abs(dz - 2 * BLOCK_HALF) <= ON_Z_TOL


def is_in_bowl(s: SceneState, x: str) -> bool:
    """X's centre over the bowl's free floor (inner half minus a block half, + slack), resting low."""
    off = np.abs(_xy(s.positions[x]) - _xy(s.bowl_pos))
    lim = BOWL_INNER_HALF - BLOCK_HALF + BOWL_XY_TOL
    return bool(np.all(off <= lim)) and float(s.positions[x][2]) <= BOWL_MAX_Z


def is_lifted(s: SceneState, x: str, min_bottom: float = LIFT_MIN_HEIGHT) -> bool:
    """X's bottom face at least `min_bottom` above the table."""
    return float(s.positions[x][2]) - BLOCK_HALF >= min_bottom


def reference_kept(s: SceneState, y: str) -> bool:
    """The reference block was not dragged along (moved at most REFERENCE_MAX_SHIFT)."""
    return float(np.linalg.norm(_xy(s.positions[y]) - _xy(s.initial_positions[y]))) <= REFERENCE_MAX_SHIFT


def failure_reason(ins: Instruction, s: SceneState) -> str | None:
    """Which of `check_success`'s checks `s` fails first, in its order, as a short label (None on success): what a
    diagnostic tabulates over failed episodes. Placement labels say how X missed Y: "too far", "too close" (centres
    nearer than a block for a direction), "wrong side" (the angle), or "not on the table" (lifted, stacked, in the bowl)."""
    if check_success(ins, s):
        return None
    x, y, rel = ins.obj, ins.ref, ins.relation
    if ins.verb == "pick":
        return "not lifted high enough"
    if ins.verb == "push" and s.max_bottom.get(x, 0.0) > PUSH_MAX_LIFT:
        return "pushed block lifted"
    if not settled(s, x):
        return "still held" if s.grasped == x else "still moving"
    if rel == "into bowl":
        return "not in the bowl"
    if not reference_kept(s, y):
        return "reference block moved"
    if rel == "on":
        return "not on the reference block"
    if not (on_table(s, x) and on_table(s, y)):
        return "not on the table"
    dist = float(np.linalg.norm(_xy(s.positions[x]) - _xy(s.positions[y])))
    if rel == "near" or dist > DIRECTION_MAX_DIST:
        return "too far"
    return "too close" if dist < DIRECTION_MIN_DIST else "wrong side"


def check_success(ins: Instruction, s: SceneState) -> bool:
    """Whether `s` satisfies `ins` (exact, from simulator state)."""
    x, y, rel = ins.obj, ins.ref, ins.relation
    if ins.verb == "pick":
        return is_lifted(s, x, BOWL_RIM_Z + FROM_BOWL_CLEARANCE if rel == "from bowl" else LIFT_MIN_HEIGHT)
    if ins.verb == "push" and s.max_bottom.get(x, 0.0) > PUSH_MAX_LIFT:
        return False
    if not settled(s, x):
        return False
    if rel == "into bowl":
        return is_in_bowl(s, x)
    if not reference_kept(s, y):
        return False
    if rel == "near":
        return is_near(s, x, y)
    if rel == "on":
        return is_on(s, x, y)
    return is_direction(s, x, y, rel)

