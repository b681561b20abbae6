"""The frozen frame autoencoder of a latent world model, its trainer, and the world model on its latents."""

from __future__ import annotations

import json

import pytest
import torch

from lerobot_robodreamer.autoencoder_training import main as train_autoencoder
from lerobot_robodreamer.frame_autoencoder import LATENT_STATS_FILE, FrameAutoencoder
from lerobot_robodreamer.image_conditioning import make_goal_encoder
from lerobot_robodreamer.text_encoding import HashedWordTextEncoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import GoalRef, VideoWorldModel

CHANNELS = (8, 16)  # 32 px -> 16 x 16 latents: small and fast


@pytest.fixture(scope="module")
def autoencoder_dir(synthetic_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("ae") / "autoencoder"
    train_autoencoder(["--dataset.root", str(synthetic_dataset), "--dataset.repo_id", "local/synthetic",
                       "--output", str(out), "--channels", "8,16", "--latent-channels", "4", "--steps", "30",
                       "--batch-size", "8", "--frames", "60", "--log-every", "10"])
    return out


def test_trainer_writes_a_loadable_autoencoder_with_its_statistics_and_log(autoencoder_dir):
    assert (autoencoder_dir / "config.json").is_file()
    stats = json.loads((autoencoder_dir / LATENT_STATS_FILE).read_text())
    assert len(stats["mean"]) == len(stats["std"]) == 4 and all(s > 0 for s in stats["std"])
    log = json.loads((autoencoder_dir / "training_log.json").read_text())
    assert log["latent_shape"] == [4, 16, 16]
    assert [r["step"] for r in log["log"]] == [10, 20, 30]
    assert log["log"][-1]["mse"] < log["log"][0]["mse"]  # it learns
    assert log["held_out_frames"] > 0 and "blocks_kept" in log["held_out"]
    assert log["command"].startswith("robodreamer-train-autoencoder ")


def test_latents_are_standardised_and_the_memo_returns_what_the_encoder_computes(autoencoder_dir, synthetic_dataset):
    from lerobot_robodreamer.autoencoder_training import load_frames

    frames, _, _ = load_frames(str(synthetic_dataset), "local/synthetic", None, 40, 32, seed=1)
    ae = FrameAutoencoder(CHANNELS, 4, 32, str(autoencoder_dir))
    assert bool(ae.is_trained) and not any(p.requires_grad for p in ae.parameters())
    latents = ae.encode(frames, memoise=True)
    assert latents.shape == (40, 4, 16, 16)
    assert latents.mean((0, 2, 3)).abs().max() < 0.5 and (latents.std((0, 2, 3)) - 1).abs().max() < 0.5
    unique = len({f.numpy().tobytes() for f in frames})  # the square stops at the border: repeated frames
    assert len(ae._cache) == unique
    again = ae.encode(frames[[3, 1, 3]], memoise=True)  # served from the memo, in the order asked, duplicates included
    torch.testing.assert_close(again, ae._encode_uncached(frames[[3, 1, 3]]), atol=1e-5, rtol=1e-5)
    assert len(ae._cache) == unique
    decoded = ae.decode(latents[:2])
    assert decoded.shape == (2, 3, 32, 32) and decoded.abs().max() <= 1


def test_an_untrained_or_mismatched_autoencoder_is_a_clear_error(autoencoder_dir, tmp_path):
    with pytest.raises(RuntimeError, match="does not exist"):
        FrameAutoencoder(CHANNELS, 4, 32, str(tmp_path / "nowhere")).encode(torch.zeros(1, 3, 32, 32))
    with pytest.raises(RuntimeError, match="no trained weights"):
        FrameAutoencoder(CHANNELS, 4, 32).encode(torch.zeros(1, 3, 32, 32))
    with pytest.raises(ValueError, match="block_out_channels"):
        FrameAutoencoder((8, 16, 16), 4, 32, str(autoencoder_dir))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no config.json"):
        FrameAutoencoder(CHANNELS, 4, 32, str(tmp_path / "empty"))


def test_weights_from_a_state_dict_mark_it_trained_and_drop_stale_latents(autoencoder_dir):
    trained = FrameAutoencoder(CHANNELS, 4, 32, str(autoencoder_dir))
    fresh = FrameAutoencoder(CHANNELS, 4, 32)
    frame = torch.rand(1, 3, 32, 32) * 2 - 1
    fresh.is_trained.fill_(True)
    stale = fresh.encode(frame, memoise=True)
    fresh.load_state_dict(trained.state_dict())
    torch.testing.assert_close(fresh.encode(frame, memoise=True), trained.encode(frame))
    assert not torch.allclose(stale, trained.encode(frame))


def latent_world_model(autoencoder_dir) -> VideoWorldModel:
    torch.manual_seed(0)
    unet = VideoUNetConfig(in_channels=4, channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4)
    return VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8),
                           autoencoder=FrameAutoencoder(CHANNELS, 4, 32, str(autoencoder_dir)))


