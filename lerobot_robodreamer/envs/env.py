"""`RoboDreamerTabletopEnv`: the gymnasium env of the tabletop benchmark (MuJoCo, headless rendering).

Observation: ``{"pixels": (H, W, 3) uint8, "agent_pos": (4,) float32}`` with agent_pos = tool-centre
point xyz (m) + finger closure (0 open .. 1 closed). Action: (4,) float32 in [-1, 1] = TCP
displacement (dx, dy, dz) x ``max_displacement`` metres per step (default 0.04 m, i.e. 0.4 m/s at
10 Hz) + gripper command (> 0 close, <= 0 open). Control at ``metadata["render_fps"]`` = 10 Hz.

Layouts and (for split tasks) the instruction are a pure function of the reset seed, so a seed
reproduces pixels and states exactly. ``reset(options={"instruction": text})`` overrides the
instruction of one episode (used by the demonstration writer).
"""

from __future__ import annotations

import os

# Headless rendering by default (EGL works on a CPU through Mesa); an explicit MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from .layout import LAYOUT_SEEDS, expert_target, instruction_layout_rng, plan_push, sample_layout
from .split import resolve_task
from .tasks import LIFT_MIN_HEIGHT, Instruction, SceneState, check_success, parse_task
from .world import (
    BLOCK_HALF,
    CONTROL_HZ,
    DEFAULT_GRASP_RULE,
    FINGER_HALF,
    FINGER_OPEN_GAP_HALF,
    FINGER_TRAVEL,
    GRASP_RULES,
    HOME_TCP,
    TCP_XY_HALF,
    TCP_Z_MAX,
    TCP_Z_MIN,
    TIMESTEP,
    WorldSpec,
    build_mjcf,
)

REWARD_TYPES = ("sparse", "progress")
PROGRESS_CAP = 0.99  # a "progress" reward below success, so max reward 1 still means success

ACTION_DIM = 4
STATE_DIM = 4
DEFAULT_MAX_DISPLACEMENT = 0.04  # metres of TCP travel per step at action magnitude 1
DEFAULT_EPISODE_LENGTH = 80
SETTLE_SUBSTEPS = 25  # physics steps run after placing the blocks, before the first observation
HOME_JITTER = 0.03  # +- metres of seeded jitter on the gripper's start position
GRASP_CHECK_EVERY = 5  # substeps between checks for a two-finger contact (grasp)


