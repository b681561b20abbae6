"""The planner: imagine a video plan with the world model, then read actions off it with inverse dynamics.

Training uses real data for both parts (the video model regresses the future frames of the dataset; the
inverse-dynamics model regresses the actions between real consecutive frames), as in the paper.
At inference the inverse dynamics reads the imagined frames; the robot state of the first pair is the
real current state and, for later pairs, the current state again (the imagined future has no state).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel
from lerobot_robodreamer.world_model import VideoWorldModel


def prepare_frames(images: Tensor, size: int) -> Tensor:
    """Camera images in [0, 1], ``(..., C, H, W)`` -> ``(..., C, size, size)`` in [-1, 1].

    The one image transform of the model, used in training and at inference alike.
    """
    lead = images.shape[:-3]
    flat = images.reshape(-1, *images.shape[-3:]).float()
    if flat.shape[-2:] != (size, size):
        flat = F.interpolate(flat, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    return (flat.clamp(0, 1) * 2 - 1).reshape(*lead, flat.shape[1], size, size)


class RoboDreamerPlanner(nn.Module):
    def __init__(self, world_model: VideoWorldModel, inverse_dynamics: InverseDynamicsModel, frame_stride: int):
        super().__init__()
        self.world_model = world_model
        self.inverse_dynamics = inverse_dynamics
        self.frame_stride = frame_stride

    def inverse_dynamics_loss(self, frames: Tensor, states: Tensor, actions: Tensor, action_is_pad: Tensor | None,
                              plan_noise: float = 0.0) -> Tensor:
        """frames (B, K+1, C, H, W) in [-1, 1], states (B, K+1, S), actions (B, K*stride, A) -> masked MSE.

        `plan_noise`: Gaussian noise of that std on the future frames 1..K (what a world model imagines at
        inference; frame 0 is the real observation), clamped to [-1, 1]."""
        if plan_noise > 0:
            future = (frames[:, 1:] + plan_noise * torch.randn_like(frames[:, 1:])).clamp(-1, 1)
            frames = torch.cat([frames[:, :1], future], dim=1)
        b, k1 = frames.shape[:2]
        pairs = k1 - 1
        frame_a = frames[:, :-1].reshape(b * pairs, *frames.shape[2:])
        frame_b = frames[:, 1:].reshape(b * pairs, *frames.shape[2:])
        pred = self.inverse_dynamics(frame_a, frame_b, states[:, :-1].reshape(b * pairs, -1))  # (B*K, stride, A)
        target = actions.reshape(b * pairs, self.frame_stride, -1)
        err = (pred - target).pow(2).mean(-1)  # (B*K, stride)
        if action_is_pad is None:
            return err.mean()
        valid = (~action_is_pad).reshape(b * pairs, self.frame_stride).to(err.dtype)
        return (err * valid).sum() / valid.sum().clamp(min=1.0)

    @torch.no_grad()
    def actions_from_plan(self, frame: Tensor, video: Tensor, state: Tensor, num_actions: int) -> Tensor:
        """frame (B, C, H, W), plan video (B, C, T, H, W) in [-1, 1], state (B, S) -> actions (B, num_actions, A)."""
        pairs = math.ceil(num_actions / self.frame_stride)
        frames = torch.cat([frame[:, :, None], video], dim=2)  # (B, C, T+1, H, W)
        actions = [self.inverse_dynamics(frames[:, :, k], frames[:, :, k + 1], state) for k in range(pairs)]
        return torch.cat(actions, dim=1)[:, :num_actions]

    @torch.no_grad()
    def plan(self, frame: Tensor, state: Tensor, instructions: list[str], components: list[list[str]],
             num_actions: int, num_frames: int, num_inference_steps: int, guidance_scale: float,
             generator: torch.Generator | None = None, noise: Tensor | None = None, use_ema: bool = True,
             batched: bool = True, **condition_kwargs) -> tuple[Tensor, Tensor]:
        """frame (B, C, H, W) in [-1, 1], state (B, S) -> actions (B, num_actions, A), plan (B, C, T, H, W).

        condition_kwargs: ``goals`` / ``use_language`` of `VideoWorldModel.sample` (multimodal components).
        """
        video = self.world_model.sample(frame, instructions, components, num_frames, num_inference_steps,
                                        guidance_scale, generator=generator, noise=noise, use_ema=use_ema,
                                        batched=batched, **condition_kwargs)
        return self.actions_from_plan(frame, video, state, num_actions), video
