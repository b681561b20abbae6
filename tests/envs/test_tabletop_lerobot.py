"""The `robodreamer_tabletop` EnvConfig builds vector envs that LeRobot's eval loop can consume."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import env_to_policy_features, preprocess_observation
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

from lerobot_robodreamer.envs.lerobot_config import RoboDreamerTabletopEnvConfig
from lerobot_robodreamer.envs.split import load_split

TWO = "move red block near blue block,pick green block"


def test_registered_config_and_features():
    cfg = make_env_config("robodreamer_tabletop", task="test_unseen")
    assert isinstance(cfg, RoboDreamerTabletopEnvConfig) and cfg.type == "robodreamer_tabletop"
    assert cfg.instructions() == load_split()["test_unseen"]
    feats = env_to_policy_features(cfg)
    assert feats[ACTION].shape == (4,) and feats[OBS_STATE].shape == (4,) and feats[OBS_IMAGE].shape == (3, 64, 64)
    assert make_env_config("robodreamer_tabletop", task="train", max_instructions=3).instructions() == \
        load_split()["train"][:3]


@pytest.mark.parametrize("kwargs, match", [({"task": "test_typo"}, "Unknown split name 'test_typo'"),
                                           ({"task": "train", "fps": 30}, "fps=30"),
                                           ({"task": "train", "max_instructions": 0}, "max_instructions=0"),
                                           ({"task": "train", "layout_seed": "per_task"}, "layout_seed='per_task'")])
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RoboDreamerTabletopEnvConfig(**kwargs)


def test_sync_vector_envs_feed_lerobot_preprocessing():
    cfg = RoboDreamerTabletopEnvConfig(task=TWO, image_size=32)
    envs = make_env(cfg, n_envs=2)
    assert list(envs) == TWO.split(",") and all(list(v) == [0] for v in envs.values())
    vec = envs["move red block near blue block"][0]
    assert isinstance(vec, gym.vector.VectorEnv) and vec.num_envs == 2
    obs, info = vec.reset(seed=[0, 1], options={"lerobot_new_rollout": True})
    batch = preprocess_observation(obs)
    assert batch[OBS_IMAGE].shape == (2, 3, 32, 32) and batch[OBS_IMAGE].dtype == torch.float32
    assert 0.0 <= float(batch[OBS_IMAGE].min()) and float(batch[OBS_IMAGE].max()) <= 1.0
    assert batch[OBS_STATE].shape == (2, 4)
    assert list(vec.call("task_description")) == ["move red block near blue block"] * 2
    assert vec.call("_max_episode_steps")[0] == cfg.episode_length
    assert vec.envs[0].render().shape == (32, 32, 3)
    # a random-action rollout reports is_success at every step
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = vec.step(rng.uniform(-1, 1, size=(2, 4)).astype(np.float32))
        assert info["is_success"].shape == (2,) and info["is_success"].dtype == bool
    for group in envs.values():
        group[0].close()


def test_async_vector_envs():
    cfg = RoboDreamerTabletopEnvConfig(task="pick red block", image_size=32)
    vec = cfg.create_envs(n_envs=2, use_async_envs=True)["pick red block"][0]
    try:
        obs, info = vec.reset(seed=[3, 4], options={"lerobot_new_rollout": True})
        assert obs["pixels"].shape == (2, 32, 32, 3) and "is_success" in info
        assert list(vec.call("task_description")) == ["pick red block"] * 2
        obs, _, _, _, info = vec.step(np.zeros((2, 4), np.float32))
        assert info["is_success"].shape == (2,)
        assert not np.array_equal(obs["pixels"][0], obs["pixels"][1])  # different seeds
    finally:
        vec.close()
