"""How an RT-1-style RLDS dataset maps onto LeRobot features.

Open X-Embodiment datasets share RLDS's episode/steps layout but not their key names, state layout or
gripper convention. A `RLDSMapping` says, for one dataset, which flattened TFDS keys make the camera, the
instruction, the state vector and the action vector; the converter itself is generic. Converting another
dataset with RT-1-style episodes (one camera, one instruction, float state and action parts) means
registering a mapping, not writing a converter: see docs/rt1_converter.md.

Gripper action conventions (`GRIPPER_CONVENTIONS`), and what the converter stores
----------------------------------------------------------------------------------
The stored gripper action is always the *absolute* target closedness in [0, 1], 1 = closed, 0 = open:
the same meaning as RT-1's state `gripper_closed`, so that state and action agree on what "1" means.

- ``relative`` (RT-1 `gripper_closedness_action`): a command relative to the current gripper state,
  +1 = close, -1 = open, 0 = keep as is (published values are in [-1, 1]). Converted by holding the last
  command: values above +0.1 set 1 (closed), below -0.1 set 0 (open), anything between keeps the previous
  target. Before the first command the gripper is taken to be in the opposite state of that command (a
  first "close" means it was open), and open if the episode never commands it; this is the rule of the
  Open X-Embodiment / Octo `rel2abs_gripper_actions` transform.
- ``absolute_closed``: already absolute, 1 = closed; stored as is (clipped to [0, 1]).
- ``absolute_open``: absolute, 1 = open (e.g. Bridge); stored as ``1 - value``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GRIPPER_CONVENTIONS = ("relative", "absolute_closed", "absolute_open")
_RELATIVE_THRESHOLD = 0.1


@dataclass(frozen=True)
class StepPart:
    """A per-step float feature (or a slice of it) that makes part of the state or action vector.

    `key` is the flattened TFDS key (``steps/observation/base_pose_tool_reached``) and `names` name the
    dimensions taken. With `offset` None the whole feature is used and must have exactly ``len(names)``
    elements per step (a mismatch with features.json is an error, not a silent truncation); with an int it
    is the slice ``offset : offset + len(names)``, for packed vectors such as a ``steps/action`` holding
    [6 arm deltas, gripper] in one tensor.
    """

    key: str
    names: tuple[str, ...]
    offset: int | None = None

    @property
    def start(self) -> int:
        return self.offset or 0


@dataclass(frozen=True)
class RLDSMapping:
    """Feature keys and conventions of one RT-1-style RLDS dataset.

    Output per frame: image (H, W, 3) uint8 from `image_key` (JPEG), state = concat(`state_parts`),
    action = concat(`action_parts`) + [gripper target from `gripper_action`, per `gripper_convention`],
    task = `instruction_key` decoded as UTF-8.
    """

    name: str  # the --mapping name
    tfds_name: str  # `name` in dataset_info.json; checked so a mapping is not applied to the wrong dataset
    image_key: str
    instruction_key: str
    state_parts: tuple[StepPart, ...]
    action_parts: tuple[StepPart, ...]
    gripper_action: StepPart | None
    gripper_convention: str
    fps: int
    robot_type: str
    # (H, W) stored by default; None keeps the source size. `--image-size H W` overrides it.
    image_size: tuple[int, int] | None = None
    split: str = "train"
    description: str = field(default="", compare=False)

    def __post_init__(self):
        if self.gripper_action is not None and self.gripper_convention not in GRIPPER_CONVENTIONS:
            raise ValueError(
                f"Mapping {self.name!r}: gripper_convention must be one of {GRIPPER_CONVENTIONS}, "
                f"got {self.gripper_convention=}."
            )
        if not self.state_parts or not (self.action_parts or self.gripper_action):
            raise ValueError(f"Mapping {self.name!r}: needs at least one state part and one action part.")
        if self.gripper_action is not None and len(self.gripper_action.names) != 1:
            raise ValueError(f"Mapping {self.name!r}: the gripper action is one value, got {self.gripper_action=}.")

    @property
    def state_names(self) -> list[str]:
        return [n for part in self.state_parts for n in part.names]

    @property
    def action_names(self) -> list[str]:
        tail = list(self.gripper_action.names) if self.gripper_action is not None else []
        return [n for part in self.action_parts for n in part.names] + tail

    @property
    def float_parts(self) -> list[StepPart]:
        """Every float feature the conversion reads: state parts, action parts, the gripper action."""
        return [*self.state_parts, *self.action_parts, *([self.gripper_action] if self.gripper_action else [])]


def absolute_gripper_target(values: np.ndarray, convention: str) -> np.ndarray:
    """Gripper command (T,) in `convention` -> absolute target closedness (T,) float32, 1 = closed, 0 = open."""
    values = np.asarray(values, dtype=np.float32)
    if convention == "absolute_closed":
        return np.clip(values, 0.0, 1.0)
    if convention == "absolute_open":
        return 1.0 - np.clip(values, 0.0, 1.0)
    if convention != "relative":
        raise ValueError(f"Unknown gripper convention {convention!r}; expected one of {GRIPPER_CONVENTIONS}.")
    commands = np.where(values > _RELATIVE_THRESHOLD, 1.0, np.where(values < -_RELATIVE_THRESHOLD, 0.0, np.nan))
    issued = np.flatnonzero(~np.isnan(commands))
    target = 0.0 if len(issued) == 0 else 1.0 - commands[issued[0]]  # opposite of the first command
    out = np.empty_like(values)
    for t, command in enumerate(commands):
        if not np.isnan(command):
            target = command
        out[t] = target
    return out


# ---- registry -------------------------------------------------------------------------------------------

MAPPINGS: dict[str, RLDSMapping] = {}


def register_mapping(mapping: RLDSMapping) -> RLDSMapping:
    """Make `mapping` available as ``--mapping <mapping.name>``. Registering a name twice raises."""
    if mapping.name in MAPPINGS:
        raise ValueError(f"A mapping named {mapping.name!r} is already registered.")
    MAPPINGS[mapping.name] = mapping
    return mapping


def get_mapping(name: str) -> RLDSMapping:
    if name not in MAPPINGS:
        raise KeyError(f"No dataset mapping named {name!r}; registered: {sorted(MAPPINGS)}.")
    return MAPPINGS[name]


_OBS = "steps/observation/"
_ACT = "steps/action/"

RT1 = register_mapping(
    RLDSMapping(
        name="rt1",
        tfds_name="fractal20220817_data",
        image_key=_OBS + "image",
        instruction_key=_OBS + "natural_language_instruction",
        state_parts=(
            # Tool (end-effector) pose in the robot base frame: position, then a quaternion in the
            # component order RT-1 stores it (not renamed to x/y/z/w, since the source does not say).
            StepPart(
                _OBS + "base_pose_tool_reached",
                ("tool_x", "tool_y", "tool_z", "tool_q0", "tool_q1", "tool_q2", "tool_q3"),
            ),
            StepPart(_OBS + "gripper_closed", ("gripper_closed",)),
        ),
        action_parts=(
            StepPart(_ACT + "world_vector", ("delta_x", "delta_y", "delta_z")),
            StepPart(_ACT + "rotation_delta", ("delta_roll", "delta_pitch", "delta_yaw")),
        ),
        gripper_action=StepPart(_ACT + "gripper_closedness_action", ("gripper_target_closed",)),
        gripper_convention="relative",
        fps=3,
        robot_type="google_robot",
        image_size=None,  # keep RT-1's 256 x 320; `--image-size H W` to shrink
        description="RT-1 / Google Robot (fractal20220817_data): 87,212 episodes, 3 Hz, one 256x320 camera.",
    )
)
