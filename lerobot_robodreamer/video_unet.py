"""The video diffusion U-Net (pixel space), after AVDC / RoboDreamer's reference code.

Shapes: videos are ``(B, C, T, H, W)``. The network predicts, for the ``T`` noisy future frames, the
diffusion target (v) given the diffusion time, the current camera frame (concatenated on channels to
every noisy frame) and condition tokens ``(B, L, D)`` with their mask ``(B, L)``.

Design (each choice is a config field of `VideoUNetConfig`):
- "Pseudo-3-D" convolutions: a 2-D conv per frame, then a 1-D conv over time initialised to the
  identity, so an untrained temporal path starts as a per-frame image model. Time is never downsampled.
- Spatial self-attention and cross-attention to the condition tokens only at the coarse levels
  (attention is quadratic in pixels; at 32x32 a full-resolution attention would dominate the CPU cost).
- Optional temporal self-attention (paper appendix: in the last encoder and first decoder blocks).
- The pooled condition vector is added to the time embedding, which modulates every ResBlock (FiLM).
- Optional goal channels (``goal_channels``): a goal image (or sketch) concatenated to every noisy frame,
  spatially aligned like the current frame, for the pass of a goal condition; zeros for every other
  condition, so a goal stays one component of the composition. (The paper feeds goals as tokens only.)
- Optional grounding channels (``grounding_channels``, not in the paper): a condition's grounding map
  (`grounding.GroundingMap`, where its words point in the current frame), on the input the same way.
- Optional state channels (``state_channels``, not in the paper): the robot state of every plan frame, diffused
  with the frames as constant maps on S more channels of the noisy video and of the current frame (which then
  carries the current state). They join the input after every other channel and the output after the frame's, so a
  checkpoint without them widens into one with them (zeros on the new inputs and outputs) and starts unchanged.
- Super-resolution stages of the cascade (`cascade.py`) also take the upsampled low-resolution plan on
  channels (``extra_video_channels``) and the level of the noise augmentation applied to it
  (``noise_level_conditioning``, Imagen's conditioning augmentation), which joins the time embedding.

Why not diffusers' `UNet3DConditionModel`: it puts a full transformer (self-, cross-attention and MLP)
and a temporal transformer in every attention block and has no pooled-condition path; at the sizes
that train on two CPU cores we need attention at the coarse levels only. Its building blocks would not
save code here; the scheduler, where a library does the job exactly, comes from diffusers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn


@dataclass
class VideoUNetConfig:
    in_channels: int = 3  # channels of one video frame
    channels: tuple[int, ...] = (16, 32, 64)  # per resolution level; len = number of levels
    attention_levels: tuple[bool, ...] = (False, True, True)  # spatial self- + cross-attention per level
    res_blocks_per_level: int = 1
    cond_dim: int = 64  # width of the condition tokens
    attention_heads: int = 4
    temporal_attention: bool = False  # paper: last encoder block and first decoder block
    norm_groups: int = 8
    extra_video_channels: int = 0  # cascade super-resolution: the upsampled low-res plan, on channels
    noise_level_conditioning: bool = False  # cascade: embed the low-res input's augmentation level
    goal_channels: int = 0  # a goal image's channels on the input (0 = goals reach the U-Net as tokens only)
    grounding_channels: int = 0  # a condition's grounding map on the input (0 = none; not in the paper)
    state_channels: int = 0  # the robot state per plan frame, as constant maps (0 = none; not in the paper)

    def __post_init__(self):
        if len(self.attention_levels) != len(self.channels):
            raise ValueError(
                f"attention_levels needs one flag per level: got {self.attention_levels=} for {self.channels=}."
            )
        bad = [c for c in self.channels if c % self.norm_groups or c % self.attention_heads]
        if bad:
            raise ValueError(
                f"Every entry of channels must be divisible by norm_groups and attention_heads: got "
                f"{self.channels=}, {self.norm_groups=}, {self.attention_heads=}."
            )


def sinusoidal_embedding(t: Tensor, dim: int) -> Tensor:
    """Diffusion time (B,) -> (B, dim) sinusoidal features (Transformer positions, as in DDPM)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10_000) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    angles = t.float()[:, None] * freqs[None]
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class PseudoConv3d(nn.Module):
    """2-D conv on each frame, then 1-D conv over time (kernel 3, identity-initialised)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3):
        super().__init__()
        self.spatial = nn.Conv2d(in_channels, out_channels, kernel_size, padding=kernel_size // 2)
        self.temporal = nn.Conv1d(out_channels, out_channels, 3, padding=1)
        nn.init.dirac_(self.temporal.weight)
        nn.init.zeros_(self.temporal.bias)

    def forward(self, x: Tensor) -> Tensor:
        b, _, t, h, w = x.shape
        x = self.spatial(x.transpose(1, 2).reshape(b * t, -1, h, w))  # (B*T, C', H, W)
        c = x.shape[1]
        x = x.reshape(b, t, c, h, w).permute(0, 3, 4, 2, 1).reshape(b * h * w, c, t)  # (B*H*W, C', T)
        x = self.temporal(x)
        return x.reshape(b, h, w, c, t).permute(0, 3, 4, 1, 2)  # (B, C', T, H, W)


class ResBlock(nn.Module):
    """GroupNorm-SiLU-conv twice, with the time(+condition) embedding as a FiLM scale and shift."""

    def __init__(self, in_channels: int, out_channels: int, embed_dim: int, groups: int):
        super().__init__()
        self.norm1 = nn.GroupNorm(groups, in_channels)
        self.conv1 = PseudoConv3d(in_channels, out_channels)
        self.film = nn.Linear(embed_dim, 2 * out_channels)
        self.norm2 = nn.GroupNorm(groups, out_channels)
        self.conv2 = PseudoConv3d(out_channels, out_channels)
        nn.init.zeros_(self.conv2.spatial.weight)  # each block starts as the identity
        nn.init.zeros_(self.conv2.spatial.bias)
        self.skip = nn.Conv3d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()

    def forward(self, x: Tensor, embedding: Tensor) -> Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        scale, shift = self.film(F.silu(embedding))[:, :, None, None, None].chunk(2, dim=1)
        h = self.norm2(h) * (1 + scale) + shift
        h = self.conv2(F.silu(h))
        return self.skip(x) + h


class AttentionBlock(nn.Module):
    """Per-frame spatial self-attention, then cross-attention from every pixel to the condition tokens."""

    def __init__(self, channels: int, cond_dim: int, heads: int, groups: int, cross: bool = True):
        super().__init__()
        self.norm_self = nn.GroupNorm(groups, channels)
        self.self_attn = nn.MultiheadAttention(channels, heads, batch_first=True)
        self.cross = cross
        if cross:
            self.norm_cross = nn.LayerNorm(channels)
            self.cross_attn = nn.MultiheadAttention(channels, heads, kdim=cond_dim, vdim=cond_dim, batch_first=True)

    def forward(self, x: Tensor, tokens: Tensor, mask: Tensor) -> Tensor:
        b, c, t, h, w = x.shape
        q = self.norm_self(x).permute(0, 2, 3, 4, 1).reshape(b * t, h * w, c)  # (B*T, HW, C)
        x = x + self.self_attn(q, q, q, need_weights=False)[0].reshape(b, t, h, w, c).permute(0, 4, 1, 2, 3)
        if self.cross:
            q = self.norm_cross(x.permute(0, 2, 3, 4, 1).reshape(b, t * h * w, c))  # (B, THW, C)
            attended = self.cross_attn(q, tokens, tokens, key_padding_mask=~mask, need_weights=False)[0]
            x = x + attended.reshape(b, t, h, w, c).permute(0, 4, 1, 2, 3)
        return x


class TemporalAttention(nn.Module):
    """Self-attention over time at every pixel, with learned frame positions."""

    def __init__(self, channels: int, heads: int, groups: int, max_frames: int = 64):
        super().__init__()
        self.norm = nn.GroupNorm(groups, channels)
        self.position = nn.Parameter(torch.zeros(max_frames, channels))
        self.attn = nn.MultiheadAttention(channels, heads, batch_first=True)
        nn.init.zeros_(self.attn.out_proj.weight)  # starts as the identity, like the temporal convs

    def forward(self, x: Tensor) -> Tensor:
        b, c, t, h, w = x.shape
        q = self.norm(x).permute(0, 3, 4, 2, 1).reshape(b * h * w, t, c) + self.position[:t]  # (BHW, T, C)
        out = self.attn(q, q, q, need_weights=False)[0]
        return x + out.reshape(b, h, w, t, c).permute(0, 4, 3, 1, 2)


class Level(nn.Module):
    """The ResBlocks (and optional attention) of one resolution level, on the way down or up."""

    def __init__(self, in_ch: int, out_ch: int, n_blocks: int, embed_dim: int, cfg: VideoUNetConfig,
                 attention: bool, temporal: bool, skip_channels: tuple[int, ...] = ()):
        super().__init__()
        self.blocks = nn.ModuleList()
        self.attentions = nn.ModuleList()
        for i in range(n_blocks):
            block_in = (in_ch if i == 0 else out_ch) + (skip_channels[i] if skip_channels else 0)
            self.blocks.append(ResBlock(block_in, out_ch, embed_dim, cfg.norm_groups))
            self.attentions.append(
                AttentionBlock(out_ch, cfg.cond_dim, cfg.attention_heads, cfg.norm_groups) if attention else nn.Identity()
            )
        self.temporal = TemporalAttention(out_ch, cfg.attention_heads, cfg.norm_groups) if temporal else None


def _per_frame(op: nn.Module, x: Tensor) -> Tensor:
    b, c, t, h, w = x.shape
    y = op(x.transpose(1, 2).reshape(b * t, c, h, w))
    return y.reshape(b, t, *y.shape[1:]).transpose(1, 2)


class VideoUNet(nn.Module):
    """eps/v-prediction network. forward(noisy (B,C,T,H,W), t (B,), first_frame (B,C,H,W), tokens, mask)."""

    def __init__(self, cfg: VideoUNetConfig):
        super().__init__()
        self.cfg = cfg
        ch = cfg.channels
        embed_dim = 4 * ch[0]
        self.time_mlp = nn.Sequential(nn.Linear(ch[0], embed_dim), nn.SiLU(), nn.Linear(embed_dim, embed_dim))
        self.pooled_cond = nn.Linear(cfg.cond_dim, embed_dim)
        # Noisy frames and the current frame, concatenated on channels (paper: 6 in, 3 out); a
        # super-resolution stage adds the upsampled low-resolution plan (9 in).
        self.stem = PseudoConv3d(2 * cfg.in_channels + cfg.extra_video_channels + cfg.goal_channels + cfg.grounding_channels
                                 + 2 * cfg.state_channels, ch[0])

        n_levels, n_blocks = len(ch), cfg.res_blocks_per_level
        self.down = nn.ModuleList()
        self.downsample = nn.ModuleList()
        skips = [ch[0]]
        prev = ch[0]
        for lvl in range(n_levels):
            temporal = cfg.temporal_attention and lvl == n_levels - 1  # last encoder block
            self.down.append(Level(prev, ch[lvl], n_blocks, embed_dim, cfg, cfg.attention_levels[lvl], temporal))
            skips += [ch[lvl]] * n_blocks
            prev = ch[lvl]
            is_last = lvl == n_levels - 1
            self.downsample.append(nn.Identity() if is_last else nn.Conv2d(prev, prev, 3, stride=2, padding=1))
            if not is_last:
                skips.append(prev)

        self.mid = Level(prev, prev, 2, embed_dim, cfg, attention=True, temporal=False)

        self.up = nn.ModuleList()
        self.upsample = nn.ModuleList()
        for lvl in reversed(range(n_levels)):
            temporal = cfg.temporal_attention and lvl == n_levels - 1  # first decoder block
            skip_ch = tuple(skips.pop() for _ in range(n_blocks + 1))
            self.up.append(Level(prev, ch[lvl], n_blocks + 1, embed_dim, cfg, cfg.attention_levels[lvl], temporal, skip_ch))
            prev = ch[lvl]
            self.upsample.append(
                nn.Sequential(nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv2d(prev, prev, 3, padding=1))
                if lvl > 0 else nn.Identity()
            )
        self.out_norm = nn.GroupNorm(cfg.norm_groups, prev)
        self.out_conv = PseudoConv3d(prev, cfg.in_channels + cfg.state_channels)
        nn.init.zeros_(self.out_conv.spatial.weight)
        nn.init.zeros_(self.out_conv.spatial.bias)
        # Created last, so that the default network's initialisation (parameter order) is unchanged.
        self.noise_level_mlp = nn.Linear(ch[0], embed_dim) if cfg.noise_level_conditioning else None

    def _run_level(self, level: Level, x: Tensor, emb: Tensor, tokens: Tensor, mask: Tensor, skips: list | None,
                   collect: list | None) -> Tensor:
        for block, attention in zip(level.blocks, level.attentions):
            if skips is not None:
                x = torch.cat([x, skips.pop()], dim=1)
            x = block(x, emb)
            if not isinstance(attention, nn.Identity):
                x = attention(x, tokens, mask)
            if collect is not None:
                collect.append(x)
        if level.temporal is not None:
            x = level.temporal(x)
        return x

    def forward(self, noisy: Tensor, timesteps: Tensor, first_frame: Tensor, tokens: Tensor, mask: Tensor,
                extra_video: Tensor | None = None, noise_level: Tensor | None = None,
                goal_image: Tensor | None = None, grounding: Tensor | None = None) -> Tensor:
        """noisy (B, C [+ S], T, H, W), timesteps (B,), first_frame (B, C [+ S], H, W), tokens (B, L, D), mask (B, L)
        (+ S: the state maps, with state_channels; the output has the same C [+ S] channels);
        extra_video (B, extra_video_channels, T, H, W) and noise_level (B,) for a super-resolution stage;
        goal_image (B, goal_channels, H, W) with goal_channels (None = zeros: a condition without a goal);
        grounding (B, grounding_channels, H, W) with grounding_channels (None = zeros: the null condition)."""
        b, _, t, h, w = noisy.shape
        levels = len(self.cfg.channels)
        if h % 2 ** (levels - 1) or w % 2 ** (levels - 1):
            raise ValueError(f"Frame size {h}x{w} must be divisible by {2 ** (levels - 1)} for {levels} levels.")
        # 1. time and pooled condition -> one embedding that modulates every ResBlock
        mask_f = mask.to(tokens.dtype)[..., None]
        pooled = (tokens * mask_f).sum(1) / mask_f.sum(1).clamp(min=1.0)  # (B, D)
        emb = self.time_mlp(sinusoidal_embedding(timesteps, self.cfg.channels[0])) + self.pooled_cond(pooled)
        if self.noise_level_mlp is not None:
            if noise_level is None:
                raise ValueError("This U-Net conditions on a noise level (noise_level_conditioning): pass noise_level (B,).")
            emb = emb + self.noise_level_mlp(sinusoidal_embedding(noise_level, self.cfg.channels[0]))
        # 2. pre-process: the current frame (and a low-res plan) join every noisy frame on channels
        c = self.cfg.in_channels
        if noisy.shape[1] != c + self.cfg.state_channels or first_frame.shape[1] != noisy.shape[1]:
            raise ValueError(f"noisy and first_frame must have in_channels + state_channels = {c} + "
                             f"{self.cfg.state_channels} channels: got {noisy.shape[1]} and {first_frame.shape[1]}.")
        states = [noisy[:, c:], first_frame[:, c:, None].expand(-1, -1, t, -1, -1)]  # empty without state_channels
        noisy, first_frame = noisy[:, :c], first_frame[:, :c]
        inputs = [noisy, first_frame[:, :, None].expand(-1, -1, t, -1, -1)]
        if self.cfg.extra_video_channels:
            if extra_video is None or extra_video.shape[1] != self.cfg.extra_video_channels:
                raise ValueError(
                    f"This U-Net takes a ({self.cfg.extra_video_channels}-channel) low-resolution plan as extra_video; got "
                    f"{None if extra_video is None else tuple(extra_video.shape)}."
                )
            inputs.append(extra_video)
        # per-condition images aligned with the frame (None = zeros: a condition without one), on every frame
        # grounding before goal: a grounding checkpoint then widens into one with goal channels by appending inputs
        for name, value, channels in (("grounding", grounding, self.cfg.grounding_channels),
                                      ("goal_image", goal_image, self.cfg.goal_channels)):
            if not channels:
                continue
            if value is None:
                value = noisy.new_zeros(b, channels, h, w)
            if value.shape != (b, channels, h, w):
                raise ValueError(f"{name} must be {(b, channels, h, w)}: got {tuple(value.shape)}.")
            inputs.append(value[:, :, None].expand(-1, -1, t, -1, -1))
        if self.cfg.state_channels:  # last, so that a checkpoint without them widens by appending input channels
            inputs += states
        x = torch.cat(inputs, dim=1)  # (B, 2C [+ C_extra] [+ 2S], T, H, W)
        x = self.stem(x)
        # 3. down
        skips = [x]
        for level, downsample in zip(self.down, self.downsample):
            x = self._run_level(level, x, emb, tokens, mask, None, skips)
            if not isinstance(downsample, nn.Identity):
                x = _per_frame(downsample, x)
                skips.append(x)
        # 4. mid
        x = self._run_level(self.mid, x, emb, tokens, mask, None, None)
        # 5. up
        for level, upsample in zip(self.up, self.upsample):
            x = self._run_level(level, x, emb, tokens, mask, skips, None)
            if not isinstance(upsample, nn.Identity):
                x = _per_frame(upsample, x)
        return self.out_conv(F.silu(self.out_norm(x)))
