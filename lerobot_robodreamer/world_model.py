"""The compositional video world model: text conditions + video U-Net + diffusion, for training and sampling.

`VideoWorldModel` owns the maths of RoboDreamer's video part:

- `loss`: the hybrid objective (eq. 4): per sample, a random non-empty subset S' of its parsed components
  (or, with `whole_instruction_prob`, the whole sentence; or, with `condition_dropout_prob`, the learned
  null condition), the network run once per chosen condition (all of them in one flat batch),
  predictions averaged per sample, then the min-SNR-weighted regression loss.
- `sample`: DDIM with compositional classifier-free guidance (eq. 1, Algorithm 2) from the EMA weights,
  the N+1 predictions of a step in one forward pass.

`composition="monolithic"` is the baseline of the paper: the whole instruction is the single condition
in training and sampling, same network and budget.

Plans are videos ``(B, C, T, H, W)`` in [-1, 1] of the T frames after the current one. With
`diffuse_residual`, the network diffuses ``(future - current) / 2`` instead of the frames themselves.
"""

from __future__ import annotations

import random

import torch
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_robodreamer.diffusion import VideoSampler, make_scheduler, min_snr_weight, training_target
from lerobot_robodreamer.ema import ExponentialMovingAverage
from lerobot_robodreamer.video_unet import VideoUNet, VideoUNetConfig

COMPOSITIONS = ("compositional", "monolithic")


class ConditionalDenoiser(nn.Module):
    """The trainable parts: the U-Net, the text encoder and the learned null condition (one token)."""

    def __init__(self, unet: VideoUNet, text_encoder: nn.Module, cond_dim: int):
        super().__init__()
        self.unet = unet
        self.text_encoder = text_encoder
        self.null_token = nn.Parameter(torch.randn(1, cond_dim) * 0.02)


