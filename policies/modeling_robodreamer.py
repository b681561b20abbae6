"""RoboDreamer as a LeRobot policy: plan by imagining a short video, act by inverse dynamics, re-plan.

`RoboDreamerPolicy` owns the LeRobot contract (batch keys, shapes, the action queue, EMA updates, the
imagined-video hook of `lerobot-eval`); the maths lives in `lerobot_robodreamer` (world model, U-Net,
sampler, guidance, inverse dynamics, planner).

Batch contract (after the pre-processor):
- training: ``<camera>: (B, K+1, C, H, W)`` in [0, 1] at offsets ``0, s, 2s, ..., K*s`` (s = frame_stride,
  K = plan_frames); ``observation.state: (B, K+1, S)``; ``action: (B, K*s, A)`` with ``action_is_pad``;
  ``task: list[str]``; ``robodreamer_components: list[list[str]]``.
- inference: ``<camera>: (B, C, H, W)``, ``observation.state: (B, S)``, ``task``, components.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel
from lerobot_robodreamer.language import parse_instruction
from lerobot_robodreamer.planner import RoboDreamerPlanner, prepare_frames
from lerobot_robodreamer.text_encoding import make_text_encoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel

from .configuration_robodreamer import RoboDreamerConfig
from .processor_robodreamer import COMPONENTS_KEY

PREDICTED_VIDEO_MIN_SIZE = 128  # imagined plans are upscaled (nearest) to at least this for viewing


class RoboDreamerPolicy(PreTrainedPolicy):
    config_class = RoboDreamerConfig
    name = "robodreamer"

    def __init__(self, config: RoboDreamerConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.planner = build_planner(config)
        self.last_predicted_latents: Tensor | None = None
        self.reset()

    # ---- LeRobot contract -------------------------------------------------------------------------------
    def get_optim_params(self) -> list[torch.nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        """Clear the action queue: the next select_action plans anew."""
        self._action_queue: deque[Tensor] = deque()

    def update(self) -> None:
        """Called by lerobot-train after every optimizer step: keep the EMA weights used for sampling."""
        self.planner.world_model.update_ema()

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        cfg = self.config
        key = cfg.camera_key
        images = self._require(batch, key)
        expected_t = cfg.plan_frames + 1
        if images.dim() != 5 or images.shape[1] != expected_t:
            raise ValueError(
                f"{key} must be (B, {expected_t}, C, H, W) in training (the current frame and {cfg.plan_frames} "
                f"future frames every {cfg.frame_stride} steps). Got {tuple(images.shape)}."
            )
        self._check_image_shape(key, images.shape[-3:])
        frames = prepare_frames(images, cfg.image_size)  # (B, K+1, C, S, S) in [-1, 1]
        first, future = frames[:, 0], frames[:, 1:].transpose(1, 2)  # (B, C, S, S), (B, C, K, S, S)
        tasks, components = self._tasks_and_components(batch, images.shape[0])
        diffusion_loss, info = self.planner.world_model.loss(future, first, tasks, components)

        states = self._require(batch, OBS_STATE)
        actions = self._require(batch, ACTION)
        idm_loss = self.planner.inverse_dynamics_loss(frames, states, actions, batch.get(f"{ACTION}_is_pad"))
        loss = diffusion_loss + cfg.idm_loss_weight * idm_loss
        info["idm_loss"] = idm_loss.item()
        return loss, info

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None,
                             generator: torch.Generator | None = None) -> Tensor:
        """Plan from the current observation: (B, replan_every, A) normalised actions."""
        cfg = self.config
        key = cfg.camera_key
        image = self._require(batch, key)
        if image.dim() == 5:  # (B, 1, C, H, W) from a one-step observation history
            image = image[:, -1]
        if image.dim() != 4:
            raise ValueError(f"{key} must be (B, C, H, W) at inference. Got {tuple(image.shape)}.")
        self._check_image_shape(key, image.shape[-3:])
        state = self._require(batch, OBS_STATE)
        state = state[:, -1] if state.dim() == 3 else state
        if not torch.isfinite(state).all():
            raise ValueError(f"{OBS_STATE} has non-finite values (NaN or inf): {state.tolist()}")
        tasks, components = self._tasks_and_components(batch, image.shape[0])
        actions, video = self.planner.plan(
            prepare_frames(image, cfg.image_size), state, tasks, components,
            num_actions=cfg.replan_every, num_frames=cfg.plan_frames,
            num_inference_steps=cfg.num_inference_steps, guidance_scale=cfg.guidance_scale,
            generator=generator, noise=noise, use_ema=cfg.sample_with_ema, batched=cfg.batched_guidance,
        )
        if cfg.save_predicted_video:
            self.last_predicted_latents = video  # (B, C, T, H, W); lerobot-eval concatenates on dim 2
        return actions

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None,
                      generator: torch.Generator | None = None) -> Tensor:
        """One action per environment, (B, A); plans again every `replan_every` steps (closed loop)."""
        self.eval()
        if not self._action_queue:
            chunk = self.predict_action_chunk(batch, noise=noise, generator=generator)
            self._action_queue.extend(chunk.transpose(0, 1))
        return self._action_queue.popleft()

    def decode_predicted_latents(self, plans: Tensor) -> np.ndarray:
        """Imagined plans (B, C, T, H, W) in [-1, 1] -> the first environment's video (T, H', W', 3) uint8."""
        video = plans[0].transpose(0, 1).float()  # (T, C, H, W)
        scale = max(1, PREDICTED_VIDEO_MIN_SIZE // video.shape[-1])
        if scale > 1:
            video = F.interpolate(video, scale_factor=scale, mode="nearest")
        video = ((video.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8)
        return video.permute(0, 2, 3, 1).cpu().numpy()

    # ---- input checks -----------------------------------------------------------------------------------
    @staticmethod
    def _require(batch: dict, key: str) -> Tensor:
        if key not in batch:
            raise KeyError(f"RoboDreamer expects {key!r} in the batch; it has {sorted(k for k in batch if isinstance(k, str))}.")
        return batch[key]

    def _check_image_shape(self, key: str, chw: torch.Size) -> None:
        expected = tuple(self.config.image_features[key].shape)
        if tuple(chw) != expected:
            raise ValueError(f"{key} has frames of shape {tuple(chw)}; this policy was configured for {expected} (C, H, W).")

    def _tasks_and_components(self, batch: dict, batch_size: int) -> tuple[list[str], list[list[str]]]:
        tasks = batch.get("task")
        if tasks is None:
            raise KeyError("RoboDreamer expects 'task' (the instruction, list[str]) in the batch.")
        tasks = [tasks] if isinstance(tasks, str) else list(tasks)
        if len(tasks) != batch_size:
            raise ValueError(f"'task' has {len(tasks)} entries for a batch of {batch_size}.")
        for i, t in enumerate(tasks):
            if not isinstance(t, str) or not t.strip():
                raise ValueError(f"task[{i}] is empty: RoboDreamer needs a non-empty instruction per sample. Got {t!r}.")
        components = batch.get(COMPONENTS_KEY)
        if components is None:  # called without the pre-processor: parse here, same parser
            components = [parse_instruction(t) for t in tasks]
        return tasks, [list(c) for c in components]


def build_planner(config: RoboDreamerConfig) -> RoboDreamerPlanner:
    """All the networks of a RoboDreamer policy, from its config."""
    unet_config = VideoUNetConfig(
        in_channels=3,
        channels=tuple(config.unet_channels),
        attention_levels=tuple(config.attention_levels),
        res_blocks_per_level=config.res_blocks_per_level,
        cond_dim=config.cond_dim,
        attention_heads=config.attention_heads,
        temporal_attention=config.temporal_attention,
        norm_groups=config.norm_groups,
    )
    text_encoder = make_text_encoder(
        config.text_encoder, config.cond_dim, config.text_encoder_path, config.text_vocab_size, config.text_max_tokens
    )
    world_model = VideoWorldModel(
        unet_config,
        text_encoder,
        num_train_timesteps=config.num_train_timesteps,
        prediction_type=config.prediction_type,
        min_snr_gamma=config.min_snr_gamma,
        composition=config.composition,
        whole_instruction_prob=config.whole_instruction_prob,
        condition_dropout_prob=config.condition_dropout_prob,
        diffuse_residual=config.diffuse_residual,
        ema_decay=config.ema_decay,
    )
    inverse_dynamics = InverseDynamicsModel(
        state_dim=config.robot_state_feature.shape[0],
        action_dim=config.action_feature.shape[0],
        actions_per_pair=config.frame_stride,
        hidden_dim=config.idm_hidden_dim,
        pretrained_path=config.idm_pretrained_path,
    )
    return RoboDreamerPlanner(world_model, inverse_dynamics, config.frame_stride)
