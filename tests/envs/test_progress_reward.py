"""The optional "progress" reward: partial credit that grows as the expert works and is 1 only on success."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_robodreamer.envs.env import PROGRESS_CAP, RoboDreamerTabletopEnv
from lerobot_robodreamer.envs.expert import ScriptedExpert


@pytest.mark.parametrize("task", ["move red block near yellow block", "put green block into bowl",
                                  "pick blue block from bowl", "push yellow block to the left of green block"])
def test_progress_rises_under_the_expert_and_reaches_one_only_at_success(task):
    env = RoboDreamerTabletopEnv(task=task, image_size=32, reward_type="progress")
    env.reset(seed=3)
    assert env.progress() == pytest.approx(0.0, abs=0.05)
    expert, rewards, success = ScriptedExpert(env), [], False
    for _ in range(env._max_episode_steps):
        _, reward, terminated, truncated, info = env.step(expert.act())
        rewards.append(reward)
        success = info["is_success"]
        if terminated or truncated:
            break
    env.close()
    assert success and rewards[-1] == 1.0
    assert all(r <= PROGRESS_CAP for r in rewards[:-1])  # partial credit never reads as a success
    assert max(rewards[:-1]) > 0.3 or task.startswith("pick")  # the block moved most of the way first


def test_progress_stays_near_zero_when_the_robot_does_nothing():
    env = RoboDreamerTabletopEnv(task="move red block near yellow block", image_size=32, reward_type="progress")
    env.reset(seed=0)
    rewards = [env.step(np.array([0, 0, 0, -1], dtype=np.float32))[1] for _ in range(10)]
    env.close()
    assert max(rewards) < 0.05


def test_sparse_is_the_default_and_unknown_reward_types_are_refused():
    env = RoboDreamerTabletopEnv(task="move red block near yellow block", image_size=32)
    env.reset(seed=0)
    assert env.step(np.zeros(4, dtype=np.float32))[1] == 0.0
    env.close()
    with pytest.raises(ValueError, match="reward_type='dense'.*sparse"):
        RoboDreamerTabletopEnv(task="move red block near yellow block", reward_type="dense")


def test_the_lerobot_env_config_passes_the_reward_type():
    from lerobot_robodreamer.envs.lerobot_config import RoboDreamerTabletopEnvConfig

    cfg = RoboDreamerTabletopEnvConfig(task="move red block near yellow block", reward_type="progress", image_size=32)
    assert cfg.gym_kwargs["reward_type"] == "progress"
