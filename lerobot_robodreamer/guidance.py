"""Compositional classifier-free guidance (RoboDreamer, eq. 1 and Algorithm 2).

The product of experts ``p(tau | L) ~ prod_i p(tau | l_i)^(1/N)`` has, as its score, the average of the
component scores. With classifier-free guidance against the unconditional score this gives

    eps = eps_uncond + w * sum_i weight_i * (eps_i - eps_uncond),    weight_i = 1/N by default

The reference code applies the same formula to v-predictions, which is equivalent for a fixed x_t and t
because v is an affine function of eps there. Goal images and sketches are extra components with the
weight 1/(N+K) of eq. 6: pass them as more rows of `component_predictions`.
"""

from __future__ import annotations

import torch
from torch import Tensor


def compose_predictions(
    uncond_prediction: Tensor,
    component_predictions: Tensor,
    guidance_scale: float,
    component_mask: Tensor | None = None,
    component_weights: Tensor | None = None,
) -> Tensor:
    """Combine per-component predictions into one guided prediction.

    Args:
        uncond_prediction: ``(B, *S)``, the prediction under the null condition.
        component_predictions: ``(B, N, *S)``, one prediction per component (padded to N).
        guidance_scale: w. ``w = 1`` samples the plain product of experts; ``w > 1`` sharpens it.
        component_mask: ``(B, N)`` bool, True for real components (rows of a batch may have fewer).
        component_weights: ``(B, N)``, defaults to ``1 / N_b`` over the real components of row b.

    Returns:
        ``(B, *S)`` guided prediction.
    """
    b, n = component_predictions.shape[:2]
    if component_mask is None:
        component_mask = torch.ones(b, n, dtype=torch.bool, device=component_predictions.device)
    if component_weights is None:
        counts = component_mask.sum(dim=1, keepdim=True).clamp(min=1)
        component_weights = component_mask / counts
    else:
        component_weights = component_weights * component_mask
    extra = (1,) * (component_predictions.dim() - 2)
    deltas = component_predictions - uncond_prediction[:, None]
    return uncond_prediction + guidance_scale * (component_weights.view(b, n, *extra).to(deltas.dtype) * deltas).sum(1)
