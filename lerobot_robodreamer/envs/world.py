"""The tabletop world: geometry constants, object colours, and the MJCF model generated from them.

Pure Python (no mujoco import), so configs and task code can read the geometry cheaply.

World frame (metres): the table surface is the plane z = 0; the fixed front camera looks along +y, so
image-right is +x ("to the right of"), image-up/away is +y ("behind"), towards the camera is -y
("in front of"). Everything is sized to stay legible at 32x32 pixels: 8 cm cubes on a ~0.5 m square
workspace, about 5 px per block at 32 px and 10 px at 64 px.
"""

from __future__ import annotations

from dataclasses import dataclass

# --- Objects -------------------------------------------------------------------------------------
BLOCK_HALF = 0.04  # half edge of every cube (m): 8 cm cubes
BLOCK_MASS = 0.2  # kg
# Instruction colours first (the four the templates name), then distractor colours for harder variants.
# Hues are >= 30 degrees apart and fully saturated so that colour thresholds separate them even after
# downsampling; the table, bowl and gripper are low-saturation greys so they never match a block.
BLOCK_COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.08, 0.08),
    "green": (0.10, 0.70, 0.15),
    "blue": (0.10, 0.25, 0.90),
    "yellow": (0.92, 0.85, 0.08),
}
DISTRACTOR_COLORS: dict[str, tuple[float, float, float]] = {
    "purple": (0.55, 0.12, 0.80),
    "orange": (0.95, 0.50, 0.05),
    "cyan": (0.05, 0.80, 0.85),
}  # at most 3: with 7 blocks and the bowl a solvable random layout is still found quickly
TABLE_RGB = (0.50, 0.47, 0.44)
BOWL_RGB = (0.93, 0.93, 0.93)
GRIPPER_RGB = (0.22, 0.22, 0.24)

# --- Bowl (an open square tray; called "bowl" in instructions) ------------------------------------
BOWL_INNER_HALF = 0.08  # half width of the free floor inside the walls
BOWL_WALL = 0.01  # wall thickness
BOWL_WALL_HEIGHT = 0.04  # wall height above the floor top
BOWL_FLOOR = 0.008  # floor thickness; the floor top is at z = BOWL_FLOOR
BOWL_OUTER_HALF = BOWL_INNER_HALF + BOWL_WALL
BOWL_RIM_Z = BOWL_FLOOR + BOWL_WALL_HEIGHT

# --- Workspace -------------------------------------------------------------------------------------
WORKSPACE_HALF = 0.19  # |x|, |y| bound for block centres
BOWL_CENTER_HALF = 0.14  # |x|, |y| bound for the bowl centre (keeps the whole tray in view)
TCP_Z_MIN = 0.04  # lowest tool-centre-point height: fingertips stay 5 mm above the table
TCP_Z_MAX = 0.26
TCP_XY_HALF = 0.28  # the gripper may reach a little past the object area (to push from outside)

# --- Gripper (mocap-driven hand with two slide fingers closing along x) ----------------------------
FINGER_HALF = (0.008, 0.02, 0.035)  # half sizes of a finger box; the TCP is at finger mid-height
FINGER_OPEN_GAP_HALF = 0.055  # inner faces at +-5.5 cm when open (block half is 4 cm)
FINGER_TRAVEL = FINGER_OPEN_GAP_HALF  # inward travel from open to fully closed (faces touching)
GRASP_RULES = ("inner_faces", "open_gap")  # when touching fingers weld a block (RoboDreamerTabletopEnv's grasp_rule)
DEFAULT_GRASP_RULE = GRASP_RULES[0]  # since session 42; "open_gap" is the rule of every number recorded before it
PALM_HALF = (0.075, 0.02, 0.01)
HOME_TCP = (0.0, 0.25, 0.16)  # gripper start: behind the blocks, at the top edge of the view (occludes none)

# --- Simulation and camera -------------------------------------------------------------------------
TIMESTEP = 0.002  # physics step (s)
CONTROL_HZ = 10  # env steps per second; each env step runs 1 / (CONTROL_HZ * TIMESTEP) physics steps
CAMERA_POS = (0.0, -0.47, 0.66)
CAMERA_TARGET = (0.0, 0.0, 0.0)
CAMERA_FOVY = 42.0


@dataclass(frozen=True)
class WorldSpec:
    """Which blocks exist: the instruction colours plus `n_distractors` distractor colours."""

    n_distractors: int = 0

    def __post_init__(self):
        if not 0 <= self.n_distractors <= len(DISTRACTOR_COLORS):
            raise ValueError(
                f"n_distractors={self.n_distractors} is out of range: expected 0..{len(DISTRACTOR_COLORS)} "
                f"(distractor colours: {', '.join(DISTRACTOR_COLORS)}); more blocks do not fit on the table "
                "with room left to solve every task."
            )

    @property
    def colors(self) -> dict[str, tuple[float, float, float]]:
        extra = dict(list(DISTRACTOR_COLORS.items())[: self.n_distractors])
        return {**BLOCK_COLORS, **extra}

    @property
    def block_names(self) -> list[str]:
        return list(self.colors)


