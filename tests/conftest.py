"""Shared fixtures: a tiny LeRobotDataset written by the test itself (no download, seconds to build)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

SYNTHETIC_TASKS = (
    "move red block near blue block",
    "push blue block to the left of red block",
    "pick red block",
)


def write_synthetic_dataset(root: Path, episodes: int = 3, frames: int = 24, size: int = 32, fps: int = 10) -> Path:
    """A LeRobotDataset v3 of a coloured square sliding across a grey table, one task per episode.

    Features: observation.image (size, size, 3) image, observation.state (4,), action (4,).
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.image": {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (4,), "names": ["x", "y", "z", "gripper"]},
        "action": {"dtype": "float32", "shape": (4,), "names": ["dx", "dy", "dz", "gripper"]},
    }
    dataset = LeRobotDataset.create(repo_id="local/synthetic", fps=fps, features=features, root=root,
                                    robot_type="synthetic", use_videos=False)
    rng = np.random.default_rng(0)
    for ep in range(episodes):
        pos = rng.uniform(4, size - 12, size=2)
        velocity = rng.uniform(-1.0, 1.0, size=2)
        for _ in range(frames):
            image = np.full((size, size, 3), 120, dtype=np.uint8)
            x, y = np.clip(pos, 0, size - 8).astype(int)
            image[y : y + 8, x : x + 8] = (220, 40, 40)
            state = np.array([pos[0] / size, pos[1] / size, 0.1, 0.0], dtype=np.float32)
            action = np.array([velocity[0], velocity[1], 0.0, 0.0], dtype=np.float32)
            dataset.add_frame({"observation.image": image, "observation.state": state, "action": action,
                               "task": SYNTHETIC_TASKS[ep % len(SYNTHETIC_TASKS)]})
            pos = pos + velocity
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("data") / "synthetic")


TRAIN_STEPS = 3


def lerobot_train(dataset_root: Path, output_dir: Path, *extra: str, repo_id: str = "local/synthetic",
                  offline: bool = True) -> subprocess.CompletedProcess:
    """Run LeRobot's own `lerobot-train` CLI on a local dataset with a small RoboDreamer, in a subprocess."""
    exe = Path(sys.executable).with_name("lerobot-train")
    cmd = [
        str(exe), "--policy.type=robodreamer", "--policy.device=cpu",
        f"--dataset.repo_id={repo_id}", f"--dataset.root={dataset_root}", "--dataset.video_backend=pyav",
        f"--output_dir={output_dir}", f"--steps={TRAIN_STEPS}", "--batch_size=2", f"--save_freq={TRAIN_STEPS}",
        "--log_freq=1", "--num_workers=0", "--wandb.enable=false",
        # a small network keeps the subprocess fast; the defaults are exercised by the unit tests
        "--policy.unet_channels=[8,16]", "--policy.attention_levels=[false,true]", "--policy.norm_groups=4",
        "--policy.num_inference_steps=2", *extra,
    ]
    if not any(arg.startswith("--policy.push_to_hub") for arg in extra):
        cmd.append("--policy.push_to_hub=false")
    env = {**os.environ, "HF_HUB_OFFLINE": "1"} if offline else dict(os.environ)
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)


@pytest.fixture(scope="session")
def run_lerobot_train():
    return lerobot_train


@pytest.fixture(scope="session")
def trained_checkpoint(synthetic_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("train") / "run"
    proc = lerobot_train(synthetic_dataset, out)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert "diffusion_loss" in proc.stdout + proc.stderr and "idm_loss" in proc.stdout + proc.stderr
    return out / "checkpoints" / f"{TRAIN_STEPS:06d}" / "pretrained_model"
