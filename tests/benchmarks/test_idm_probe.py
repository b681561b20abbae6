"""The IDM probe's own parts: frames preloaded exactly as LeRobot serves them, and an IDM that learns."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def probe():
    return load_benchmark("tabletop_idm_probe")


def test_preloaded_frames_equal_what_lerobot_serves_the_policy(probe, synthetic_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_robodreamer.planner import prepare_frames

    demos = probe.load_demos(synthetic_dataset, 16)
    ds = LeRobotDataset("local/synthetic", root=synthetic_dataset)
    assert demos["frames"].shape == (len(ds), 3, 16, 16)
    for i in (0, 5, len(ds) - 1):
        item = ds[i]
        torch.testing.assert_close(demos["frames"][i], prepare_frames(item["observation.image"], 16))
        torch.testing.assert_close(demos["action"][i], item["action"])
        assert int(demos["episode"][i]) == int(item["episode_index"])
    assert demos["frames"].std() > 0.1  # real images, not saturated ones (uint8 read as [0, 1] would be all +1)


def test_train_idm_learns_the_velocity_between_two_frames(probe, synthetic_dataset):
    """The synthetic square moves at a constant per-episode velocity: two frames determine the actions."""
    demos = probe.load_demos(synthetic_dataset, 16)
    _, first = probe.train_idm(demos, stride=2, samples=32, batch_size=32, lr=1e-3, backbone="small_cnn", seed=0)
    _, trained = probe.train_idm(demos, stride=2, samples=32 * 150, batch_size=32, lr=1e-3, backbone="small_cnn", seed=0)
    assert trained < 0.5 * first


def test_pooled_demonstrations_keep_their_episodes_apart(probe):
    """No training pair may span two datasets: the second one's episodes are numbered after the first's."""
    part = lambda n_eps, value: {"frames": torch.full((2 * n_eps, 3, 4, 4), value), "state": torch.zeros(2 * n_eps, 4),  # noqa: E731
                                 "action": torch.zeros(2 * n_eps, 4), "episode": torch.arange(n_eps).repeat_interleave(2)}
    pooled = probe.pool_demos([part(2, 0.0), part(3, 1.0)])
    assert pooled["episode"].tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert pooled["frames"].shape[0] == 10 and pooled["frames"][4:].eq(1).all()


def test_the_checkpoint_statistics_are_the_shipped_pre_processors(probe):
    stats = probe.checkpoint_stats(REPO / "checkpoints" / "robodreamer_tabletop_cpu")
    assert set(stats) == {"observation.state", "action"} and stats["action"]["std"].shape == (4,)
    assert (stats["action"]["std"] > 0).all()
    with pytest.raises(FileNotFoundError, match="normalizer_processor"):
        probe.checkpoint_stats(REPO / "docs")