class RoboDreamerTabletopEnv(gym.Env):
    """Tabletop with four coloured blocks, a bowl and a two-finger mocap gripper.

    Args:
        task: one template instruction ("move red block near blue block") or a split name
            ("train", "test_unseen", "test_seen"; an instruction is drawn per episode from the seed).
        image_size: rendered square resolution (pixels).
        n_distractors: extra blocks in distractor colours (0..3), never named by instructions.
        max_displacement: metres of TCP travel per step for an action of magnitude 1.
        episode_length: steps before truncation (``_max_episode_steps``).
        terminate_on_success: end the episode at the first successful state.
        include_goal_image: add ``info["goal_image"]`` (the expert's final frame) on reset; costs a rollout.
        goal_image_in_observation: also return the goal image as a second camera, ``pixels`` becoming
            ``{"image": frame, "goal_image": goal}`` (what `lerobot-eval` turns into
            ``observation.images.image`` / ``observation.images.goal_image``); computed once per reset.
        reward_type: ``"sparse"``, 1 on success else 0 (the benchmark's reward), or ``"progress"``:
            1 on success, else the fraction of the way done (`progress`), for graded comparisons where
            success is rare; lerobot-eval's ``max_rewards`` is then the best progress of an episode.
        layout_seed: ``"episode"``, the layout drawn from the reset seed alone (the benchmark's recorded numbers):
            the instruction's two blocks are placed first, so instructions of one template with the colours
            swapped share their geometry at each seed and their outcomes are correlated; or ``"instruction"``,
            drawn from the seed and the instruction's text together, so every instruction gets its own layouts
            (independent episodes across instructions; the instruction of a split task is still drawn from the seed).
        grasp_rule: when two touching fingers weld a block to the hand. ``"inner_faces"`` (default since
            session 42): the block's centre lies between the fingers' inner faces where they are now, so a closed
            paddle pressed against or onto a block does not pick it up. ``"open_gap"``: within the faces' open
            positions, which welded blocks that a closed paddle pushed from outside (with the fingers crossed at
            their travel limit); every number recorded before session 42 used it.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        task: str = "move red block near blue block",
        image_size: int = 64,
        n_distractors: int = 0,
        max_displacement: float = DEFAULT_MAX_DISPLACEMENT,
        episode_length: int = DEFAULT_EPISODE_LENGTH,
        terminate_on_success: bool = True,
        include_goal_image: bool = False,
        render_mode: str = "rgb_array",
        goal_image_in_observation: bool = False,
        reward_type: str = "sparse",
        layout_seed: str = "episode",
        grasp_rule: str = DEFAULT_GRASP_RULE,
    ):
        super().__init__()
        if grasp_rule not in GRASP_RULES:
            raise ValueError(f"grasp_rule={grasp_rule!r}: expected one of {GRASP_RULES}.")
        self.grasp_rule = grasp_rule
        if layout_seed not in LAYOUT_SEEDS:
            raise ValueError(f"layout_seed={layout_seed!r}: expected one of {LAYOUT_SEEDS}.")
        self.layout_seed = layout_seed
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type={reward_type!r}: expected one of {REWARD_TYPES}.")
        self.reward_type = reward_type
        if render_mode != "rgb_array":
            raise ValueError(f"render_mode={render_mode!r} is not supported: expected 'rgb_array'.")
        if not 8 <= int(image_size) <= 1024:
            raise ValueError(f"image_size={image_size} is out of range: expected 8..1024 pixels.")
        if not max_displacement > 0 or int(episode_length) < 1:
            raise ValueError(
                f"max_displacement={max_displacement} and episode_length={episode_length} must be positive."
            )
        self._task_arg = task
        self._instructions = resolve_task(task)
        self.spec_world = WorldSpec(n_distractors=n_distractors)
        self.image_size = int(image_size)
        self.max_displacement = float(max_displacement)
        self._max_episode_steps = int(episode_length)
        self.terminate_on_success = terminate_on_success
        self.include_goal_image = include_goal_image
        self.goal_image_in_observation = goal_image_in_observation
        self._goal_frame: np.ndarray | None = None
        self.render_mode = render_mode
        self._init_kwargs = dict(
            image_size=image_size, n_distractors=n_distractors, max_displacement=max_displacement,
            episode_length=episode_length, terminate_on_success=terminate_on_success, layout_seed=layout_seed,
            grasp_rule=grasp_rule,
        )  # fmt: skip
        frame_space = gym.spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({"image": frame_space, "goal_image": frame_space})
                if goal_image_in_observation else frame_space,
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32),
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)

        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.spec_world, self.image_size))
        self.data = mujoco.MjData(self.model)
        self._n_substeps = round(1.0 / (CONTROL_HZ * TIMESTEP))
        m = self.model
        bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self._blocks = self.spec_world.block_names
        self._block_body = {b: bid(f"block_{b}") for b in self._blocks}
        self._body_block = {v: k for k, v in self._block_body.items()}
        self._block_qadr = {b: m.jnt_qposadr[m.body_jntadr[i]] for b, i in self._block_body.items()}
        self._block_vadr = {b: m.jnt_dofadr[m.body_jntadr[i]] for b, i in self._block_body.items()}
        self._eq = {b: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"grasp_{b}") for b in self._blocks}
        self._hand, self._bowl = bid("hand"), bid("bowl")
        self._fingers = (bid("finger_l"), bid("finger_r"))
        self._finger_qadr = [m.jnt_qposadr[m.body_jntadr[f]] for f in self._fingers]
        self._tcp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._renderer = None
        self._frame: np.ndarray | None = None
        self.instruction: Instruction = self._instructions[0]
        self.episode_seed: int | None = None
        self._grasped: str | None = None
        self._target = np.array(HOME_TCP, dtype=float)
        self._initial: dict[str, np.ndarray] = {}
        self._max_bottom: dict[str, float] = {}
        self._steps = 0

    # --- LeRobot-facing attributes -------------------------------------------------------------
    @property
    def task_description(self) -> str:
        """The current episode's instruction (LeRobot's eval reads it with ``env.call``)."""
        return self.instruction.text

    @property
    def task(self) -> str:
        return self.instruction.text

    # --- gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        self.episode_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        rng = np.random.default_rng(self.episode_seed)
        if options.get("instruction") is not None:
            self.instruction = parse_task(options["instruction"])
        else:
            self.instruction = self._instructions[int(rng.integers(len(self._instructions)))]
        if self.layout_seed == "instruction":
            rng = instruction_layout_rng(self.episode_seed, self.instruction.text)
        layout = sample_layout(self.instruction, self.spec_world, rng)

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        m.body_pos[self._bowl] = layout.bowl_pos
        for b, p in layout.positions.items():
            q = self._block_qadr[b]
            d.qpos[q : q + 3] = p
            d.qpos[q + 3 : q + 7] = (1.0, 0.0, 0.0, 0.0)
        home = np.array(HOME_TCP) + np.r_[rng.uniform(-HOME_JITTER, HOME_JITTER, size=2), 0.0]
        self._target = home
        d.mocap_pos[0] = home
        d.eq_active[:] = 0
        d.ctrl[:] = 0.0
        self._grasped = None
        mujoco.mj_forward(m, d)
        for _ in range(SETTLE_SUBSTEPS):
            mujoco.mj_step(m, d)
        self._initial = {b: self._block_pos(b).copy() for b in self._blocks}
        self._max_bottom = {b: float(p[2]) - BLOCK_HALF for b, p in self._initial.items()}
        self._steps = 0
        self._frame = None
        info = {"is_success": bool(check_success(self.instruction, self.scene_state()))}
        self._goal_frame = None
        if self.include_goal_image or self.goal_image_in_observation or options.get("goal_image"):
            self._goal_frame = self.render_goal()
            info["goal_image"] = self._goal_frame
        return self._obs(), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (ACTION_DIM,):
            raise ValueError(
                f"action must have shape ({ACTION_DIM},) = (dx, dy, dz, gripper) in [-1, 1], got shape {a.shape}."
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}.")
        a = np.clip(a, -1.0, 1.0)
        start = self._target.copy()
        lo = np.array([-TCP_XY_HALF, -TCP_XY_HALF, TCP_Z_MIN])
        hi = np.array([TCP_XY_HALF, TCP_XY_HALF, TCP_Z_MAX])
        self._target = np.clip(start + a[:3].astype(float) * self.max_displacement, lo, hi)
        close = bool(a[3] > 0)
        self.data.ctrl[:] = FINGER_TRAVEL if close else 0.0
        if not close and self._grasped is not None:
            self.data.eq_active[self._eq[self._grasped]] = 0  # release: the block falls / settles
            self._grasped = None
        for k in range(self._n_substeps):
            # Interpolate the mocap target across the substeps: a kinematic jump would hit blocks hard.
            self.data.mocap_pos[0] = start + (k + 1) / self._n_substeps * (self._target - start)
            mujoco.mj_step(self.model, self.data)
            if close and self._grasped is None and k % GRASP_CHECK_EVERY == 0:
                self._try_grasp()
        for b in self._blocks:
            self._max_bottom[b] = max(self._max_bottom[b], float(self._block_pos(b)[2]) - BLOCK_HALF)
        self._steps += 1
        self._frame = None
        success = bool(check_success(self.instruction, self.scene_state()))
        terminated = success and self.terminate_on_success
        truncated = self._steps >= self._max_episode_steps and not terminated
        reward = float(success) if success or self.reward_type == "sparse" else PROGRESS_CAP * self.progress()
        return self._obs(), reward, terminated, truncated, {"is_success": success}

    def progress(self) -> float:
        """How far the instructed block got, in [0, 1]: the closed fraction of its initial xy distance to
        where the expert would put it, or for "pick" of the lift the success check asks for. A measure
        for comparisons when success is rare (not in the paper); success is still only `check_success`."""
        obj = self.instruction.obj
        if self.instruction.verb == "pick":
            start = float(self._initial[obj][2]) - BLOCK_HALF
            now = float(self._block_pos(obj)[2]) - BLOCK_HALF
            return float(np.clip((now - start) / max(LIFT_MIN_HEIGHT - start, 1e-6), 0.0, 1.0))
        target = self.expert_target()
        start = np.linalg.norm(self._initial[obj][:2] - target)
        now = np.linalg.norm(self._block_pos(obj)[:2] - target)
        return float(np.clip(1.0 - now / max(start, 1e-6), 0.0, 1.0))

    def render(self) -> np.ndarray:
        """The current frame from the front camera, (image_size, image_size, 3) uint8."""
        if self._frame is None:
            if self._renderer is None:  # created lazily: the GL context is per process
                self._renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
            self._renderer.update_scene(self.data, camera="front")
            self._frame = self._renderer.render().copy()
        return self._frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- privileged state (expert, success checks, tests) ----------------------------------------
    def scene_state(self) -> SceneState:
        """The simulator state the success checks read."""
        return SceneState(
            positions={b: self._block_pos(b).copy() for b in self._blocks},
            initial_positions=self._initial,
            bowl_pos=self.model.body_pos[self._bowl].copy(),
            grasped=self._grasped,
            speeds={b: float(np.linalg.norm(self.data.qvel[v : v + 3])) for b, v in self._block_vadr.items()},
            max_bottom=dict(self._max_bottom),
        )

    @property
    def tcp(self) -> np.ndarray:
        """Commanded tool-centre point (m); the hand is kinematic, so it is also the measured one."""
        return self._target.copy()

    @property
    def grasped(self) -> str | None:
        return self._grasped

    def expert_target(self) -> np.ndarray | None:
        """Where the expert brings the instruction's block (xy), from the initial layout."""
        return expert_target(self.instruction, self._initial, self.model.body_pos[self._bowl])

    def push_plan(self) -> list[np.ndarray] | None:
        """The axis-aligned push path (xy waypoints of X's centre) from the initial layout."""
        return plan_push(self.instruction, self._initial, self.model.body_pos[self._bowl])

    def render_goal(self) -> np.ndarray:
        """The final frame of the scripted expert run from this episode's seed and instruction.

        The expert backs off for a few steps after succeeding, so the goal is not hidden by the gripper.
        """
        from .expert import RETREAT_STEPS, record_expert

        clone = RoboDreamerTabletopEnv(task=self.instruction.text, **self._init_kwargs)
        try:
            obs, _ = clone.reset(seed=self.episode_seed)
            return record_expert(clone, obs, retreat_steps=RETREAT_STEPS).observations[-1]["pixels"]
        finally:
            clone.close()

    def snapshot(self) -> dict:
        """Everything `step` reads or writes, for `restore`: look ahead (e.g. an oracle plan) and come back.

        MuJoCo's integration state (qpos, qvel, ctrl, mocap, eq_active, warm start, ...) plus the grasp
        weld's pose, which `_try_grasp` writes into the *model*, and this class's own episode state.
        """
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, physics, spec)
        return {"physics": physics, "eq_data": self.model.eq_data.copy(), "target": self._target.copy(),
                "grasped": self._grasped, "max_bottom": dict(self._max_bottom), "steps": self._steps}

    def restore(self, snap: dict) -> None:
        """Return to a `snapshot` of this episode: the next `step` is exactly as if nothing ran since."""
        mujoco.mj_setState(self.model, self.data, snap["physics"], mujoco.mjtState.mjSTATE_INTEGRATION)
        self.model.eq_data[:] = snap["eq_data"]
        mujoco.mj_forward(self.model, self.data)  # positions derived from qpos (site_xpos of the state)
        self._target = snap["target"].copy()
        self._grasped = snap["grasped"]
        self._max_bottom = dict(snap["max_bottom"])
        self._steps = snap["steps"]
        self._frame = None

    # --- internals --------------------------------------------------------------------------------
    def _block_pos(self, b: str) -> np.ndarray:
        q = self._block_qadr[b]
        return self.data.qpos[q : q + 3]

    def _opening(self) -> float:
        closure = np.mean([self.data.qpos[q] for q in self._finger_qadr]) / FINGER_TRAVEL
        return float(np.clip(closure, 0.0, 1.0))

    def _obs(self) -> dict[str, np.ndarray]:
        tcp = self.data.site_xpos[self._tcp_site]
        frame = self.render().copy()
        return {
            "pixels": {"image": frame, "goal_image": self._goal_frame.copy()} if self.goal_image_in_observation else frame,
            "agent_pos": np.r_[tcp, self._opening()].astype(np.float32),
        }

    def _try_grasp(self) -> None:
        """Weld the block that both fingers touch to the hand, at its current relative pose."""
        touching: list[set[str]] = [set(), set()]
        gb = self.model.geom_bodyid
        for c in self.data.contact[: self.data.ncon]:
            b1, b2 = gb[c.geom1], gb[c.geom2]
            for i, f in enumerate(self._fingers):
                if f in (b1, b2):
                    other = b2 if b1 == f else b1
                    if other in self._body_block:
                        touching[i].add(self._body_block[other])
        d, h = self.data, self._hand
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, d.xquat[h])
        for b in sorted(touching[0] & touching[1]):
            o = self._block_body[b]
            relpos = np.zeros(3)
            mujoco.mju_rotVecQuat(relpos, d.xpos[o] - d.xpos[h], inv)
            # Held means between the fingers' inner faces, not touched by two fingertips from outside.
            within = np.abs(relpos) <= (FINGER_OPEN_GAP_HALF, BLOCK_HALF, FINGER_HALF[2])
            if self.grasp_rule == "inner_faces":  # ... where the faces are now: a closed paddle holds nothing
                left, right = (FINGER_OPEN_GAP_HALF - d.qpos[q] for q in self._finger_qadr)  # faces at -left, +right
                within[0] = -left < relpos[0] < right
            if within.all():
                break
        else:
            return
        relquat = np.zeros(4)
        mujoco.mju_mulQuat(relquat, inv, d.xquat[o])
        eq = self._eq[b]
        self.model.eq_data[eq, 3:6] = relpos
        self.model.eq_data[eq, 6:10] = relquat
        d.eq_active[eq] = 1
        self._grasped = b
