"""Diffusion schedule, training target and loss weighting, and the DDIM video sampler.

The schedule and the DDIM update come from diffusers' `DDIMScheduler` (cosine "squaredcos_cap_v2"
betas, v-prediction, x0 clipping). This module adds what is RoboDreamer-specific: the min-SNR
weighting of the v-loss, and the `VideoSampler`, a small object separate from the network that runs
the denoising loop with compositional guidance (all N+1 predictions of a step in one forward pass).

Symbols: x0 = clean plan, eps = noise, t = diffusion step, alpha_bar_t = cumulative signal fraction,
v = sqrt(alpha_bar_t) * eps - sqrt(1 - alpha_bar_t) * x0, SNR_t = alpha_bar_t / (1 - alpha_bar_t).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from diffusers import DDIMScheduler
from torch import Tensor

from lerobot_robodreamer.guidance import compose_predictions

# denoise(noisy (M,C,T,H,W), t (M,), first_frame (M,C,H,W), tokens (M,L,D), mask (M,L), *context) -> prediction (M,C,T,H,W)
Denoiser = Callable[..., Tensor]


def make_scheduler(num_train_timesteps: int, prediction_type: str = "v_prediction", clip_sample: bool = True) -> DDIMScheduler:
    return DDIMScheduler(
        num_train_timesteps=num_train_timesteps,
        beta_schedule="squaredcos_cap_v2",  # the cosine schedule (Nichol & Dhariwal 2021)
        prediction_type=prediction_type,
        clip_sample=clip_sample,
        clip_sample_range=1.0,
        set_alpha_to_one=True,
        # "trailing" makes a short DDIM run start at t = T-1, the only step trained on pure noise.
        timestep_spacing="trailing",
    )


def training_target(scheduler: DDIMScheduler, x0: Tensor, noise: Tensor, timesteps: Tensor) -> Tensor:
    """What the network regresses: v (or eps / x0, following the scheduler's prediction type)."""
    kind = scheduler.config.prediction_type
    if kind == "v_prediction":
        return scheduler.get_velocity(x0, noise, timesteps)
    if kind == "epsilon":
        return noise
    if kind == "sample":
        return x0
    raise ValueError(f"Unsupported prediction_type {kind!r}.")


def min_snr_weight(scheduler: DDIMScheduler, timesteps: Tensor, gamma: float) -> Tensor:
    """Per-sample loss weight of Min-SNR-gamma (Hang et al. 2023), written for the regressed target.

    For eps-prediction the weight is min(SNR, gamma) / SNR; for v-prediction min(SNR, gamma) / (SNR + 1);
    for x0-prediction min(SNR, gamma). ``gamma <= 0`` disables it (all ones).
    """
    if gamma <= 0:
        return torch.ones_like(timesteps, dtype=torch.float32)
    alpha_bar = scheduler.alphas_cumprod.to(timesteps.device)[timesteps].float()
    snr = alpha_bar / (1 - alpha_bar)
    clipped = snr.clamp(max=gamma)
    kind = scheduler.config.prediction_type
    if kind == "v_prediction":
        return clipped / (snr + 1)
    if kind == "epsilon":
        return clipped / snr
    return clipped


class VideoSampler:
    """DDIM sampling of a plan with compositional guidance, separate from the network.

    ``denoise(x (M, C, T, H, W), t (M,), first_frame (M, C, H, W), tokens (M, L, D), mask (M, L), *context)`` is
    the network (a `VideoUNet`). Conditions come as ``(B, S, L, D)`` laid out per sample as
    [null, l_1, ..., l_N, m_1, ..., m_K] (language components, then goal-image / goal-sketch components, eq. 6);
    the loop reads like Algorithm 2 of the paper. ``context`` holds further per-sample inputs ``(B, ...)``
    (a super-resolution stage's low-resolution plan and its noise level), repeated for every slot.
    """

    def __init__(self, scheduler: DDIMScheduler, num_inference_steps: int, guidance_scale: float, eta: float = 0.0):
        self.scheduler = scheduler
        self.num_inference_steps = num_inference_steps
        self.guidance_scale = guidance_scale
        self.eta = eta

    def guided_prediction(self, denoise: Denoiser, x: Tensor, t: Tensor, first_frame: Tensor, cond_tokens: Tensor,
                          cond_token_mask: Tensor, component_mask: Tensor, context: tuple[Tensor, ...] = (),
                          batched: bool = True, component_weights: Tensor | None = None,
                          slot_inputs: dict[str, Tensor] | None = None) -> Tensor:
        """One step's guided prediction: the S predictions of x at t, composed by `compose_predictions`.

        x: ``(B, C, T, H, W)``; t: a scalar step; other shapes as in `sample`. Returns ``(B, C, T, H, W)``.
        """
        b, slots = cond_tokens.shape[:2]
        slot_inputs = slot_inputs or {}
        if batched:  # ONE forward pass over all B * S (sample, condition) pairs
            rep = lambda v: v[:, None].expand(b, slots, *v.shape[1:]).reshape(b * slots, *v.shape[1:])  # noqa: E731
            flat = {k: v.reshape(b * slots, *v.shape[2:]) for k, v in slot_inputs.items()}
            pred = denoise(rep(x), t.expand(b * slots), rep(first_frame), cond_tokens.reshape(b * slots, *cond_tokens.shape[2:]),
                           cond_token_mask.reshape(b * slots, -1), *(rep(c) for c in context), **flat)
            pred = pred.view(b, slots, *x.shape[1:])
        else:
            t_b = t.expand(b)
            pred = torch.stack(
                [denoise(x, t_b, first_frame, cond_tokens[:, k], cond_token_mask[:, k], *context,
                         **{name: v[:, k] for name, v in slot_inputs.items()}) for k in range(slots)], dim=1
            )
        return compose_predictions(pred[:, 0], pred[:, 1:], self.guidance_scale, component_mask, component_weights)

    @torch.no_grad()
    def sample(
        self,
        denoise: Denoiser,
        first_frame: Tensor,
        cond_tokens: Tensor,
        cond_token_mask: Tensor,
        component_mask: Tensor,
        shape: tuple[int, ...],
        generator: torch.Generator | None = None,
        noise: Tensor | None = None,
        batched: bool = True,
        context: tuple[Tensor, ...] = (),
        component_weights: Tensor | None = None,
        slot_inputs: dict[str, Tensor] | None = None,
    ) -> Tensor:
        """Return the sampled x0 of ``shape = (B, C, T, H, W)``.

        Args:
            first_frame: ``(B, C, H, W)`` the current camera frame.
            cond_tokens, cond_token_mask: ``(B, S, L, D)`` and ``(B, S, L)``; slot 0 is the null condition.
            component_mask: ``(B, S - 1)`` True for real components; padded slots are computed but get no weight.
            generator / noise: pin the randomness (initial noise, and DDIM noise when eta > 0).
            batched: evaluate the S predictions of a step in ONE forward pass (default), or one pass
                per condition (the reference code's loop; kept to measure and to test the equivalence).
            context: further per-sample network inputs ``(B, ...)``, passed after the mask.
            component_weights: ``(B, S - 1)``; default 1 / (N + K) over the real components (eq. 6).
            slot_inputs: network keyword inputs that differ per condition slot, ``{name: (B, S, ...)}`` (the
                goal channels: a goal slot's image, zeros elsewhere).
        """
        device = cond_tokens.device
        x = noise.to(device) if noise is not None else torch.randn(shape, generator=generator, device=device)
        self.scheduler.set_timesteps(self.num_inference_steps, device=device)
        for t in self.scheduler.timesteps:
            guided = self.guided_prediction(denoise, x, t, first_frame, cond_tokens, cond_token_mask, component_mask,
                                            context, batched, component_weights, slot_inputs)
            x = self.scheduler.step(guided, t, x, eta=self.eta, generator=generator).prev_sample
        return x
