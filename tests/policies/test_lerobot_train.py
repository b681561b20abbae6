"""End to end through LeRobot's own CLI: train a few steps, checkpoint, reload, act."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

TRAIN_STEPS = 3


def lerobot_train(dataset_root: Path, output_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("lerobot-train")
    cmd = [
        str(exe), "--policy.type=robodreamer", "--policy.device=cpu", "--policy.push_to_hub=false",
        "--dataset.repo_id=local/synthetic", f"--dataset.root={dataset_root}", "--dataset.video_backend=pyav",
        f"--output_dir={output_dir}", f"--steps={TRAIN_STEPS}", "--batch_size=2", f"--save_freq={TRAIN_STEPS}",
        "--log_freq=1", "--num_workers=0", "--wandb.enable=false",
        # a small network keeps the subprocess fast; the defaults are exercised by the unit tests
        "--policy.unet_channels=[8,16]", "--policy.attention_levels=[false,true]", "--policy.norm_groups=4",
        "--policy.num_inference_steps=2", *extra,
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)


@pytest.fixture(scope="module")
def trained_checkpoint(synthetic_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("train") / "run"
    proc = lerobot_train(synthetic_dataset, out)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert "diffusion_loss" in proc.stdout + proc.stderr and "idm_loss" in proc.stdout + proc.stderr
    return out / "checkpoints" / f"{TRAIN_STEPS:06d}" / "pretrained_model"


@pytest.mark.slow
def test_checkpoint_has_the_lerobot_files(trained_checkpoint):
    names = {p.name for p in trained_checkpoint.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
            "policy_postprocessor.json"} <= names


@pytest.mark.slow
def test_reloaded_checkpoint_is_identical_and_acts_for_a_batch_of_two(trained_checkpoint):
    import lerobot_policy_robodreamer  # noqa: F401  (registers the plugin in this process)
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.constants import OBS_STATE
    from safetensors.torch import load_file

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(trained_checkpoint)
    saved = load_file(trained_checkpoint / "model.safetensors")
    state = policy.state_dict()
    assert set(saved) <= set(state)
    for key, value in saved.items():
        assert torch.equal(state[key], value), key
    # EMA buffers travel with the checkpoint (sampling reads them)
    assert any(k.startswith("planner.world_model.ema.") for k in saved)

    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(trained_checkpoint))
    assert any(type(s).__name__ == "ParseTaskProcessorStep" for s in pre.steps)
    obs = {
        "observation.image": torch.rand(2, 3, 32, 32),
        OBS_STATE: torch.rand(2, 4),
        "task": ["move red block near blue block", "pick red block"],
    }
    policy.reset()
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (2, 4)
    assert torch.isfinite(action).all()
