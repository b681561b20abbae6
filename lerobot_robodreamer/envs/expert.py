"""A scripted expert that solves every template from privileged simulator state.

Carry verbs (pick, move, put, place): approach above X, descend, close until both fingers hold X,
lift, travel at a safe height, lower onto the destination surface, open. Push: close the fingers
into a paddle and push X along the layout's axis-aligned legs (`layout.plan_push`), coming down
behind X for each leg and following X's measured position.
Each step it returns the env action (4,) for a proportional move towards the phase's waypoint,
saturated at the env's ``max_displacement``.

The phase is read from the simulator state at every step (`_sync_carry`, `_sync_push`), not carried over
from the expert's own past actions: whoever moved the gripper last (the expert, a learned policy, random
actions), the expert continues from where things are. That makes the oracle plans of `oracle.py` the
continuation a perfect world model would show from any reachable state, and it makes recovery
demonstrations possible (perturb, then let the expert finish). What is remembered: a failed grasp (the
gripper rises to the travel height before it descends again), the closing and releasing waits, a push's
finished legs, and whether a push is under way (it is lost only at PUSH_LOST).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import PUSHER_BACKOFF
from .tasks import SETTLED_MAX_SPEED, check_success
from .world import BLOCK_HALF, BOWL_FLOOR, HOME_TCP

HOVER_Z = 0.15  # empty-gripper travel height of the TCP (fingertips 3.5 cm above block tops)
CARRY_Z = 0.19  # travel height with a block: its bottom ~11 cm above a stacked block
LIFT_DONE_Z = 0.14  # start travelling once the carried block's bottom is this high (TCP z)
PUSH_Z = 0.05  # TCP height while pushing: the palm passes over the block tops
PUSH_CONTACT = 0.06  # TCP-to-block-centre distance along the push direction at contact (slightly long)
PUSH_STEP = 0.035  # block advance per step while pushing (m); smaller near the goal
PUSH_DONE_TOL = 0.008  # stop pushing when X is this close to its destination
PUSH_LOST = 0.035  # lateral TCP offset from the push line at which the expert re-approaches
RETREAT_Z = 0.21  # after the task: up to here (above a two-block stack), then back towards home
RELEASE_GAP = 0.006  # height of the carried block's bottom above the destination surface at release
REACH_TOL = 0.003  # waypoint reached (m)
ALIGN_TOL = 0.006  # xy offset from above X (or behind it, for a push) at which the descent starts (m)
DESCEND_KEEP = 0.015  # below the travel height, a descent goes on (correcting xy) within this xy offset
GRASP_Z_TOL = 0.006  # TCP height above X's centre at which the fingers close
PLACE_TOL = 0.01  # xy offset of the carried block's destination at which it is lowered
PLACED_TOL = 0.02  # a released block this close to its destination (xy) is placed: retreat
PUSH_ZONE_SLACK = 0.02  # a low TCP behind X on the push line, up to this much further back, is pushing
GRASP_TIMEOUT = 5  # steps of closing without a grasp before re-approaching
MAX_RETRIES = 3
RETREAT_STEPS = 6  # demonstrations and goal images: steps of backing off after the first success
PERTURB_LATEST = 30  # recovery demonstrations: the perturbation comes after up to this many expert steps
DETOUR_BEFORE = ("lower", "release", "retreat")  # mid-episode detours: the expert's lead-in stops at these phases


@dataclass
class ScriptedExpert:
    """Call `act()` once per env step after `env.reset()`; `done` turns True after the release."""

    env: object
    phase: str = "approach"
    wait: int = 0
    retries: int = 0
    done: bool = False
    rising: bool = False  # a grasp failed: rise to the travel height before descending again

    def __post_init__(self):
        self.env = getattr(self.env, "unwrapped", self.env)
        ins = self.env.instruction
        self.push = ins.verb == "push"
        self.carry_to = None if ins.verb == "pick" else self.env.expert_target()
        self.leg, self.legs, self.axes = 0, [], []
        if self.push:
            self.legs = self.env.push_plan() or [self.carry_to]
            start = self._x()[:2]
            for end in self.legs:
                d = end - start
                self.axes.append(d / max(float(np.linalg.norm(d)), 1e-9))
                start = end

    # --- helpers -----------------------------------------------------------------------------------
    def _x(self) -> np.ndarray:
        return self.env.scene_state().positions[self.env.instruction.obj]

    def _move(self, waypoint: np.ndarray, close: bool) -> np.ndarray:
        delta = (np.asarray(waypoint, dtype=float) - self.env.tcp) / self.env.max_displacement
        n = float(np.max(np.abs(delta)))
        if n > 1.0:  # keep the direction, saturate the largest axis
            delta = delta / n
        return np.r_[delta, 1.0 if close else -1.0].astype(np.float32)

    def _over(self, waypoint: np.ndarray, close: bool) -> np.ndarray:
        """Move to `waypoint`, rising to the travel height first when low and far (not dragging blocks)."""
        tcp = self.env.tcp
        if tcp[2] < waypoint[2] - 0.02 or (
            tcp[2] < HOVER_Z - 0.02 and float(np.linalg.norm(tcp[:2] - waypoint[:2])) > 0.02
        ):
            return self._move(np.r_[tcp[:2], max(HOVER_Z, waypoint[2])], close)
        return self._move(waypoint, close)

    def _reached(self, waypoint: np.ndarray) -> bool:
        return float(np.max(np.abs(self.env.tcp - waypoint))) <= REACH_TOL

    # --- policy ------------------------------------------------------------------------------------
    def act(self) -> np.ndarray:
        if self.push:
            self._sync_push()
            return self._act_push()
        self._sync_carry()
        return self._act_carry()

    def _sync_carry(self) -> None:
        """Set the carry phase from the state: held or not, where the TCP is relative to X and the target."""
        env, x, tcp = self.env, self._x(), self.env.tcp
        if env.grasped == env.instruction.obj:
            self.rising = False
            if self.carry_to is None:
                self.phase = "lift"
                return
            if self.phase == "release":  # opening: held until the step that opens the fingers
                return
            dest = self.carry_to + (tcp - x)[:2]  # the block may hang off-centre in the fingers
            if float(np.max(np.abs(tcp[:2] - dest))) <= PLACE_TOL:
                self.phase = "lower"
            else:
                self.phase = "travel" if tcp[2] >= LIFT_DONE_Z else "lift"
            return
        if self.carry_to is not None and float(np.max(np.abs(x[:2] - self.carry_to))) <= PLACED_TOL \
                and x[2] <= self._surface_z() + BLOCK_HALF + 0.01:
            state = env.scene_state()
            settling = state.speeds.get(env.instruction.obj, 0.0) > SETTLED_MAX_SPEED
            if self.phase == "release" or settling or check_success(env.instruction, state):
                if self.phase != "release":
                    self.phase, self.done = "retreat", True
                return
            # set down near the destination but the relation does not hold (a policy released it off the
            # mark): pick it up again, below
            self.done = False
        if self.phase == "retreat" and self.done:  # gave up after MAX_RETRIES
            return
        if self.rising:  # after a failed grasp: up to the travel height before trying again
            if tcp[2] >= HOVER_Z - REACH_TOL:
                self.rising = False
            else:
                self.phase = "approach"
                return
        offset = float(np.max(np.abs(tcp[:2] - x[:2])))
        at_grasp_height = tcp[2] - x[2] <= GRASP_Z_TOL
        if self.phase == "close" and offset <= DESCEND_KEEP and at_grasp_height:
            return  # closing: the phase counts its own wait
        if offset <= ALIGN_TOL and at_grasp_height:
            self.phase, self.wait = "close", 0
        elif offset <= ALIGN_TOL or (offset <= DESCEND_KEEP and tcp[2] < HOVER_Z - 0.01):
            self.phase = "descend"
        else:
            self.phase = "approach"

    def _sync_push(self) -> None:
        """Set the push leg (finished legs stay finished) and phase from where the TCP is relative to X."""
        x = self._x()
        while self.leg < len(self.legs) and float(np.dot(self.legs[self.leg] - x[:2], self.axes[self.leg])) <= PUSH_DONE_TOL:
            self.leg += 1
        if self.leg >= len(self.legs):
            return
        u, tcp = self.axes[self.leg], self.env.tcp
        rel = tcp[:2] - x[:2]
        along, lateral = float(np.dot(rel, u)), abs(float(rel[0] * u[1] - rel[1] * u[0]))
        pushing = self.phase == "push"  # hysteresis: a push under way is lost only at PUSH_LOST, as before
        if (tcp[2] <= PUSH_Z + (0.015 if pushing else 0.01) and lateral <= (PUSH_LOST if pushing else PUSH_LOST / 2)
                and -PUSHER_BACKOFF - PUSH_ZONE_SLACK <= along < 0):
            self.phase = "push"
        elif (off_behind := float(np.max(np.abs(rel + PUSHER_BACKOFF * u)))) <= ALIGN_TOL or (
                off_behind <= DESCEND_KEEP and tcp[2] < HOVER_Z - 0.01):
            self.phase = "descend"
        else:
            self.phase = "approach"

    def _act_carry(self) -> np.ndarray:
        env, x = self.env, self._x()
        ins = env.instruction
        if self.phase == "approach":
            return self._over(np.r_[x[:2], HOVER_Z], close=False)
        if self.phase == "descend":
            return self._move(np.r_[x[:2], x[2]], close=False)
        if self.phase == "close":
            self.wait += 1
            if env.grasped == ins.obj:
                self.phase = "lift"
            elif self.wait > GRASP_TIMEOUT:
                self._retry()
            return self._move(env.tcp, close=True)
        if self.phase == "lift":
            wp = np.r_[env.tcp[:2], CARRY_Z]
            if env.tcp[2] >= LIFT_DONE_Z and self.carry_to is not None:
                self.phase = "travel"
            return self._move(wp, close=True)
        offset = env.tcp - x  # the block may hang off-centre in the fingers
        if self.phase == "travel":
            wp = np.r_[self.carry_to + offset[:2], CARRY_Z]
            if self._reached(wp):
                self.phase = "lower"
                return self._act_carry()  # the next phase in this step, not a zero move
            return self._move(wp, close=True)
        if self.phase == "lower":
            wp = np.r_[self.carry_to + offset[:2], self._surface_z() + BLOCK_HALF + RELEASE_GAP + offset[2]]
            if self._reached(wp):
                self.phase, self.wait = "release", 0
                return self._act_carry()  # the next phase in this step, not a zero move
            return self._move(wp, close=True)
        if self.phase == "release":
            self.wait += 1
            if self.wait >= 2:
                self.phase, self.done = "retreat", True
            return self._move(env.tcp, close=False)
        return self._retreat(close=False)

    def _retreat(self, close: bool) -> np.ndarray:
        """Straight up to RETREAT_Z (clear of stacks), then back towards the home pose behind the scene,
        where the gripper hides nothing from the camera."""
        tcp = self.env.tcp
        if tcp[2] < RETREAT_Z - REACH_TOL:
            return self._move(np.r_[tcp[:2], RETREAT_Z], close)
        return self._move(np.r_[HOME_TCP[0], HOME_TCP[1], RETREAT_Z], close)

    def _surface_z(self) -> float:
        ins = self.env.instruction
        if ins.relation == "on":
            return float(self.env.scene_state().positions[ins.ref][2]) + BLOCK_HALF
        if ins.relation == "into bowl":
            return BOWL_FLOOR
        return 0.0

    def _retry(self) -> None:
        self.retries += 1
        self.phase = "approach" if self.retries <= MAX_RETRIES else "retreat"
        self.done = self.retries > MAX_RETRIES
        self.rising = True

    def _act_push(self) -> np.ndarray:
        env, x = self.env, self._x()
        if env.grasped is not None:  # a policy closed the fingers around a block: let go and rise
            return self._move(np.r_[env.tcp[:2], HOVER_Z], close=False)
        if self.leg >= len(self.legs):  # every leg done (`_sync_push` advances them)
            self.phase, self.done = "retreat", True
            return self._retreat(close=True)
        u = self.axes[self.leg]
        if self.phase in ("approach", "descend"):
            behind = x[:2] - PUSHER_BACKOFF * u
            return self._over(np.r_[behind, HOVER_Z if self.phase == "approach" else PUSH_Z], close=True)
        # push (`_sync_push` keeps this phase only on the push line): keep the paddle centred behind X on the
        # leg's axis, advance X by at most PUSH_STEP
        remaining = float(np.dot(self.legs[self.leg] - x[:2], u))
        return self._move(np.r_[x[:2] + u * (min(remaining, PUSH_STEP) - PUSH_CONTACT), PUSH_Z], close=True)


@dataclass
class ExpertEpisode:
    """observations o_0..o_T (env observation dicts) and actions a_0..a_{T-1}; o_T is successful if any."""

    observations: list[dict]
    actions: list[np.ndarray]
    success: bool


def record_expert(env, first_obs: dict, retreat_steps: int = 0, perturb_steps: int = 0,
                  rng: np.random.Generator | None = None, detour_steps: int = 0,
                  detour_latest: int = 0, hover_steps: int = 0) -> ExpertEpisode:
    """Run the expert from a just-reset env (whose reset returned `first_obs`) to the end of the episode.

    With `retreat_steps`, it keeps acting for up to that many steps after the first success (the
    gripper backs off the result, so the last frame shows it unoccluded) as long as the success holds;
    a step that undoes it is dropped and ends the episode.

    A recovery demonstration (`perturb_steps` > 0, for the inverse dynamics, which must act from states off
    the expert's path): the expert first acts for a uniform random number in [0, PERTURB_LATEST] of steps,
    then 1 to `perturb_steps` uniform random actions follow (gripper included, so a held block may drop),
    and the recording starts there: the episode is the expert finishing from a perturbed state. The lead-in
    is not recorded because random actions cannot be read off frames: tried as labelled random motions
    inside demonstrations, they pulled the inverse dynamics' actions towards zero (oracle-plan success 7/16
    -> 1/16, docs/results.md).

    A detour demonstration (`detour_steps` > 0, for the world model, not in the paper): the closed loop's own
    failure as the lead-in. The gripper heads for another block at the travel height (fingers open or closed,
    drawn) for 1 to `detour_steps` steps, and the recording starts there, so the episode is the expert
    finishing from "over the wrong block". Unrecorded, as above. With `detour_latest` > 0 the detour comes in
    mid-episode: the expert first acts for a uniform random number in [0, `detour_latest`] of steps (stopping
    before it lowers the block, DETOUR_BEFORE), and a block
    it holds then is carried along (fingers closed, at the carry height), so the episode starts from "carrying
    it towards the wrong place" as well.

    A hover demonstration (`hover_steps` > 0, for the world model, not in the paper): the closed loop's carry
    failure as the lead-in. The expert carries the block over its goal, up to where it would lower it, and the
    gripper then holds still there, fingers closed, for 1 to `hover_steps` steps; the recording starts there, so
    the episode is the expert lowering and releasing from "held over the goal". Carries only (not push or pick).
    """
    base = getattr(env, "unwrapped", env)
    if perturb_steps < 0:
        raise ValueError(f"record_expert: perturb_steps must be >= 0, got {perturb_steps}.")
    if (perturb_steps or detour_steps or hover_steps) and rng is None:
        raise ValueError("record_expert: perturb_steps, detour_steps or hover_steps > 0 needs an rng (np.random.Generator).")
    if hover_steps < 0 or (hover_steps and (perturb_steps or detour_steps)):
        raise ValueError(f"record_expert: hover_steps must be >= 0 and goes alone, got {hover_steps} with "
                         f"perturb_steps={perturb_steps}, detour_steps={detour_steps}.")
    if detour_steps < 0 or detour_latest < 0:
        raise ValueError(f"record_expert: detour_steps and detour_latest must be >= 0, got {detour_steps} and "
                         f"{detour_latest}.")
    expert = ScriptedExpert(base)
    if detour_steps:
        info = {"is_success": False}
        for _ in range(int(rng.integers(0, detour_latest + 1)) if detour_latest else 0):
            action = expert.act()
            if expert.done or expert.phase in DETOUR_BEFORE:  # a detour after the block is put down shows nothing
                break
            first_obs, _, _, _, info = env.step(action)
        positions = base.scene_state().positions
        wrong = [b for b in positions if b != base.instruction.obj]
        target = positions[wrong[int(rng.integers(len(wrong)))]]
        close = bool(rng.integers(2))
        held = base.grasped is not None
        close, height = (True, CARRY_Z) if held else (close, HOVER_Z)
        for _ in range(int(rng.integers(1, detour_steps + 1)) if not info["is_success"] else 0):
            first_obs, _, _, _, info = env.step(expert._over(np.r_[target[:2], height], close))
            if info["is_success"]:
                break
    elif hover_steps:
        if base.instruction.verb in ("push", "pick"):
            raise ValueError(f"record_expert: a hover demonstration needs a carry to a place, got {base.instruction}.")
        info = {"is_success": False}
        for _ in range(base._max_episode_steps - base._steps):
            first_obs, _, _, _, info = env.step(expert.act())
            if expert.phase in ("lower", "release") or info["is_success"]:
                break
        hold = base.tcp.copy()
        for _ in range(int(rng.integers(1, hover_steps + 1)) if not info["is_success"] else 0):
            first_obs, _, _, _, info = env.step(expert._move(hold, True))
    elif perturb_steps:
        lead_in = [expert.act for _ in range(int(rng.integers(0, PERTURB_LATEST + 1)))]
        lead_in += [lambda: rng.uniform(-1.0, 1.0, 4).astype(np.float32) for _ in range(int(rng.integers(1, perturb_steps + 1)))]
        for act in lead_in:
            first_obs, _, _, _, info = env.step(act())
            if info["is_success"]:
                break
    observations, actions, first_success = [first_obs], [], None
    for t in range(base._max_episode_steps - base._steps):
        action = expert.act()
        obs, _, terminated, truncated, info = env.step(action)
        if first_success is not None and not info["is_success"]:
            break
        observations.append(obs)
        actions.append(action)
        if info["is_success"]:
            first_success = t if first_success is None else first_success
            if t - first_success >= retreat_steps:
                break
        elif terminated or truncated:
            break
    return ExpertEpisode(observations, actions, first_success is not None)


def run_expert(env, retreat_steps: int = 0) -> tuple[bool, int]:
    """`record_expert` from the env's current (just reset) state. Returns (success, steps)."""
    base = getattr(env, "unwrapped", env)
    episode = record_expert(env, base._obs(), retreat_steps)
    return episode.success, len(episode.actions)