class VideoWorldModel(nn.Module):
    def __init__(
        self,
        unet_config: VideoUNetConfig,
        text_encoder: nn.Module,
        num_train_timesteps: int = 200,
        prediction_type: str = "v_prediction",
        min_snr_gamma: float = 5.0,
        composition: str = "compositional",
        whole_instruction_prob: float = 0.2,
        condition_dropout_prob: float = 0.1,
        diffuse_residual: bool = True,
        ema_decay: float = 0.995,
    ):
        super().__init__()
        if composition not in COMPOSITIONS:
            raise ValueError(f"composition must be one of {COMPOSITIONS}: got {composition!r}.")
        self.composition = composition
        self.whole_instruction_prob = whole_instruction_prob
        self.condition_dropout_prob = condition_dropout_prob
        self.min_snr_gamma = min_snr_gamma
        self.diffuse_residual = diffuse_residual
        self.scheduler = make_scheduler(num_train_timesteps, prediction_type)
        self.denoiser = ConditionalDenoiser(VideoUNet(unet_config), text_encoder, unet_config.cond_dim)
        self.ema = ExponentialMovingAverage(self.denoiser, ema_decay)

    # ---- conditions -------------------------------------------------------------------------------------
    def conditions_for(self, instruction: str, components: list[str]) -> list[str]:
        """The conditions composed at sampling time for one sample: its components, or the sentence."""
        if self.composition == "monolithic" or not components:
            return [instruction]
        return list(components)

    def encode_conditions(self, condition_lists: list[list[str | None]], use_ema: bool = False) -> tuple[Tensor, Tensor]:
        """Strings (``None`` = null condition) -> tokens ``(B, S, L, D)`` and their mask ``(B, S, L)``.

        Rows are padded to the longest list with null slots (mask them out with the component mask).
        Every distinct string is encoded once per call.
        """
        distinct = list(dict.fromkeys(s for row in condition_lists for s in row if s is not None))
        null = self.ema.shadow("null_token") if use_ema else self.denoiser.null_token  # (1, D)
        if distinct:
            if use_ema:
                enc = self.denoiser.text_encoder
                text_tokens, text_mask = functional_call(enc, self.ema.averaged("text_encoder."), (distinct,), strict=False)
            else:
                text_tokens, text_mask = self.denoiser.text_encoder(distinct)  # (U, L, D), (U, L)
        else:
            text_tokens = null.new_zeros(0, 1, null.shape[-1])
            text_mask = torch.zeros(0, 1, dtype=torch.bool, device=null.device)
        length = max(text_tokens.shape[1], 1)
        null_tokens = null.new_zeros(1, length, null.shape[-1])
        null_tokens[:, 0] = null
        null_mask = torch.zeros(1, length, dtype=torch.bool, device=null.device)
        null_mask[:, 0] = True
        table = torch.cat([null_tokens, text_tokens], dim=0)  # row 0 = null
        table_mask = torch.cat([null_mask, text_mask], dim=0)
        index = {s: i + 1 for i, s in enumerate(distinct)}
        slots = max(len(row) for row in condition_lists)
        ids = torch.zeros(len(condition_lists), slots, dtype=torch.long, device=null.device)
        for b, row in enumerate(condition_lists):
            for j, s in enumerate(row):
                ids[b, j] = 0 if s is None else index[s]
        return table[ids], table_mask[ids]

    # ---- training ---------------------------------------------------------------------------------------
    def to_target(self, future: Tensor, first_frame: Tensor) -> Tensor:
        return (future - first_frame[:, :, None]) / 2 if self.diffuse_residual else future

    def from_target(self, x0: Tensor, first_frame: Tensor) -> Tensor:
        return (first_frame[:, :, None] + 2 * x0).clamp(-1, 1) if self.diffuse_residual else x0.clamp(-1, 1)

    def sample_training_conditions(self, instruction: str, components: list[str], rng: random.Random) -> list[str | None]:
        """The hybrid objective's choice of conditions for one training sample."""
        if rng.random() < self.condition_dropout_prob:
            return [None]
        if self.composition == "monolithic" or not components or rng.random() < self.whole_instruction_prob:
            return [instruction]
        size = rng.randint(1, len(components))
        return rng.sample(components, size)

    def loss(self, future: Tensor, first_frame: Tensor, instructions: list[str], components: list[list[str]],
             generator: torch.Generator | None = None, rng: random.Random | None = None) -> tuple[Tensor, dict]:
        """Hybrid denoising loss. future: (B, C, T, H, W), first_frame: (B, C, H, W), both in [-1, 1]."""
        rng = rng or random.Random(int(torch.randint(0, 2**31 - 1, (1,), generator=generator)))
        b, device = future.shape[0], future.device
        x0 = self.to_target(future, first_frame)
        noise = torch.randn(x0.shape, generator=generator, device=device)
        t = torch.randint(0, self.scheduler.config.num_train_timesteps, (b,), generator=generator, device=device)
        noisy = self.scheduler.add_noise(x0, noise, t)

        chosen = [self.sample_training_conditions(i, c, rng) for i, c in zip(instructions, components)]
        owner = torch.tensor([k for k, row in enumerate(chosen) for _ in row], device=device)  # (M,)
        tokens, mask = self.encode_conditions([[s] for row in chosen for s in row])  # (M, 1, L, D)
        pred = self.denoiser.unet(noisy[owner], t[owner], first_frame[owner], tokens[:, 0], mask[:, 0])
        # Average the predictions of each sample's chosen conditions (eq. 4).
        summed = torch.zeros_like(x0).index_add_(0, owner, pred)
        counts = torch.bincount(owner, minlength=b).to(pred.dtype).view(b, *([1] * (pred.dim() - 1)))
        averaged = summed / counts

        target = training_target(self.scheduler, x0, noise, t)
        per_sample = (averaged - target).pow(2).flatten(1).mean(1)
        weight = min_snr_weight(self.scheduler, t, self.min_snr_gamma)
        loss = (weight * per_sample).mean()
        return loss, {"diffusion_loss": loss.item(), "conditions_per_sample": owner.numel() / b}

    # ---- sampling ---------------------------------------------------------------------------------------
    def _ema_unet(self, *args: Tensor) -> Tensor:
        return functional_call(self.denoiser.unet, self.ema.averaged("unet."), args, strict=False)

    @torch.no_grad()
    def sample(self, first_frame: Tensor, instructions: list[str], components: list[list[str]], num_frames: int,
               num_inference_steps: int, guidance_scale: float, generator: torch.Generator | None = None,
               noise: Tensor | None = None, use_ema: bool = True, batched: bool = True) -> Tensor:
        """Imagine the next `num_frames` frames. first_frame: (B, C, H, W) in [-1, 1] -> (B, C, T, H, W)."""
        conditions = [[None, *self.conditions_for(i, c)] for i, c in zip(instructions, components)]
        tokens, token_mask = self.encode_conditions(conditions, use_ema=use_ema)  # (B, N+1, L, D)
        n = tokens.shape[1] - 1
        component_mask = torch.zeros(len(conditions), n, dtype=torch.bool, device=first_frame.device)
        for b, row in enumerate(conditions):
            component_mask[b, : len(row) - 1] = True
        c, h, w = first_frame.shape[1:]
        sampler = VideoSampler(self.scheduler, num_inference_steps, guidance_scale)
        x0 = sampler.sample(
            self._ema_unet if use_ema else self.denoiser.unet,
            first_frame, tokens, token_mask, component_mask,
            shape=(first_frame.shape[0], c, num_frames, h, w), generator=generator, noise=noise, batched=batched,
        )
        return self.from_target(x0, first_frame)

    @torch.no_grad()
    def update_ema(self) -> None:
        self.ema.update(self.denoiser)
