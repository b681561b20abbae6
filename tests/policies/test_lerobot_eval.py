"""lerobot-eval on the tabletop benchmark with a RoboDreamer checkpoint trained in the test."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
def test_lerobot_eval_on_the_tabletop_writes_eval_info_and_imagined_plans(trained_checkpoint, tmp_path):
    out = tmp_path / "eval"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={trained_checkpoint}",
        "--policy.device=cpu", "--policy.save_predicted_video=true",
        "--env.type=robodreamer_tabletop", "--env.task=test_unseen", "--env.max_instructions=2",
        # the synthetic training set has 32x32 frames: render the env at that size
        "--env.image_size=32", "--env.episode_length=6",
        "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={out}", "--seed=1000",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    info = json.loads((out / "eval_info.json").read_text())
    from lerobot_robodreamer.envs.split import load_split

    instructions = load_split()["test_unseen"][:2]
    text = json.dumps(info)
    for instruction in instructions:
        assert instruction in text  # one result group per instruction
    assert "pc_success" in json.dumps(info.get("overall", info))
    videos = {p.name for p in out.rglob("*.mp4")}
    assert any(name.startswith("pred_episode_") for name in videos), videos  # the imagined plans
    assert any(name.startswith("eval_episode_") for name in videos), videos  # the rollouts


@pytest.mark.slow
def test_lerobot_eval_gives_a_goal_image_policy_the_tasks_goal_image(synthetic_dataset, tmp_path, run_lerobot_train):
    """Goal image and sketch components at evaluation: the env renders the goal, the policy composes it."""
    proc = run_lerobot_train(synthetic_dataset, tmp_path / "train", "--policy.goal_modalities=[goal_image,goal_sketch]")
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    checkpoint = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    out = tmp_path / "eval"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={checkpoint}", "--policy.device=cpu",
        "--env.type=robodreamer_tabletop", "--env.task=move red block near yellow block", "--env.goal_image=true",
        "--env.image_size=32", "--env.episode_length=4", "--eval.n_episodes=1", "--eval.batch_size=1",
        '--rename_map={"observation.images.image": "observation.image"}', f"--output_dir={out}", "--seed=1000",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert (out / "eval_info.json").is_file()


def test_a_goal_policy_reads_the_env_goal_camera():
    """The key lerobot-eval makes of the env's goal camera is the one the policy looks for."""
    import numpy as np
    import torch
    from lerobot.envs.utils import preprocess_observation

    from lerobot_policy_robodreamer.processor_robodreamer import find_goal_image
    from lerobot_robodreamer.envs.lerobot_config import RoboDreamerTabletopEnvConfig

    cfg = RoboDreamerTabletopEnvConfig(task="move red block near yellow block", goal_image=True, image_size=32)
    vec = cfg.create_envs(1)["move red block near yellow block"][0]
    obs, _ = vec.reset(seed=[1000])
    batch = preprocess_observation(obs)
    goal = find_goal_image(batch, "observation.image", "observation.goal_image", plan_frames=4, from_last_frame=False)
    assert goal is not None
    assert torch.equal(goal, batch["observation.images.goal_image"])
    env = vec.envs[0]
    assert np.array_equal(obs["pixels"]["goal_image"][0], env.unwrapped.render_goal())
    vec.close()
