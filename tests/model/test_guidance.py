import pytest
import torch

from lerobot_robodreamer.guidance import compose_predictions


def test_unit_guidance_is_the_mean_of_component_scores():
    uncond = torch.tensor([[0.0, 0.0]])
    comps = torch.tensor([[[1.0, 2.0], [3.0, -2.0]]])  # (B=1, N=2, 2)
    out = compose_predictions(uncond, comps, guidance_scale=1.0)
    assert torch.allclose(out, torch.tensor([[2.0, 0.0]]))


def test_guidance_formula_on_known_values():
    uncond = torch.tensor([[1.0]])
    comps = torch.tensor([[[3.0], [5.0], [-1.0]]])
    # eps_u + w * mean_i(eps_i - eps_u) = 1 + 5 * mean(2, 4, -2) = 1 + 5 * 4/3
    out = compose_predictions(uncond, comps, guidance_scale=5.0)
    assert out.item() == pytest.approx(1 + 5 * 4 / 3)


def test_padded_components_get_no_weight():
    uncond = torch.zeros(2, 1)
    comps = torch.tensor([[[2.0], [100.0]], [[2.0], [4.0]]])
    mask = torch.tensor([[True, False], [True, True]])
    out = compose_predictions(uncond, comps, guidance_scale=1.0, component_mask=mask)
    assert out[:, 0].tolist() == [2.0, 3.0]


def test_explicit_weights_follow_eq6_one_over_n_plus_k():
    # Two language components and one goal image: each weighted 1 / (N + K) = 1/3.
    uncond = torch.zeros(1, 1)
    comps = torch.tensor([[[3.0], [6.0], [9.0]]])
    weights = torch.full((1, 3), 1 / 3)
    out = compose_predictions(uncond, comps, guidance_scale=2.0, component_weights=weights)
    assert out.item() == pytest.approx(2.0 * (3 + 6 + 9) / 3)


def test_scale_zero_is_unconditional():
    uncond = torch.randn(3, 4, 5)
    comps = torch.randn(3, 2, 4, 5)
    assert torch.equal(compose_predictions(uncond, comps, guidance_scale=0.0), uncond)
