"""The Image-BC baseline (`--policy.type=robodreamer_image_bc`): discovery, LeRobot's CLIs, learning, input errors."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_policy_robodreamer import ImageBCConfig, ImageBCPolicy, make_robodreamer_image_bc_pre_post_processors

CAMERA = "observation.image"
TRAIN_STEPS = 3

DISCOVERY = r"""
import json, sys
from lerobot.utils.import_utils import register_third_party_plugins
assert "lerobot_policy_robodreamer" not in sys.modules
register_third_party_plugins()
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
cfg_cls = PreTrainedConfig.get_choice_class("robodreamer_image_bc")
cfg = cfg_cls(device="cpu", input_features={"observation.image": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
              "observation.state": PolicyFeature(FeatureType.STATE, (4,))},
              output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
pre, post = make_pre_post_processors(cfg)  # resolves make_robodreamer_image_bc_pre_post_processors by convention
out = {
    "choices": sorted(PreTrainedConfig.get_known_choices()),
    "config": cfg_cls.__module__ + "." + cfg_cls.__name__,
    "policy": get_policy_class("robodreamer_image_bc").__module__ + "." + get_policy_class("robodreamer_image_bc").__name__,
    "pre": [s.__class__.__name__ for s in pre.steps],
}
print("RESULT" + json.dumps(out))
"""


def make_policy(**overrides) -> ImageBCPolicy:
    torch.manual_seed(0)
    kwargs = dict(
        device="cpu",
        input_features={CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 48, 48)), OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
        image_backbone="small_cnn",
    )
    kwargs.update(overrides)
    return ImageBCPolicy(ImageBCConfig(**kwargs))


def observation(batch=2):
    return {CAMERA: torch.rand(batch, 3, 48, 48), OBS_STATE: torch.rand(batch, 4),
            "task": ["move red block near blue block", "pick red block"][:batch]}


def test_plugin_registers_the_image_bc_type_in_a_fresh_process(tmp_path):
    proc = subprocess.run([sys.executable, "-c", DISCOVERY], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.split("RESULT", 1)[1])
    assert "robodreamer_image_bc" in result["choices"] and "robodreamer" in result["choices"]
    assert result["config"] == "lerobot_policy_robodreamer.configuration_image_bc.ImageBCConfig"
    assert result["policy"] == "lerobot_policy_robodreamer.modeling_image_bc.ImageBCPolicy"
    # LeRobot's standard step names: lerobot-eval and fine-tuning override steps by them
    assert result["pre"] == ["RenameObservationsProcessorStep", "AddBatchDimensionProcessorStep",
                             "DeviceProcessorStep", "NormalizerProcessorStep"]


def test_contract_current_frame_only_and_one_chunk_of_actions():
    cfg = make_policy().config
    assert cfg.observation_delta_indices is None
    assert cfg.action_delta_indices == [0, 1, 2, 3]
    assert cfg.get_optimizer_preset().lr == 3e-4 and cfg.get_scheduler_preset().name == "cosine"


@pytest.fixture(scope="module")
def image_bc_checkpoint(synthetic_dataset, tmp_path_factory) -> Path:
    """lerobot-train on the synthetic dataset. Not `run_lerobot_train`: that fixture hard-codes
    `--policy.type=robodreamer` and U-Net flags, which an Image-BC config rejects."""
    out = tmp_path_factory.mktemp("train_image_bc") / "run"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")), "--policy.type=robodreamer_image_bc",
        "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.image_backbone=small_cnn",
        "--dataset.repo_id=local/synthetic", f"--dataset.root={synthetic_dataset}", "--dataset.video_backend=pyav",
        f"--output_dir={out}", f"--steps={TRAIN_STEPS}", "--batch_size=2", f"--save_freq={TRAIN_STEPS}",
        "--log_freq=1", "--num_workers=0", "--wandb.enable=false",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert "bc_loss" in proc.stdout + proc.stderr
    return out / "checkpoints" / f"{TRAIN_STEPS:06d}" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_train_checkpoint_reloads_identically_and_acts_for_a_batch_of_two(image_bc_checkpoint):
    from lerobot.policies.factory import make_pre_post_processors
    from safetensors.torch import load_file

    assert json.loads((image_bc_checkpoint / "config.json").read_text())["type"] == "robodreamer_image_bc"
    policy = ImageBCPolicy.from_pretrained(image_bc_checkpoint)
    saved = load_file(image_bc_checkpoint / "model.safetensors")
    state = policy.state_dict()
    assert set(saved) == set(state)
    for key, value in saved.items():
        assert torch.equal(state[key], value), key

    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(image_bc_checkpoint))
    obs = {CAMERA: torch.rand(2, 3, 32, 32), OBS_STATE: torch.rand(2, 4),
           "task": ["move red block near blue block", "pick red block"]}
    policy.reset()
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (2, 4) and torch.isfinite(action).all()


@pytest.mark.slow
def test_lerobot_eval_runs_the_checkpoint_on_the_tabletop(image_bc_checkpoint, tmp_path):
    out = tmp_path / "eval"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={image_bc_checkpoint}", "--policy.device=cpu",
        "--env.type=robodreamer_tabletop", "--env.task=test_unseen", "--env.max_instructions=1",
        "--env.image_size=32", "--env.episode_length=5",  # the synthetic training set has 32x32 frames
        "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={out}", "--seed=1000",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert "pc_success" in (out / "eval_info.json").read_text()


def test_the_instruction_alone_decides_the_action_sign():
    """Same images and state for both instructions, opposite targets: only the text path can fit this."""
    policy = make_policy(cond_dim=32, hidden_dim=128)
    torch.manual_seed(1)
    images = torch.rand(4, 3, 48, 48).repeat(2, 1, 1, 1)  # each image once with each instruction
    tasks = ["move left"] * 4 + ["move right"] * 4
    sign = torch.tensor([-1.0] * 4 + [1.0] * 4)
    batch = {CAMERA: images, OBS_STATE: torch.zeros(8, 4), "task": tasks,
             ACTION: sign[:, None, None].expand(8, 4, 4).clone(), f"{ACTION}_is_pad": torch.zeros(8, 4, dtype=torch.bool)}
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    policy.train()
    losses = []
    for _ in range(40):
        loss, info = policy(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(info["bc_loss"])
    assert losses[-1] < 0.05 * losses[0], losses
    pred = policy.predict_action_chunk({k: batch[k] for k in (CAMERA, OBS_STATE, "task")})
    assert pred.shape == (8, 4, 4)
    assert (pred[:4] < 0).all() and (pred[4:] > 0).all(), pred.mean((1, 2))


def test_padded_actions_do_not_count_in_the_loss():
    policy = make_policy()
    batch = {**observation(), ACTION: torch.rand(2, 4, 4), f"{ACTION}_is_pad": torch.zeros(2, 4, dtype=torch.bool)}
    batch[f"{ACTION}_is_pad"][:, 2:] = True
    a, _ = policy(batch)
    batch[ACTION][:, 2:] = 1e6
    b, _ = policy(batch)
    torch.testing.assert_close(a, b)


def test_held_gripper_holds_the_gripper_of_the_listed_verbs_only():
    obs = {**observation(), "task": ["push red block near blue block", "move red block near blue block"]}
    free = make_policy().select_action(obs)
    held = make_policy(held_gripper={"push": -0.3}).select_action(obs)
    assert held[0, -1].item() == pytest.approx(-0.3)
    torch.testing.assert_close(held[0, :-1], free[0, :-1])
    torch.testing.assert_close(held[1], free[1])


def test_select_action_plays_the_chunk_then_predicts_again(monkeypatch):
    policy = make_policy()
    obs = observation()
    chunk = policy.predict_action_chunk(obs)
    calls = []
    original = policy.predict_action_chunk
    monkeypatch.setattr(policy, "predict_action_chunk", lambda batch, **kw: calls.append(1) or original(batch, **kw))
    actions = [policy.select_action(obs) for _ in range(5)]
    assert len(calls) == 2  # steps 0 and 4
    for t in range(4):
        torch.testing.assert_close(actions[t], chunk[:, t])
    policy.reset()
    policy.select_action(obs)
    assert len(calls) == 3


def test_processors_normalise_and_unnormalise_with_dataset_stats():
    policy = make_policy()
    stats = {OBS_STATE: {"mean": torch.full((4,), 5.0), "std": torch.full((4,), 2.0)},
             ACTION: {"mean": torch.full((4,), 10.0), "std": torch.full((4,), 3.0)}}
    pre, post = make_robodreamer_image_bc_pre_post_processors(policy.config, stats)
    obs = pre({CAMERA: torch.rand(3, 48, 48), OBS_STATE: torch.full((4,), 7.0), "task": "pick red block"})
    torch.testing.assert_close(obs[OBS_STATE], torch.ones(1, 4))
    assert obs["task"] == ["pick red block"]
    torch.testing.assert_close(post(torch.zeros(1, 4)), torch.full((1, 4), 10.0))


def test_model_card_names_the_baseline_without_a_network_call():
    card = str(make_policy().generate_model_card("local/synthetic", "robodreamer_image_bc", None, None))
    assert "Image-BC baseline of RoboDreamer" in card and "arxiv.org/abs/2404.12377" in card
    assert "behavior-cloning" in card and "world-model" not in card


@pytest.mark.parametrize("breakage, message", [
    (lambda b: b.pop(CAMERA), CAMERA),
    (lambda b: b.pop(OBS_STATE), OBS_STATE),
    (lambda b: b.pop("task"), "task"),
    (lambda b: b.update(task=["pick red block", "  "]), "task[1]"),
    (lambda b: b.update({CAMERA: torch.rand(2, 3, 32, 32)}), CAMERA),
    (lambda b: b.update({CAMERA: torch.rand(2, 3, 3, 48, 48)}), CAMERA),
    (lambda b: b.update({OBS_STATE: torch.rand(2, 5)}), OBS_STATE),
])
def test_bad_inputs_fail_naming_the_key(breakage, message):
    policy = make_policy()
    batch = observation()
    breakage(batch)
    with pytest.raises((KeyError, ValueError), match=message.replace(".", r"\.").replace("[", r"\[")):
        policy.predict_action_chunk(batch)


def test_config_without_state_or_camera_is_refused():
    with pytest.raises(ValueError, match="observation.state"):
        make_policy(input_features={CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 48, 48))})
    with pytest.raises(ValueError, match="VISUAL"):
        make_policy(input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))})
    with pytest.raises(ValueError, match="image_backbone"):
        ImageBCConfig(image_backbone="vit")


@pytest.mark.parametrize("fused", [True, False])
def test_both_policies_build_adamw_with_the_fused_kernel_unless_told_not_to(fused):
    """Image-BC gets the same optimizer as RoboDreamer (the baselines train alike); the update matches
    PyTorch's default AdamW up to float rounding."""
    import torch

    from lerobot_policy_robodreamer import ImageBCConfig, RoboDreamerConfig

    for cfg in (ImageBCConfig(optimizer_fused=fused), RoboDreamerConfig(optimizer_fused=fused)):
        preset = cfg.get_optimizer_preset()
        assert preset.type == "robodreamer_adamw" and preset.fused is fused
        weights = torch.nn.Parameter(torch.randn(64, 8))
        start = weights.detach().clone()
        reference = torch.nn.Parameter(start.clone())
        optimizer, plain = preset.build([weights]), torch.optim.AdamW([reference], lr=preset.lr, betas=preset.betas,
                                                                      weight_decay=preset.weight_decay)
        assert optimizer.param_groups[0]["fused"] is fused
        for step in range(3):
            grad = torch.randn(64, 8, generator=torch.Generator().manual_seed(step))
            weights.grad, reference.grad = grad.clone(), grad.clone()
            optimizer.step()
            plain.step()
        assert (weights - start).abs().max() > 1e-4  # it moved
        torch.testing.assert_close(weights, reference, rtol=1e-5, atol=1e-6)
