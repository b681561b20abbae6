"""A latent world model through LeRobot's CLI: autoencoder, lerobot-train, a checkpoint that stands alone."""

from __future__ import annotations

import shutil

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_policy_robodreamer import RoboDreamerConfig

LATENT_FLAGS = ["--policy.latent_world_model=true", "--policy.autoencoder_channels=[8,16]",
                "--policy.autoencoder_latent_channels=4"]


def config(**kw) -> RoboDreamerConfig:
    return RoboDreamerConfig(
        device="cpu",
        input_features={"observation.image": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
                        "observation.state": PolicyFeature(FeatureType.STATE, (4,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))}, **kw)


def test_latent_fields_are_checked():
    assert config(latent_world_model=True, autoencoder_channels=(32, 64, 64)).latent_size == 8
    assert config().latent_size == 32
    with pytest.raises(ValueError, match="latent side"):
        config(latent_world_model=True, autoencoder_channels=(8, 16, 16, 16), unet_channels=(8, 16, 32, 64),
               attention_levels=(False,) * 4, norm_groups=4, attention_heads=4)
    with pytest.raises(ValueError, match="cascade_resolutions"):
        config(latent_world_model=True, cascade_resolutions=(32, 64))


@pytest.mark.slow
def test_lerobot_train_a_latent_world_model_whose_checkpoint_needs_no_autoencoder_dir(
        synthetic_dataset, run_lerobot_train, tmp_path):
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.constants import OBS_STATE

    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_robodreamer.autoencoder_training import main as train_autoencoder

    ae_dir = tmp_path / "autoencoder"
    train_autoencoder(["--dataset.root", str(synthetic_dataset), "--dataset.repo_id", "local/synthetic",
                       "--output", str(ae_dir), "--channels", "8,16", "--steps", "5", "--batch-size", "4",
                       "--frames", "40"])
    proc = run_lerobot_train(synthetic_dataset, tmp_path / "run", *LATENT_FLAGS, f"--policy.autoencoder_path={ae_dir}")
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    assert "diffusion_loss" in proc.stdout + proc.stderr
    ckpt = tmp_path / "run" / "checkpoints" / "000003" / "pretrained_model"
    shutil.rmtree(ae_dir)  # the checkpoint holds the autoencoder: its directory may be gone

    policy = RoboDreamerPolicy.from_pretrained(ckpt)
    ae = policy.planner.world_model.autoencoder
    assert bool(ae.is_trained) and ae.latent_std.ne(1).any()  # weights and statistics came from the checkpoint
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    policy.config.save_predicted_video = True
    obs = {"observation.image": torch.rand(1, 3, 32, 32), OBS_STATE: torch.rand(1, 4), "task": ["pick red block"]}
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (1, 4) and torch.isfinite(action).all()
    assert policy.last_predicted_latents.shape == (1, 3, policy.config.plan_frames, 32, 32)  # decoded frames


def test_a_world_model_stage_may_change_the_world_model_and_keeps_the_inverse_dynamics(synthetic_dataset, tmp_path):
    """`--policy.path=<pixel checkpoint> --policy.train_parts=[world_model] --policy.latent_world_model=true`: the
    checkpoint's inverse dynamics is kept, the new world model starts fresh; the same in an IDM-only stage fails."""
    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_robodreamer.autoencoder_training import main as train_autoencoder

    ae_dir = tmp_path / "autoencoder"
    train_autoencoder(["--dataset.root", str(synthetic_dataset), "--dataset.repo_id", "local/synthetic",
                       "--output", str(ae_dir), "--channels", "8,16", "--steps", "2", "--batch-size", "4",
                       "--frames", "40"])
    small = dict(unet_channels=(8, 16), attention_levels=(False, True), norm_groups=4, idm_backbone="small_cnn")
    pixel = RoboDreamerPolicy(config(**small))
    pixel.save_pretrained(tmp_path / "pixel")
    latent = dict(small, latent_world_model=True, autoencoder_channels=(8, 16), autoencoder_path=str(ae_dir))

    stage = RoboDreamerPolicy.from_pretrained(tmp_path / "pixel", config=config(**latent, train_parts=("world_model",)))
    before, after = pixel.state_dict(), stage.state_dict()
    idm = [k for k in before if k.startswith("planner.inverse_dynamics.")]
    assert idm and all(torch.equal(before[k], after[k]) for k in idm)
    assert bool(stage.planner.world_model.autoencoder.is_trained)  # from autoencoder_path, absent in the checkpoint
    with pytest.raises(ValueError, match="Only a part this stage trains may change shape"):
        RoboDreamerPolicy.from_pretrained(tmp_path / "pixel", config=config(**latent, train_parts=("inverse_dynamics",)))


