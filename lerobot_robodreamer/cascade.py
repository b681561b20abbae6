"""The super-resolution cascade (paper appendix: 8x64x64 -> 8x128x128 -> 8x256x256, after Imagen).

Stage 0 is the base model (`VideoWorldModel` without extra inputs). A stage k >= 1 is a video diffusion
model of the same kind whose U-Net also takes, on channels, the stage-(k-1) plan upsampled to stage k's
resolution (and sees the current frame at its own, higher resolution). Each stage is trained on its own,
from real data, through the same `lerobot-train` entry (`cascade_stage`, `cascade_resolutions`):

- training: the low-resolution input is the real future frames, downsampled to the previous stage's
  resolution and upsampled back (`low_res_condition`), noise-augmented by the world model;
- inference: the base plan is upsampled (`upsample_plan`) and refined by each stage in turn
  (`refine_plan`), every stage with its own compositional guidance over the same conditions.

Shapes: plans ``(B, C, T, H, W)`` in [-1, 1]; time is never resampled, only H and W.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def _resize_frames(video: Tensor, size: int, antialias: bool) -> Tensor:
    b, c, t, h, w = video.shape
    frames = video.transpose(1, 2).reshape(b * t, c, h, w)
    frames = F.interpolate(frames, size=(size, size), mode="bilinear", antialias=antialias, align_corners=False)
    return frames.reshape(b, t, c, size, size).transpose(1, 2)


def upsample_plan(plan: Tensor, size: int) -> Tensor:
    """A plan ``(B, C, T, h, w)`` -> ``(B, C, T, size, size)``, bilinear per frame, kept in [-1, 1]."""
    if plan.shape[-1] == size and plan.shape[-2] == size:
        return plan
    return _resize_frames(plan, size, antialias=False).clamp(-1, 1)


def low_res_condition(future: Tensor, low_size: int) -> Tensor:
    """Training input of a super-resolution stage: real frames at ``low_size`` (antialiased), upsampled back.

    future: ``(B, C, T, S, S)`` -> ``(B, C, T, S, S)``: what the previous stage can at best deliver.
    """
    return upsample_plan(_resize_frames(future, low_size, antialias=True).clamp(-1, 1), future.shape[-1])


def check_stage_chain(base_size: int, plan_frames: int, frame_stride: int, stages: list) -> None:
    """Raise a ValueError unless stage k's config is stage k of a cascade that starts at `base_size`.

    `stages` are configs with ``cascade_stage``, ``cascade_resolutions``, ``image_size``, ``plan_frames``
    and ``frame_stride`` (RoboDreamerConfig).
    """
    previous = base_size
    for k, cfg in enumerate(stages, start=1):
        if cfg.cascade_stage != k:
            raise ValueError(f"super_resolution_paths[{k - 1}] is a cascade_stage={cfg.cascade_stage} checkpoint; expected stage {k}.")
        if cfg.cascade_resolutions[k - 1] != previous:
            raise ValueError(
                f"Stage {k} was trained on inputs upsampled from {cfg.cascade_resolutions[k - 1]}x{cfg.cascade_resolutions[k - 1]}, "
                f"but the stage before it plans at {previous}x{previous}."
            )
        if (cfg.plan_frames, cfg.frame_stride) != (plan_frames, frame_stride):
            raise ValueError(
                f"Stage {k} plans {cfg.plan_frames} frames every {cfg.frame_stride} steps; the base plans "
                f"{plan_frames} every {frame_stride}: all stages of a cascade must agree."
            )
        previous = cfg.image_size


@torch.no_grad()
def refine_plan(world_model, plan: Tensor, first_frame: Tensor, instructions: list[str], components: list[list[str]],
                num_inference_steps: int, guidance_scale: float, **sample_kwargs) -> Tensor:
    """One super-resolution stage at inference: upsample `plan` to the size of `first_frame` and denoise.

    first_frame: ``(B, C, S, S)`` the current frame at this stage's resolution; returns ``(B, C, T, S, S)``.
    """
    up = upsample_plan(plan, first_frame.shape[-1])
    return world_model.sample(first_frame, instructions, components, plan.shape[2], num_inference_steps, guidance_scale,
                              low_res=up, **sample_kwargs)
