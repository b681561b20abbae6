"""Snapshots that restore an episode exactly, and oracle plans that show what the expert will do."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
from lerobot_robodreamer.envs.expert import ScriptedExpert
from lerobot_robodreamer.envs.oracle import ExpertLookahead


@pytest.mark.parametrize("task", ["put red block into bowl", "push green block to the left of blue block"])
def test_restore_makes_the_episode_continue_as_if_nothing_ran(task):
    """Stepping after snapshot -> (other actions) -> restore equals stepping without the detour, bit for bit,
    also across a grasp (whose weld pose lives in the model)."""
    a, b = RoboDreamerTabletopEnv(task=task, image_size=32), RoboDreamerTabletopEnv(task=task, image_size=32)
    try:
        a.reset(seed=3)
        b.reset(seed=3)
        ea, eb = ScriptedExpert(a), ScriptedExpert(b)
        rng = np.random.default_rng(0)
        grasped_ever = False
        for t in range(40):
            if t % 5 == 0:  # a detour on a: random actions with the gripper closing, then back
                snap = a.snapshot()
                for _ in range(6):
                    a.step(np.r_[rng.uniform(-1, 1, 3), 1.0].astype(np.float32))
                a.restore(snap)
            act = ea.act()
            np.testing.assert_array_equal(act, eb.act())
            oa, ra, *_ = a.step(act)
            ob, rb, *_ = b.step(act)
            np.testing.assert_array_equal(oa["agent_pos"], ob["agent_pos"])
            np.testing.assert_array_equal(oa["pixels"], ob["pixels"])
            assert a.grasped == b.grasped and ra == rb
            np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
            grasped_ever |= a.grasped is not None
        assert grasped_ever or "push" in task  # the run went through a grasp
    finally:
        a.close()
        b.close()


def test_oracle_plan_shows_the_frames_the_expert_then_produces():
    env = RoboDreamerTabletopEnv(task="move yellow block near red block", image_size=32)
    try:
        obs, _ = env.reset(seed=5)
        oracle = ExpertLookahead(env)
        oracle.reset()
        for _ in range(7):  # mid-episode: the tracked expert acting (track() is its act() without acting)
            obs, *_ = env.step(oracle.expert.act())
        before = env.snapshot()
        plan = oracle.plan(num_frames=3, frame_stride=4)
        assert plan.shape == (3, 32, 32, 3) and plan.dtype == np.uint8
        again, planned_states = oracle.plan(num_frames=3, frame_stride=4, with_states=True)
        np.testing.assert_array_equal(again, plan)
        np.testing.assert_array_equal(env.snapshot()["physics"], before["physics"])  # the episode is untouched
        np.testing.assert_array_equal(env.render(), obs["pixels"])
        expert = oracle.expert  # now really run the expert from here: its frames are the plan
        frames, states = [], []
        for _ in range(3):
            for _ in range(4):
                obs, *_ = env.step(expert.act())
            frames.append(obs["pixels"])
            states.append(obs["agent_pos"])
        np.testing.assert_array_equal(plan, np.stack(frames))
        np.testing.assert_array_equal(planned_states, np.stack(states))  # and its states, the robot's there
        assert np.abs(plan[-1].astype(int) - plan[0].astype(int)).sum() > 0  # the plan shows motion
    finally:
        env.close()
