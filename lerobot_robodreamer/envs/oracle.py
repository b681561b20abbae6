"""Oracle video plans: what a perfect world model would imagine, from the scripted expert's look-ahead.

A diagnostic, not part of the method: it splits a closed-loop failure of RoboDreamer between its two
learned parts. Feed the inverse dynamics these frames instead of the diffusion model's and whatever
still fails is the inverse dynamics' (or the re-planning's) fault; whatever now succeeds was the video
model's. The paper reports no such split.

`ExpertLookahead` keeps a scripted expert in step with the episode (its phase advances on the real
state every step, whatever the acting policy does), and at a re-plan runs a copy of it on the
simulator for the plan's horizon, renders the frames the plan would show, and restores the episode
exactly (`RoboDreamerTabletopEnv.snapshot` / `restore`).
"""

from __future__ import annotations

import copy

import numpy as np

from .expert import ScriptedExpert


class ExpertLookahead:
    """Oracle plans for one episode of `env` (call `reset` after each `env.reset`)."""

    def __init__(self, env):
        self.env = getattr(env, "unwrapped", env)
        self.expert: ScriptedExpert | None = None

    def reset(self) -> None:
        self.expert = ScriptedExpert(self.env)

    def track(self) -> None:
        """Advance the expert's phase on the current state (call once per real step; its action is unused)."""
        self.expert.act()

    def plan(self, num_frames: int, frame_stride: int, with_states: bool = False):
        """The frames at +stride, +2*stride, ... of the expert acting from now: (num_frames, H, W, 3) uint8, and with
        ``with_states`` also the robot states there, (num_frames, 4) float32 ``agent_pos`` (TCP xyz, opening).

        The episode (simulator, grasp, step count) and the tracked expert are left exactly as they were.
        """
        snap = self.env.snapshot()
        expert = copy.copy(self.expert)  # its fields are scalars and the env; the legs/axes lists are read-only
        frames, states = [], []
        try:
            for _ in range(num_frames):
                for _ in range(frame_stride):
                    obs = self.env.step(expert.act())[0]  # after the task the expert backs off, as in the demonstrations
                frames.append(self.env.render().copy())
                states.append(np.asarray(obs["agent_pos"], dtype=np.float32))
        finally:
            self.env.restore(snap)
        return (np.stack(frames), np.stack(states)) if with_states else np.stack(frames)
