"""The super-resolution cascade: stage-2 training on real low-res inputs, and a stage-1 plan refined at stage-2 size."""

import random
from types import SimpleNamespace

import pytest
import torch

from lerobot_robodreamer.cascade import check_stage_chain, low_res_condition, refine_plan, upsample_plan
from lerobot_robodreamer.text_encoding import HashedWordTextEncoder
from lerobot_robodreamer.video_unet import VideoUNet, VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel

INSTRUCTIONS = ["move red block near blue block", "pick red block"]
COMPONENTS = [["move red block", "near blue block"], ["pick red block"]]


def make_model(super_resolution: bool, **kw) -> VideoWorldModel:
    torch.manual_seed(0)
    unet = VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                           extra_video_channels=3 if super_resolution else 0, noise_level_conditioning=super_resolution)
    return VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8), **kw)


def test_resizing_keeps_time_and_range_and_low_res_is_a_blurred_copy():
    video = torch.rand(2, 3, 4, 8, 8) * 2 - 1
    up = upsample_plan(video, 16)
    assert up.shape == (2, 3, 4, 16, 16) and up.abs().max() <= 1
    assert upsample_plan(video, 8) is video
    hi = torch.rand(2, 3, 4, 16, 16) * 2 - 1
    low = low_res_condition(hi, 8)
    assert low.shape == hi.shape
    flat = torch.full((1, 3, 2, 16, 16), 0.25)
    torch.testing.assert_close(low_res_condition(flat, 4), flat)  # a constant survives down-up sampling
    assert (low - hi).abs().mean() > 0.05  # detail above the low resolution is gone


def test_super_resolution_unet_takes_the_low_res_plan_and_noise_level():
    net = VideoUNet(VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4,
                                    extra_video_channels=3, noise_level_conditioning=True))
    args = (torch.randn(2, 3, 2, 16, 16), torch.tensor([1, 9]), torch.randn(2, 3, 16, 16), torch.randn(2, 2, 16),
            torch.ones(2, 2, dtype=torch.bool))
    assert net(*args, torch.randn(2, 3, 2, 16, 16), torch.tensor([0, 20])).shape == (2, 3, 2, 16, 16)
    with pytest.raises(ValueError, match="low-resolution plan"):
        net(*args, None, torch.tensor([0, 20]))
    with pytest.raises(ValueError, match="noise_level"):
        net(*args, torch.randn(2, 3, 2, 16, 16))


def test_stage_2_trains_a_few_steps_and_refines_an_upsampled_stage_1_plan():
    base, sr = make_model(False, condition_dropout_prob=0.0), make_model(True, condition_dropout_prob=0.0)
    g = torch.Generator().manual_seed(0)
    first_hi = torch.rand(2, 3, 16, 16, generator=g) * 2 - 1
    future_hi = (first_hi[:, :, None] + 0.3 * torch.randn(2, 3, 2, 16, 16, generator=g)).clamp(-1, 1)
    low = low_res_condition(future_hi, 8)  # what stage 1 (8x8) can deliver, at 16x16
    opt = torch.optim.Adam(sr.denoiser.parameters(), lr=3e-3)

    def loss_at(seed):
        return sr.loss(future_hi, first_hi, INSTRUCTIONS, COMPONENTS, low_res=low,
                       generator=torch.Generator().manual_seed(seed), rng=random.Random(seed))[0]

    with torch.no_grad():
        before = sum(loss_at(s).item() for s in range(4))
    for step in range(8):
        opt.zero_grad()
        loss = loss_at(100 + step)
        assert torch.isfinite(loss)
        loss.backward()
        opt.step()
    with torch.no_grad():
        after = sum(loss_at(s).item() for s in range(4))
    assert after < before
    sr.update_ema()

    # Inference: stage 1 plans at 8x8, stage 2 refines the upsampled plan at 16x16.
    first_lo = torch.nn.functional.interpolate(first_hi, size=(8, 8), mode="bilinear", antialias=True)
    plan_lo = base.sample(first_lo, INSTRUCTIONS, COMPONENTS, 2, 2, 3.0, generator=torch.Generator().manual_seed(1))
    assert plan_lo.shape == (2, 3, 2, 8, 8)
    plan_hi = refine_plan(sr, plan_lo, first_hi, INSTRUCTIONS, COMPONENTS, 2, 3.0, generator=torch.Generator().manual_seed(1))
    assert plan_hi.shape == (2, 3, 2, 16, 16) and plan_hi.abs().max() <= 1
    with pytest.raises(ValueError, match="needs low_res"):
        sr.sample(first_hi, INSTRUCTIONS, COMPONENTS, 2, 2, 3.0)
    with pytest.raises(ValueError, match="base"):
        base.loss(future_hi, first_hi, INSTRUCTIONS, COMPONENTS, low_res=low)


def test_residual_of_a_super_resolution_stage_is_taken_from_the_low_res_plan():
    sr = make_model(True)
    first = torch.rand(1, 3, 8, 8) * 2 - 1
    future, low = torch.rand(1, 3, 2, 8, 8) * 2 - 1, torch.rand(1, 3, 2, 8, 8) * 2 - 1
    torch.testing.assert_close(sr.to_target(future, first, low), (future - low) / 2)
    torch.testing.assert_close(sr.from_target(sr.to_target(future, first, low), first, low), future)


def test_stage_chain_is_checked():
    stage = lambda k, res, size, frames=4: SimpleNamespace(cascade_stage=k, cascade_resolutions=res, image_size=size,  # noqa: E731
                                                           plan_frames=frames, frame_stride=4)
    check_stage_chain(16, 4, 4, [stage(1, (16, 32, 64), 32), stage(2, (16, 32, 64), 64)])
    with pytest.raises(ValueError, match="expected stage 1"):
        check_stage_chain(16, 4, 4, [stage(2, (16, 32, 64), 64)])
    with pytest.raises(ValueError, match="upsampled from 8x8"):
        check_stage_chain(16, 4, 4, [stage(1, (8, 32), 32)])
    with pytest.raises(ValueError, match="must agree"):
        check_stage_chain(16, 4, 4, [stage(1, (16, 32), 32, frames=7)])