def test_a_world_model_stage_that_adds_grounding_channels_starts_from_the_checkpoints_function(tmp_path):
    """The stem gains input channels: its trained weights stay on the old ones and the new ones start at zero, so a
    zero grounding map gives exactly the checkpoint's prediction."""
    from lerobot_policy_robodreamer import RoboDreamerPolicy

    small = dict(unet_channels=(8, 16), attention_levels=(False, True), norm_groups=4, idm_backbone="small_cnn")
    torch.manual_seed(0)
    base = RoboDreamerPolicy(config(**small))
    base.save_pretrained(tmp_path / "base")
    stage = RoboDreamerPolicy.from_pretrained(
        tmp_path / "base", config=config(**small, grounding_channels=2, train_parts=("world_model",)))
    old, new = base.planner.world_model.denoiser.unet, stage.planner.world_model.denoiser.unet
    old_w, new_w = old.stem.spatial.weight, new.stem.spatial.weight
    assert new_w.shape[1] == old_w.shape[1] + 2
    assert torch.equal(new_w[:, : old_w.shape[1]], old_w) and not new_w[:, old_w.shape[1]:].any()
    ema = stage.planner.world_model.ema.shadow("unet.stem.spatial.weight")  # sampling reads the EMA weights
    assert torch.equal(ema[:, : old_w.shape[1]], base.planner.world_model.ema.shadow("unet.stem.spatial.weight"))
    assert not ema[:, old_w.shape[1]:].any()
    cfg = old.cfg
    noisy, first = torch.randn(2, cfg.in_channels, 3, 8, 8), torch.randn(2, cfg.in_channels, 8, 8)
    t, tokens, mask = torch.tensor([3, 50]), torch.randn(2, 4, cfg.cond_dim), torch.ones(2, 4, dtype=torch.bool)
    with torch.no_grad():
        expected = old(noisy, t, first, tokens, mask)
        got = new(noisy, t, first, tokens, mask, grounding=torch.zeros(2, 2, 8, 8))
    assert torch.allclose(got, expected, atol=1e-6)


def test_a_composed_stage_from_a_monolithic_checkpoint_keeps_every_weight_and_composes_the_components(tmp_path):
    """The CPU recipe's stage 3: a monolithic checkpoint loaded with `composition=compositional` and the shared
    canvas. Nothing is re-initialised; a one-component instruction plans exactly as the monolithic model does, and
    an instruction of two components is composed from their passes, not read as the sentence."""
    from lerobot_policy_robodreamer import RoboDreamerPolicy

    small = dict(unet_channels=(8, 16), attention_levels=(False, True), norm_groups=4, idm_backbone="small_cnn",
                 grounding_channels=2, grounding_target="roles")
    torch.manual_seed(0)
    mono = RoboDreamerPolicy(config(**small, composition="monolithic"))
    with torch.no_grad():  # a fresh U-Net's zero-initialised output layer would predict the same for any condition
        for p in mono.parameters():
            p.add_(0.05 * torch.randn_like(p))
    mono.save_pretrained(tmp_path / "mono")
    composed = RoboDreamerPolicy.from_pretrained(
        tmp_path / "mono", config=config(**small, composition="compositional", grounding_shared=True,
                                         train_parts=("world_model",)))
    before, after = mono.state_dict(), composed.state_dict()
    assert before.keys() == after.keys() and all(torch.equal(before[k], after[k]) for k in before)

    frame = torch.rand(1, 3, 32, 32) * 2 - 1
    noise = torch.randn(1, 3, 2, 32, 32)

    def plan(policy, text, components):
        return policy.planner.world_model.sample(frame, [text], [components], 2, 2, 3.0, noise=noise, use_ema=False)

    one = "pick red block"
    assert torch.allclose(plan(composed, one, [one]), plan(mono, one, [one]), atol=1e-5)
    two = "move red block near blue block"
    assert not torch.allclose(plan(composed, two, ["move red block", "near blue block"]),
                              plan(mono, two, ["move red block", "near blue block"]), atol=1e-4)
