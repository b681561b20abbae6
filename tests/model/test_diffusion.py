import torch

from lerobot_robodreamer.diffusion import VideoSampler, make_scheduler, min_snr_weight, training_target
from lerobot_robodreamer.video_unet import VideoUNet, VideoUNetConfig


def randomised_unet(seed: int = 0) -> VideoUNet:
    """A small U-Net whose zero-initialised output layers are randomised, so that predictions are not 0."""
    torch.manual_seed(seed)
    net = VideoUNet(VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4))
    for p in net.parameters():
        if torch.count_nonzero(p) == 0:
            torch.nn.init.normal_(p, std=0.05)
    return net.eval()


def conditions(b: int, slots: int, length: int = 3, dim: int = 16, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    tokens = torch.randn(b, slots, length, dim, generator=g)
    token_mask = torch.ones(b, slots, length, dtype=torch.bool)
    token_mask[:, :, -1] = False
    component_mask = torch.ones(b, slots - 1, dtype=torch.bool)
    component_mask[1, -1] = False  # the second sample has one component fewer
    return tokens, token_mask, component_mask


def test_v_target_matches_definition():
    sched = make_scheduler(200)
    x0, eps = torch.randn(4, 3, 2, 8, 8), torch.randn(4, 3, 2, 8, 8)
    t = torch.tensor([0, 50, 120, 199])
    ab = sched.alphas_cumprod[t].view(-1, 1, 1, 1, 1)
    assert torch.allclose(training_target(sched, x0, eps, t), ab.sqrt() * eps - (1 - ab).sqrt() * x0, atol=1e-6)


def test_min_snr_weight_for_v_prediction():
    sched = make_scheduler(200)
    t = torch.tensor([0, 100, 199])
    ab = sched.alphas_cumprod[t]
    snr = ab / (1 - ab)
    expected = torch.minimum(snr, torch.tensor(5.0)) / (snr + 1)
    assert torch.allclose(min_snr_weight(sched, t, 5.0), expected)
    assert torch.equal(min_snr_weight(sched, t, 0.0), torch.ones(3))
    # Low-noise steps (huge SNR) are down-weighted relative to high-noise ones.
    w = min_snr_weight(sched, t, 5.0)
    assert w[0] < w[1]


def test_batched_composition_equals_sequential_per_component_passes():
    net = randomised_unet()
    tokens, token_mask, component_mask = conditions(b=2, slots=3)
    first = torch.randn(2, 3, 8, 8, generator=torch.Generator().manual_seed(2))
    sampler = VideoSampler(make_scheduler(200), num_inference_steps=4, guidance_scale=3.0)
    kwargs = dict(shape=(2, 3, 3, 8, 8), noise=torch.randn(2, 3, 3, 8, 8, generator=torch.Generator().manual_seed(3)))
    batched = sampler.sample(net, first, tokens, token_mask, component_mask, batched=True, **kwargs)
    sequential = sampler.sample(net, first, tokens, token_mask, component_mask, batched=False, **kwargs)
    assert batched.abs().max() > 0
    torch.testing.assert_close(batched, sequential, atol=1e-5, rtol=1e-4)


def test_sampling_is_deterministic_for_a_fixed_generator():
    net = randomised_unet()
    tokens, token_mask, component_mask = conditions(b=2, slots=3)
    first = torch.randn(2, 3, 8, 8)
    sampler = VideoSampler(make_scheduler(200), num_inference_steps=3, guidance_scale=2.0, eta=1.0)
    run = lambda seed: sampler.sample(net, first, tokens, token_mask, component_mask, shape=(2, 3, 2, 8, 8),
                                      generator=torch.Generator().manual_seed(seed))
    a, b, c = run(7), run(7), run(8)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_ddim_clips_x0_into_the_data_range():
    net = randomised_unet()
    tokens, token_mask, component_mask = conditions(b=2, slots=2)
    sampler = VideoSampler(make_scheduler(200), num_inference_steps=5, guidance_scale=20.0)
    out = sampler.sample(net, torch.randn(2, 3, 8, 8), tokens, token_mask, component_mask, shape=(2, 3, 2, 8, 8),
                         generator=torch.Generator().manual_seed(0))
    assert out.abs().max() <= 1.0 + 1e-5
