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
