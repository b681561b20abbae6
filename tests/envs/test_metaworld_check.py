"""examples/metaworld/make_demos.py writes what `lerobot-eval --env.type=metaworld` feeds a policy.

Skipped unless Meta-World is installed (the `metaworld` extra: metaworld 3.0.0 with a MuJoCo 3.x, see
docs/metaworld.md); the main test environment does not install it.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "metaworld", reason="Meta-World is optional: pip install -e '.[metaworld]' in its own venv (docs/metaworld.md)"
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "metaworld"
TASK = "reach-v3"  # the scripted reach policy succeeds in ~50 steps: a short episode


def _load_make_demos():
    spec = importlib.util.spec_from_file_location("metaworld_make_demos", EXAMPLES / "make_demos.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


make_demos = _load_make_demos()


@pytest.fixture(scope="module")
def demo_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("metaworld") / "demos"
    make_demos.make_demos([TASK], episodes=1, output=root, seed=0)  # AV1 video, as run_check.py writes it
    return root


def test_dataset_features_match_the_lerobot_metaworld_env(demo_root):
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.envs.configs import MetaworldEnv as MetaworldEnvConfig
    from lerobot.envs.utils import env_to_policy_features
    from lerobot.utils.feature_utils import dataset_to_policy_features

    ds = LeRobotDataset(make_demos.REPO_ID, root=demo_root, video_backend="pyav")
    from_data = dataset_to_policy_features(ds.meta.features)
    from_env = env_to_policy_features(MetaworldEnvConfig(task=TASK))
    assert {k: (v.type, tuple(v.shape)) for k, v in from_data.items()} == {
        k: (v.type, tuple(v.shape)) for k, v in from_env.items()
    }
    assert from_data["observation.image"].type is FeatureType.VISUAL
    assert tuple(from_data["observation.image"].shape) == (3, 480, 480)
    assert ds.fps == MetaworldEnvConfig(task=TASK).fps == 80


def test_a_dataset_frame_has_the_keys_shapes_and_task_lerobot_eval_feeds_the_policy(demo_root):
    import gymnasium as gym
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.envs.metaworld import TASK_DESCRIPTIONS, create_metaworld_envs
    from lerobot.envs.utils import preprocess_observation

    envs = create_metaworld_envs(TASK, n_envs=1, gym_kwargs={"obs_type": "pixels_agent_pos", "render_mode": "rgb_array"},
                                 env_cls=gym.vector.SyncVectorEnv)  # what lerobot-eval builds
    vec = envs[TASK][0]
    try:
        obs, _ = vec.reset(seed=[1000])
        batch = preprocess_observation(obs)
        task_description = list(vec.call("task_description"))[0]
        action_space = vec.single_action_space
    finally:
        vec.close()
    ds = LeRobotDataset(make_demos.REPO_ID, root=demo_root, video_backend="pyav")
    frame = ds[0]
    for key, value in batch.items():
        assert key in frame, key
        assert tuple(frame[key].shape) == tuple(value.shape[1:]), key
        assert frame[key].dtype == value.dtype == torch.float32, key
    assert 0.0 <= float(frame["observation.image"].min()) and float(frame["observation.image"].max()) <= 1.0
    assert frame["task"] == task_description == TASK_DESCRIPTIONS[TASK]
    assert tuple(frame["action"].shape) == action_space.shape == (4,)
    actions = ds.hf_dataset.with_format("numpy")["action"]
    assert np.all(np.abs(np.stack(actions)) <= 1.0)


def test_episode_ends_in_success_and_the_record_reports_the_scripted_rate(demo_root):
    record = json.loads((demo_root / make_demos.RECORD_FILE).read_text())
    row = record["tasks"][TASK]
    assert row["successes"] == 1 and row["attempts"] >= 1 and row["scripted_policy"] == "SawyerReachV3Policy"
    assert row["pc_success"] == 100.0 * row["successes"] / row["attempts"]
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(make_demos.REPO_ID, root=demo_root, video_backend="pyav")
    last = np.asarray(ds.hf_dataset.with_format("numpy")["action"][-1])
    np.testing.assert_array_equal(last[:3], 0.0)  # the no-op paired with the successful observation
    assert row["frames"] == ds.num_frames < 500


def test_scoring_without_rendering_uses_the_wrappers_seeding():
    first = make_demos.score_scripted(TASK, range(1000, 1002))
    again = make_demos.score_scripted(TASK, range(1000, 1002))
    assert first == again and first["n_episodes"] == 2 and first["n_success"] == 2