def test_a_latent_world_model_trains_the_unet_only_and_plans_in_frames(autoencoder_dir):
    wm = latent_world_model(autoencoder_dir)
    first, future = torch.rand(2, 3, 32, 32) * 2 - 1, torch.rand(2, 3, 3, 32, 32) * 2 - 1
    loss, _ = wm.loss(future, first, ["pick red block"] * 2, [["pick red block"]] * 2,
                      generator=torch.Generator().manual_seed(0))
    loss.backward()
    memo = len(wm.autoencoder._cache)
    assert memo == 2 * 3 + 2  # the loss memoises every frame it encoded
    assert all(p.grad is None for p in wm.autoencoder.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in wm.denoiser.unet.parameters())
    assert wm.diffused_shape((2, 3, 3, 32, 32)) == (2, 4, 3, 16, 16)
    plan = wm.sample(first, ["pick red block"] * 2, [["pick red block"]] * 2, num_frames=3, num_inference_steps=2,
                     guidance_scale=2.0, generator=torch.Generator().manual_seed(0))
    assert plan.shape == (2, 3, 3, 32, 32) and plan.abs().max() <= 1
    assert len(wm.autoencoder._cache) == memo  # planning does not grow the memo: its frames are new every time
    noise = torch.randn(wm.diffused_shape(future.shape))
    err = wm.denoising_error(future, first, [["pick red block"]] * 2, noise, torch.tensor([5, 100]))
    assert err.shape == (2,) and torch.isfinite(err).all()


def test_a_latent_world_models_goal_channels_read_the_goal_image_averaged_to_the_latent_grid(autoencoder_dir, monkeypatch):
    torch.manual_seed(0)
    unet = VideoUNetConfig(in_channels=4, channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                           goal_channels=3)
    wm = VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8),
                         goal_encoder=make_goal_encoder("conv", ("goal_image",), 16, 32, channels=(8, 16)),
                         goal_modalities=("goal_image",), autoencoder=FrameAutoencoder(CHANNELS, 4, 32, str(autoencoder_dir)))
    seen = []
    forward = wm.denoiser.unet.forward
    monkeypatch.setattr(wm.denoiser.unet, "forward", lambda *a, **k: (seen.append(k.get("goal_image")), forward(*a, **k))[1])
    first, future = torch.rand(2, 3, 32, 32) * 2 - 1, torch.rand(2, 3, 3, 32, 32) * 2 - 1
    goal = torch.rand(2, 3, 32, 32) * 2 - 1
    loss, _ = wm.loss(future, first, ["pick red block"] * 2, [["pick red block"]] * 2, goals={"goal_image": goal},
                      chosen=[["pick red block", GoalRef("goal_image", 0)], [GoalRef("goal_image", 1)]])
    assert torch.isfinite(loss)
    images = seen[0]  # (M, 3, 16, 16): the flat rows of the chosen conditions, zeros for the language row
    assert images.shape == (3, 3, 16, 16) and images[0].abs().sum() == 0
    torch.testing.assert_close(images[2], torch.nn.functional.avg_pool2d(goal[1:2], 2)[0])  # 2 x 2 cells, averaged
    plan = wm.sample(first, ["pick red block"] * 2, [["pick red block"]] * 2, num_frames=3, num_inference_steps=2,
                     guidance_scale=2.0, goals={"goal_image": goal})
    assert plan.shape == (2, 3, 3, 32, 32)


def test_latent_channels_must_match_the_unet(autoencoder_dir):
    unet = VideoUNetConfig(in_channels=3, channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4)
    with pytest.raises(ValueError, match="latent channels"):
        VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8),
                        autoencoder=FrameAutoencoder(CHANNELS, 4, 32, str(autoencoder_dir)))