def _camera_xyaxes() -> str:
    """Camera frame for a look-at from CAMERA_POS to CAMERA_TARGET, image-right = world +x.

    MuJoCo cameras look along their -z axis; with x = (1, 0, 0) and forward f (f_x = 0), the image-up
    axis is y = (-f) x x = (0, -f_z, f_y).
    """
    f = [t - p for t, p in zip(CAMERA_TARGET, CAMERA_POS, strict=True)]
    norm = sum(c * c for c in f) ** 0.5
    _, fy, fz = (c / norm for c in f)
    return f"1 0 0 0 {-fz:.6f} {fy:.6f}"


def _rgba(rgb: tuple[float, float, float]) -> str:
    return f"{rgb[0]} {rgb[1]} {rgb[2]} 1"


def build_mjcf(spec: WorldSpec, image_size: int = 64) -> str:
    """The MJCF XML of the world for `spec`. Blocks, bowl and hand positions are set at reset."""
    fx, fy, fz = FINGER_HALF
    px, py, pz = PALM_HALF
    offscreen = max(int(image_size), 64)
    wall_z = BOWL_FLOOR + BOWL_WALL_HEIGHT / 2
    wall_c = BOWL_INNER_HALF + BOWL_WALL / 2
    bowl = "\n".join(
        [
            f'<geom name="bowl_floor" type="box" pos="0 0 {BOWL_FLOOR / 2}" '
            f'size="{BOWL_OUTER_HALF} {BOWL_OUTER_HALF} {BOWL_FLOOR / 2}" rgba="{_rgba(BOWL_RGB)}"/>',
            *(
                f'<geom name="bowl_wall_{n}" type="box" pos="{sx * wall_c} {sy * wall_c} {wall_z}" '
                f'size="{hx} {hy} {BOWL_WALL_HEIGHT / 2}" rgba="{_rgba(BOWL_RGB)}"/>'
                for n, sx, sy, hx, hy in (
                    ("e", 1, 0, BOWL_WALL / 2, BOWL_OUTER_HALF),
                    ("w", -1, 0, BOWL_WALL / 2, BOWL_OUTER_HALF),
                    ("n", 0, 1, BOWL_INNER_HALF, BOWL_WALL / 2),
                    ("s", 0, -1, BOWL_INNER_HALF, BOWL_WALL / 2),
                )
            ),
        ]
    )
    blocks = "\n".join(
        f'<body name="block_{name}" pos="0 0 {BLOCK_HALF}"><freejoint name="block_{name}"/>'
        f'<geom name="block_{name}" type="box" size="{BLOCK_HALF} {BLOCK_HALF} {BLOCK_HALF}" '
        f'mass="{BLOCK_MASS}" rgba="{_rgba(rgb)}"/></body>'
        for name, rgb in spec.colors.items()
    )
    welds = "\n".join(
        f'<weld name="grasp_{name}" body1="hand" body2="block_{name}" active="false" solref="0.01 1"/>'
        for name in spec.colors
    )
    finger_x = FINGER_OPEN_GAP_HALF + fx
    fingers = "\n".join(
        f'<body name="finger_{side}" pos="{sign * finger_x} 0 0">'
        f'<joint name="finger_{side}" type="slide" axis="{-sign} 0 0" range="0 {FINGER_TRAVEL}" damping="4"/>'
        f'<geom name="finger_{side}" type="box" size="{fx} {fy} {fz}" mass="0.05" rgba="{_rgba(GRIPPER_RGB)}"/>'
        f"</body>"
        for side, sign in (("l", -1), ("r", 1))
    )
    actuators = "\n".join(
        f'<position name="finger_{side}" joint="finger_{side}" kp="400" ctrlrange="0 {FINGER_TRAVEL}" '
        f'forcerange="-20 20"/>'
        for side in ("l", "r")
    )
    return f"""<mujoco model="robodreamer_tabletop">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{TIMESTEP}" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="{offscreen}" offheight="{offscreen}"/>
    <quality shadowsize="512" offsamples="4"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>
  <default><geom friction="0.9 0.005 0.0001"/></default>
  <worldbody>
    <light name="key" directional="true" pos="0.3 -0.3 1.5" dir="-0.15 0.2 -1" diffuse="0.45 0.45 0.45"
           specular="0 0 0" castshadow="true"/>
    <geom name="table" type="box" pos="0 0 -0.02" size="0.8 0.8 0.02" rgba="{_rgba(TABLE_RGB)}"/>
    <camera name="front" pos="{CAMERA_POS[0]} {CAMERA_POS[1]} {CAMERA_POS[2]}" xyaxes="{_camera_xyaxes()}"
            fovy="{CAMERA_FOVY}"/>
    <body name="bowl" pos="0 0.1 0">
      {bowl}
    </body>
    <body name="hand" mocap="true" pos="{HOME_TCP[0]} {HOME_TCP[1]} {HOME_TCP[2]}">
      <site name="tcp" size="0.005" rgba="0 0 0 0"/>
      <geom name="palm" type="box" pos="0 0 {fz + pz}" size="{px} {py} {pz}" rgba="{_rgba(GRIPPER_RGB)}"/>
      {fingers}
    </body>
    {blocks}
  </worldbody>
  <contact><exclude body1="finger_l" body2="finger_r"/></contact>
  <equality>
    {welds}
  </equality>
  <actuator>
    {actuators}
  </actuator>
</mujoco>
"""
