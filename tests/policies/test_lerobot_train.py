"""End to end through LeRobot's own CLI: train a few steps, checkpoint, reload, act."""

import pytest
import torch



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


@pytest.mark.slow
@pytest.mark.parametrize("layout", [[], ["--policy.frame_stride=1", "--policy.replan_every=1"]], ids=["same_layout", "new_frame_stride"])
def test_a_second_stage_trains_only_the_inverse_dynamics_of_a_checkpoint(trained_checkpoint, synthetic_dataset, tmp_path, layout):
    """`--policy.path=<checkpoint> --policy.train_parts=[inverse_dynamics]` through lerobot-train: the world
    model (and its EMA) come out bit-identical, the inverse dynamics changed. At a new frame stride the IDM's
    action head changes shape: it starts from its initialisation there, and the stage saves the new layout."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from safetensors.torch import load_file

    out = tmp_path / "idm_stage"
    cmd = [str(Path(sys.executable).with_name("lerobot-train")), f"--policy.path={trained_checkpoint}",
           "--policy.train_parts=[inverse_dynamics]", "--policy.device=cpu", "--policy.push_to_hub=false",
           "--dataset.repo_id=local/synthetic", f"--dataset.root={synthetic_dataset}", "--dataset.video_backend=pyav",
           f"--output_dir={out}", "--steps=3", "--batch_size=2", "--save_freq=3", "--log_freq=1", "--num_workers=0",
           "--wandb.enable=false", *layout]
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=900)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert "idm_loss" in proc.stdout + proc.stderr and "diffusion_loss" not in proc.stdout + proc.stderr
    assert ("inverse_dynamics has another architecture" in proc.stdout + proc.stderr) == bool(layout)
    before = load_file(trained_checkpoint / "model.safetensors")
    after = load_file(out / "checkpoints" / "000003" / "pretrained_model" / "model.safetensors")
    assert set(before) == set(after)
    world = [k for k in before if k.startswith("planner.world_model.")]
    idm = [k for k in before if k.startswith("planner.inverse_dynamics.")]
    assert world and idm
    assert all(torch.equal(before[k], after[k]) for k in world)
    assert any(before[k].shape != after[k].shape or not torch.equal(before[k], after[k]) for k in idm)
    if layout:
        import json

        saved = json.loads((out / "checkpoints" / "000003" / "pretrained_model" / "config.json").read_text())
        assert saved["frame_stride"] == 1 and after["planner.inverse_dynamics.head.4.bias"].shape != before["planner.inverse_dynamics.head.4.bias"].shape


@pytest.mark.slow
def test_training_uses_fused_adamw_and_resumes_with_it(trained_checkpoint, tmp_path):
    """The policy's optimizer preset is AdamW with the fused kernel (`robodreamer_adamw`): the run's
    `train_config.json` names it, the saved optimizer state says fused, and LeRobot's own resume parses it
    back (the plugin registers the type before lerobot-train reads the config) and trains on."""
    import json
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    saved = json.loads((trained_checkpoint / "train_config.json").read_text())
    assert saved["optimizer"]["type"] == "robodreamer_adamw" and saved["optimizer"]["fused"] is True
    groups = json.loads((trained_checkpoint.parent / "training_state" / "optimizer_param_groups.json").read_text())
    assert groups and all(group["fused"] is True for group in groups)

    run = tmp_path / "run"  # a copy: the resumed run writes into its own output_dir, not the shared fixture's
    shutil.copytree(trained_checkpoint.parents[2], run, symlinks=True)
    step = int(trained_checkpoint.parent.name)
    config = run / "checkpoints" / trained_checkpoint.parent.name / "pretrained_model" / "train_config.json"
    cmd = [str(Path(sys.executable).with_name("lerobot-train")), f"--config_path={config}", "--resume=true",
           f"--output_dir={run}", f"--steps={step + 1}", f"--save_freq={step + 1}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=900)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    resumed = run / "checkpoints" / f"{step + 1:06d}"
    assert json.loads((resumed / "pretrained_model" / "train_config.json").read_text())["optimizer"]["type"] == "robodreamer_adamw"
    assert all(group["fused"] is True for group in json.loads((resumed / "training_state" / "optimizer_param_groups.json").read_text()))
