import pytest
import torch

from lerobot_robodreamer.perceiver import PerceiverResampler


def test_output_shape_is_fixed_whatever_the_input_length():
    torch.manual_seed(0)
    resampler = PerceiverResampler(dim=16, num_latents=5, num_layers=2, heads=4)
    for length in (1, 3, 40):
        out, mask = resampler(torch.randn(2, length, 16), torch.ones(2, length, dtype=torch.bool))
        assert out.shape == (2, 5, 16)
        assert mask.shape == (2, 5) and mask.all()


def test_masked_tokens_do_not_change_the_output():
    torch.manual_seed(0)
    resampler = PerceiverResampler(dim=16, num_latents=4, num_layers=2, heads=4)
    tokens = torch.randn(2, 6, 16)
    mask = torch.ones(2, 6, dtype=torch.bool)
    mask[0, 4:] = False
    base, _ = resampler(tokens, mask)
    changed = tokens.clone()
    changed[0, 4:] = 1e3  # padding of row 0
    out, _ = resampler(changed, mask)
    torch.testing.assert_close(out, base)
    # the same row without its padding gives the same latents
    alone, _ = resampler(tokens[:1, :4], mask[:1, :4])
    torch.testing.assert_close(alone, base[:1], atol=1e-5, rtol=1e-4)
    # a real token does matter
    changed[0, 0] = torch.randn(16)  # (a constant shift would vanish in the LayerNorm)
    assert not torch.allclose(resampler(changed, mask)[0][0], base[0])


def test_a_fully_masked_row_stays_finite_and_gradients_reach_the_latents():
    resampler = PerceiverResampler(dim=8, num_latents=3, num_layers=1, heads=2)
    out, _ = resampler(torch.randn(1, 4, 8), torch.zeros(1, 4, dtype=torch.bool))
    assert torch.isfinite(out).all()  # the latents themselves are always attendable
    out.sum().backward()
    assert resampler.latents.grad is not None and resampler.latents.grad.abs().sum() > 0


def test_bad_arguments_are_reported():
    with pytest.raises(ValueError, match="divisible"):
        PerceiverResampler(dim=10, heads=4)
    with pytest.raises(ValueError, match="num_latents"):
        PerceiverResampler(dim=8, num_latents=0, heads=2)
    with pytest.raises(ValueError, match=r"tokens \(B, L, D\)"):
        PerceiverResampler(dim=8, heads=2)(torch.randn(4, 8), torch.ones(4, dtype=torch.bool))
