"""Helpers of the converter tests (imported by the test modules; fixtures are in conftest.py).

Named rt1_helpers, not helpers/utils, so that it cannot clash with another test folder's module."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lerobot_robodreamer_converters.convert_rt1 import ConversionOptions, convert
from lerobot_robodreamer_converters.testing import make_rt1_episode, rt1_features_json, write_tfds_dataset

SAMPLE_SUBPATH = Path("fixtures") / "rt1_tfds_sample" / "fractal20220817_data" / "0.1.0"
TINY_IMAGE = (24, 32, 3)  # (H, W, C) of the synthetic episodes: small, so the tests stay fast
TASKS = ["pick coke can", "move apple near sponge", "open top drawer", "place rxbar into white bowl"]


def sample_dir() -> Path:
    """The TFDS-written RT-1 sample: tests/fixtures' copy, or `$ROBODREAMER_SHARED/fixtures/...` if that is set."""
    override = os.environ.get("ROBODREAMER_SHARED")
    sample = (Path(override) if override else Path(__file__).resolve().parents[1]) / SAMPLE_SUBPATH
    if not (sample / "dataset_info.json").is_file():
        hint = (f"ROBODREAMER_SHARED={override!r} must name a folder holding fixtures/rt1_tfds_sample" if override
                else "the copy shipped in tests/fixtures is missing (see tests/fixtures/README.md)")
        raise FileNotFoundError(f"RT-1 TFDS sample not found at {sample}: {hint}.")
    return sample


def tiny_episode(index: int, num_steps: int = 4) -> dict:
    return make_rt1_episode(num_steps, TASKS[index % len(TASKS)], image_shape=TINY_IMAGE, seed=index)


def write_tiny_dataset(root: Path, episodes_per_shard: list[int], steps: int = 4) -> Path:
    """A synthetic RT-1-style TFDS directory: shard s holds `episodes_per_shard[s]` episodes of `steps` steps."""
    counter = iter(range(10_000))
    shards = [[tiny_episode(next(counter), steps) for _ in range(n)] for n in episodes_per_shard]
    return write_tfds_dataset(root / "fractal20220817_data" / "0.1.0", shards, features=rt1_features_json(TINY_IMAGE))


def run_convert(input_dir: Path, output: Path, **overrides):
    """Convert in-process, with image storage (not video) unless overridden."""
    options = {"input": input_dir, "output": output, "repo_id": "local/test_rt1", "use_videos": False, **overrides}
    return convert(ConversionOptions(**options))


def load_dataset(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    # pyav: torchcodec cannot load without a system FFmpeg.
    return LeRobotDataset("local/test_rt1", root=root, video_backend="pyav")


def episode_contents(root: Path) -> list[dict]:
    """Per episode: task, state (T, 8), action (T, 7), images (T, C, H, W) uint8, in episode order."""
    dataset = load_dataset(root)
    episodes = []
    for ep in range(dataset.num_episodes):
        start = dataset.meta.episodes["dataset_from_index"][ep]
        stop = dataset.meta.episodes["dataset_to_index"][ep]
        frames = [dataset[i] for i in range(start, stop)]
        episodes.append(
            {
                "task": {f["task"] for f in frames},
                "state": np.stack([f["observation.state"].numpy() for f in frames]),
                "action": np.stack([f["action"].numpy() for f in frames]),
                "images": np.stack(
                    [(f["observation.images.image"].numpy() * 255).round().astype(np.uint8) for f in frames]
                ),
            }
        )
    return episodes


def assert_same_episodes(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ep_a, ep_b in zip(a, b, strict=True):
        assert ep_a["task"] == ep_b["task"]
        np.testing.assert_array_equal(ep_a["state"], ep_b["state"])
        np.testing.assert_array_equal(ep_a["action"], ep_b["action"])
        np.testing.assert_array_equal(ep_a["images"], ep_b["images"])
