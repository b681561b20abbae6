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
