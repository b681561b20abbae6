import cv2
import numpy as np
import pytest
import torch

from lerobot_robodreamer.image_conditioning import (
    ConvImageEncoder,
    as_image_batch,
    goal_sketch,
    make_goal_encoder,
    sketch_to_encoder_input,
    to_uint8_hwc,
)


def scene(batch: int = 2, size: int = 32, seed: int = 0) -> torch.Tensor:
    """Coloured squares on grey, (B, 3, H, W) in [0, 1] with exact uint8 levels (like decoded frames)."""
    rng = np.random.default_rng(seed)
    images = np.full((batch, size, size, 3), 120, dtype=np.uint8)
    for b in range(batch):
        for _ in range(3):
            y, x = rng.integers(0, size - 8, size=2)
            images[b, y : y + 8, x : x + 8] = rng.integers(0, 256, size=3)
    return torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255


def test_sketch_is_exactly_cv2_canny_of_the_goal_image():
    goal = scene()
    sketch = goal_sketch(goal, 100, 200)
    assert sketch.shape == (2, 1, 32, 32) and sketch.dtype == torch.float32
    for b in range(2):
        rgb = (goal[b].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        expected = cv2.Canny(rgb, 100, 200)
        np.testing.assert_array_equal((sketch[b, 0].numpy() * 255).astype(np.uint8), expected)
    assert sketch.sum() > 0  # the squares have edges
    # the thresholds are parameters: a high threshold above every gradient finds nothing
    assert goal_sketch(goal, 5000, 6000).sum() == 0


def test_uint8_round_trip_and_caller_formats():
    goal = scene(1)
    np.testing.assert_array_equal(to_uint8_hwc(goal)[0], (goal[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
    hwc = to_uint8_hwc(goal)  # what an env returns
    torch.testing.assert_close(as_image_batch(hwc, "goal"), goal)
    torch.testing.assert_close(as_image_batch(goal[0], "goal"), goal)
    with pytest.raises(ValueError, match="3 colour channels"):
        as_image_batch(torch.rand(1, 4, 8, 8), "goal")


def test_conv_encoder_tokens_and_shared_encoder_tells_modalities_apart():
    torch.manual_seed(0)
    assert ConvImageEncoder(16, 32, (8, 8, 8))(torch.randn(2, 3, 32, 32)).shape == (2, 16, 16)
    enc = make_goal_encoder("conv", ("goal_image", "goal_sketch"), 16, 32, channels=(8, 16))
    with torch.no_grad():
        enc.modality_embedding.normal_()
    image = torch.rand(2, 3, 32, 32) * 2 - 1
    tokens, mask = enc(image, "goal_image")
    assert tokens.shape == (2, 64, 16) and mask.all()
    assert not torch.allclose(enc(image, "goal_sketch")[0], tokens)
    assert sketch_to_encoder_input(torch.zeros(2, 1, 8, 8)).shape == (2, 3, 8, 8)


def test_goal_tokens_are_normalised_so_a_small_image_difference_reaches_text_scale():
    """A from-scratch conv encoder emits tokens far smaller than text tokens, mostly a bias common to every
    image (the CPU recipe's world model then ignored the goal). normalize (the default) puts every token at
    unit scale before the modality embedding; normalize=False is the encoder the earlier checkpoints had."""
    torch.manual_seed(0)
    kwargs = dict(channels=(8, 16))
    normed = make_goal_encoder("conv", ("goal_image",), 16, 32, **kwargs)
    torch.manual_seed(0)
    raw = make_goal_encoder("conv", ("goal_image",), 16, 32, normalize=False, **kwargs)
    with torch.no_grad():
        normed.modality_embedding.normal_()
        raw.modality_embedding.copy_(normed.modality_embedding)
    images = scene(2) * 2 - 1
    tokens = normed(images, "goal_image")[0] - normed.modality_embedding[0]
    torch.testing.assert_close(tokens.mean(-1), torch.zeros(2, 64), atol=1e-5, rtol=0)
    torch.testing.assert_close(tokens.var(-1, unbiased=False), torch.ones(2, 64), atol=1e-3, rtol=0)
    features = raw.backbone(images)
    torch.testing.assert_close(raw(images, "goal_image")[0], features + raw.modality_embedding[0])  # unchanged
    assert features.pow(2).mean().sqrt() < 0.5  # the scale problem the normalisation removes
    # the two images' tokens differ by more after normalisation than before
    assert (tokens[0] - tokens[1]).abs().mean() > 2 * (features[0] - features[1]).abs().mean()


def write_tiny_vae(path):
    from diffusers import AutoencoderKL

    torch.manual_seed(0)
    vae = AutoencoderKL(in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D", "DownEncoderBlock2D"),
                        up_block_types=("UpDecoderBlock2D", "UpDecoderBlock2D"), block_out_channels=(8, 8),
                        latent_channels=4, norm_num_groups=4, layers_per_block=1, sample_size=16)
    vae.save_pretrained(path)
    return vae


@pytest.mark.parametrize("layout", ["flat", "stable_diffusion_folder"])
def test_vae_encoder_loads_a_local_autoencoder_kl_frozen(tmp_path, layout):
    root = tmp_path / "sd"
    reference = write_tiny_vae(root / "vae" if layout == "stable_diffusion_folder" else root)
    enc = make_goal_encoder("vae", ("goal_image",), 16, 16, path=str(root))
    backbone = enc.backbone
    assert not any(p.requires_grad for p in backbone.vae.parameters())
    assert backbone.vae.decoder is None  # only the encoder is kept (and checkpointed)
    image = torch.rand(2, 3, 16, 16) * 2 - 1
    tokens, mask = enc(image, "goal_image")
    assert tokens.shape == (2, 8 * 8, 16) and mask.all()  # two down blocks: factor 2
    with torch.no_grad():
        latents = reference.encode(image).latent_dist.mean * reference.config.scaling_factor
    raw = backbone.project(latents.flatten(2).transpose(1, 2)) + backbone.position
    expected = torch.nn.functional.layer_norm(raw, (16,)) + enc.modality_embedding[0]  # goal tokens are normalised
    torch.testing.assert_close(tokens, expected)
    tokens.sum().backward()
    assert backbone.project.weight.grad is not None
    enc.train()
    assert not backbone.vae.training


def test_missing_vae_and_unknown_encoder_are_clear_errors(tmp_path):
    with pytest.raises(OSError, match="Could not load the image VAE"):
        make_goal_encoder("vae", ("goal_image",), 16, 16, path=str(tmp_path / "nope"))
    with pytest.raises(ValueError, match="image_condition_encoder_path"):
        make_goal_encoder("vae", ("goal_image",), 16, 16)
    with pytest.raises(ValueError, match="Unknown image condition encoder"):
        make_goal_encoder("clip", ("goal_image",), 16, 16)
    with pytest.raises(ValueError, match="goal modalities"):
        make_goal_encoder("conv", ("depth",), 16, 16, channels=(8,))
