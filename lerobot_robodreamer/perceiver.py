"""Perceiver resampler (Flamingo, Alayrac et al. 2022; used by Imagen-style video models and RoboDreamer).

Every condition (a language component's text tokens, a goal image's or sketch's patch tokens) is a
variable-length token sequence ``(B, L, D)`` with a mask ``(B, L)``. The resampler turns it into a
fixed number of latent tokens ``(B, num_latents, D)``: learned latent queries cross-attend to the
concatenation of the input tokens and the latents themselves, followed by a feed-forward layer, for
`num_layers` layers. So the U-Net's cross-attention always sees the same number of tokens per
condition, whatever the modality, and padded input tokens never contribute (they are masked out of the
keys; the latents are always attendable, so a row is never empty).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class PerceiverLayer(nn.Module):
    def __init__(self, dim: int, heads: int, ff_mult: int = 2):
        super().__init__()
        self.norm_tokens = nn.LayerNorm(dim)
        self.norm_latents = nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.ff = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, ff_mult * dim), nn.GELU(), nn.Linear(ff_mult * dim, dim))

    def forward(self, latents: Tensor, tokens: Tensor, mask: Tensor) -> Tensor:
        """latents (B, Q, D), tokens (B, L, D), mask (B, L) True = real -> latents (B, Q, D)."""
        q = self.norm_latents(latents)
        kv = torch.cat([self.norm_tokens(tokens), q], dim=1)  # (B, L + Q, D): Flamingo attends to both
        kv_mask = torch.cat([mask, torch.ones(q.shape[:2], dtype=torch.bool, device=mask.device)], dim=1)
        latents = latents + self.attn(q, kv, kv, key_padding_mask=~kv_mask, need_weights=False)[0]
        return latents + self.ff(latents)


class PerceiverResampler(nn.Module):
    """forward(tokens (B, L, D), mask (B, L)) -> (latents (B, num_latents, D), mask (B, num_latents) all True).

    Args:
        dim: token width (the U-Net's ``cond_dim``).
        num_latents: output tokens per condition (Flamingo: 64; the CPU default is smaller).
        num_layers: attention + feed-forward layers.
        heads: attention heads; ``dim`` must be divisible by it.
    """

    def __init__(self, dim: int, num_latents: int = 8, num_layers: int = 2, heads: int = 4):
        super().__init__()
        if num_latents < 1 or num_layers < 1:
            raise ValueError(f"num_latents and num_layers must be >= 1: got {num_latents=}, {num_layers=}.")
        if dim % heads:
            raise ValueError(f"dim={dim} must be divisible by heads={heads}.")
        self.latents = nn.Parameter(torch.randn(num_latents, dim) * dim**-0.5)
        self.layers = nn.ModuleList(PerceiverLayer(dim, heads) for _ in range(num_layers))
        self.norm_out = nn.LayerNorm(dim)

    @property
    def num_latents(self) -> int:
        return self.latents.shape[0]

    def forward(self, tokens: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        if tokens.dim() != 3 or mask.shape != tokens.shape[:2]:
            raise ValueError(f"Expected tokens (B, L, D) and mask (B, L): got {tuple(tokens.shape)} and {tuple(mask.shape)}.")
        latents = self.latents[None].expand(tokens.shape[0], -1, -1).to(tokens.dtype)
        for layer in self.layers:
            latents = layer(latents, tokens, mask)
        out = self.norm_out(latents)
        return out, torch.ones(out.shape[:2], dtype=torch.bool, device=out.device)
