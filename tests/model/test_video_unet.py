import pytest
import torch

from lerobot_robodreamer.video_unet import PseudoConv3d, VideoUNet, VideoUNetConfig


def small_config(**kw) -> VideoUNetConfig:
    return VideoUNetConfig(channels=(8, 16, 16), attention_levels=(False, True, True), cond_dim=16, norm_groups=4, **kw)


@pytest.mark.parametrize("frames", [1, 3, 4])
@pytest.mark.parametrize("temporal_attention", [False, True])
def test_shapes_and_time_never_downsampled(frames, temporal_attention):
    net = VideoUNet(small_config(temporal_attention=temporal_attention))
    x = torch.randn(2, 3, frames, 16, 16)
    out = net(x, torch.tensor([3, 150]), torch.randn(2, 3, 16, 16), torch.randn(2, 4, 16), torch.ones(2, 4, dtype=torch.bool))
    assert out.shape == x.shape


def test_temporal_conv_starts_as_identity():
    conv = PseudoConv3d(4, 4)
    x = torch.randn(1, 4, 5, 6, 6)
    spatial_only = conv.spatial(x.transpose(1, 2).reshape(5, 4, 6, 6)).reshape(1, 5, 4, 6, 6).transpose(1, 2)
    torch.testing.assert_close(conv(x), spatial_only)


def test_every_parameter_gets_a_gradient():
    net = VideoUNet(small_config(temporal_attention=True))
    for p in net.parameters():  # undo the zero-inits so that gradients reach every layer
        if torch.count_nonzero(p) == 0:
            torch.nn.init.normal_(p, std=0.05)
    out = net(torch.randn(2, 3, 3, 16, 16), torch.tensor([1, 2]), torch.randn(2, 3, 16, 16), torch.randn(2, 4, 16),
              torch.ones(2, 4, dtype=torch.bool))
    out.square().mean().backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or p.grad.abs().sum() == 0]
    assert dead == []


def test_condition_changes_the_prediction_and_padding_does_not():
    torch.manual_seed(0)
    net = VideoUNet(small_config())
    for p in net.parameters():
        if torch.count_nonzero(p) == 0:
            torch.nn.init.normal_(p, std=0.05)
    x, t, first = torch.randn(1, 3, 2, 16, 16), torch.tensor([10]), torch.randn(1, 3, 16, 16)
    tokens = torch.randn(1, 3, 16)
    mask = torch.tensor([[True, True, False]])
    base = net(x, t, first, tokens, mask)
    padded = tokens.clone()
    padded[:, 2] = 100.0  # a masked-out token must not matter
    torch.testing.assert_close(net(x, t, first, padded, mask), base)
    assert not torch.allclose(net(x, t, first, torch.randn(1, 3, 16), mask), base)


def test_goal_channels_join_the_input_and_default_to_zeros():
    torch.manual_seed(0)
    net = VideoUNet(small_config(goal_channels=3))
    for p in net.parameters():
        if torch.count_nonzero(p) == 0:
            torch.nn.init.normal_(p, std=0.05)
    x, t, first = torch.randn(2, 3, 2, 16, 16), torch.tensor([10, 20]), torch.randn(2, 3, 16, 16)
    tokens, mask = torch.randn(2, 3, 16), torch.ones(2, 3, dtype=torch.bool)
    base = net(x, t, first, tokens, mask)
    torch.testing.assert_close(net(x, t, first, tokens, mask, goal_image=torch.zeros(2, 3, 16, 16)), base)
    assert not torch.allclose(net(x, t, first, tokens, mask, goal_image=torch.randn(2, 3, 16, 16)), base)
    with pytest.raises(ValueError, match=r"goal_image must be \(2, 3, 16, 16\)"):
        net(x, t, first, tokens, mask, goal_image=torch.zeros(2, 1, 16, 16))


def test_bad_config_and_bad_size_are_reported():
    with pytest.raises(ValueError, match="attention_levels"):
        VideoUNetConfig(channels=(8, 16), attention_levels=(True,))
    with pytest.raises(ValueError, match="divisible"):
        VideoUNetConfig(channels=(8, 12), attention_levels=(False, True), norm_groups=8)
    net = VideoUNet(small_config())
    with pytest.raises(ValueError, match="divisible by 4"):
        net(torch.randn(1, 3, 2, 10, 10), torch.tensor([1]), torch.randn(1, 3, 10, 10), torch.randn(1, 2, 16),
            torch.ones(1, 2, dtype=torch.bool))


def test_temporal_attention_sits_in_the_last_encoder_and_first_decoder_block():
    """Paper appendix: temporal attention in the last block of the encoder and the first of the decoder."""
    net = VideoUNet(small_config(temporal_attention=True))
    assert [level.temporal is not None for level in net.down] == [False, False, True]
    assert [level.temporal is not None for level in net.up] == [True, False, False]  # up[0] = first decoder block
    assert net.mid.temporal is None
    assert all(level.temporal is None for level in (*VideoUNet(small_config()).down, *VideoUNet(small_config()).up))


def test_cross_attention_only_at_the_coarse_levels_of_attention_levels():
    from lerobot_robodreamer.video_unet import AttentionBlock

    net = VideoUNet(small_config())  # attention_levels=(False, True, True)
    has = lambda level: any(isinstance(a, AttentionBlock) and a.cross for a in level.attentions)  # noqa: E731
    assert [has(level) for level in net.down] == [False, True, True]
    assert [has(level) for level in net.up] == [True, True, False]
    assert has(net.mid)
