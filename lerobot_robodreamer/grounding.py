"""Grounding maps: one condition's words located in the current frame, on the U-Net's input grid (not in the paper).

Why: a relation ("near blue block") is decided by where a block of some colour is in the current frame. The paper's
U-Net can read that only through cross-attention at its coarse levels, and on the CPU recipe's budget nothing that
reached the U-Net as tokens was read: FiLM from the pooled condition, cross-attention at 4 x 4 or 8 x 8, bigrams, any
loss weighting (docs/results.md). A goal image put on the input channels, spatially aligned, was read at once. So
`GroundingMap` turns (current frame, one condition's tokens) into a few spatial channels that join the noisy plan
on the input, one map per condition slot of the composition (zeros for the null condition), so the product of
experts is unchanged: each component still makes its own prediction, now with a map of where its words point.

The network: a 3 x 3 convolution on the pixel frame, modulated per channel by the condition's pooled tokens (FiLM, as
RT-1 conditions its image tokens on language), then strided convolutions down to the U-Net's grid. It trains with
the world model, and its first channel also gets a direct, dense target (`change_map`): where the plan differs from
the current frame. That target does not need labels, and it ties each colour word to the pixels it names far sooner
than a denoising loss on a few percent of the frame does.

The change map holds both where the moved object was and where it goes, and a relation phrase names only the
second. `role_target` (``grounding_target="roles"``) gives the first two channels a meaning each instead: channel 0
where the object leaves, channel 1 where it arrives, each learned only by the component that names it: the first
parsed component (the verb phrase, "move red block") the departure, a later one (the relation, "near blue block")
the arrival, the whole sentence both; the other channel learns to stay empty. So the U-Net can tell from the channel
which of the two a map shows. Objects are told from the background by saturation (the tabletop's blocks are
saturated, its table, bowl and gripper grey), so this target is for scenes like that one.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def change_map(future: Tensor, first_frame: Tensor, size: int) -> Tensor:
    """Where a plan changes: ``(B, 1, size, size)`` in [0, 1], 1 at the most-changed cell of each sample.

    future: ``(B, C, T, H, W)`` and first_frame ``(B, C, H, W)``, pixels in [-1, 1]. The mean absolute change over
    channels and frames, averaged over the cells of a ``size x size`` grid, divided by its per-sample maximum.
    """
    change = (future - first_frame[:, :, None]).abs().mean(dim=(1, 2))[:, None]  # (B, 1, H, W)
    cells = F.adaptive_avg_pool2d(change, size)
    return cells / cells.flatten(1).amax(1).clamp(min=1e-6)[:, None, None, None]


GROUNDING_TARGETS = ("change", "roles")
OBJECT_SATURATION = 0.25  # max - min of RGB in [0, 1]: above it a pixel belongs to a coloured object


def _cells(mask: Tensor, size: int) -> Tensor:
    cells = F.adaptive_avg_pool2d(mask, size)
    return cells / cells.flatten(1).amax(1).clamp(min=1e-6)[:, None, None, None]


def object_mask(frame: Tensor) -> Tensor:
    """``(B, 3, H, W)`` in [-1, 1] -> ``(B, 1, H, W)``: 1 where the pixel is saturated (a coloured object)."""
    rgb = (frame + 1) / 2
    return ((rgb.amax(1, keepdim=True) - rgb.amin(1, keepdim=True)) > OBJECT_SATURATION).to(frame.dtype)


def departure_and_arrival_maps(future: Tensor, first_frame: Tensor, size: int) -> tuple[Tensor, Tensor]:
    """Where an object leaves and where one arrives over a plan: two ``(B, 1, size, size)`` maps in [0, 1].

    Departure: object pixels of the current frame that the plan's last frame no longer has; arrival: the reverse.
    Each is normalised to 1 at its peak cell; a sample where nothing leaves (or arrives) gets its `change_map`.
    future ``(B, C, T, H, W)``, first_frame ``(B, C, H, W)``, pixels in [-1, 1]."""
    before, after = object_mask(first_frame), object_mask(future[:, :, -1])
    changed = change_map(future, first_frame, size)
    maps = []
    for mask in (before * (1 - after), after * (1 - before)):
        empty = (mask.flatten(1).amax(1) == 0)[:, None, None, None]
        maps.append(torch.where(empty, changed, _cells(mask, size)))
    return maps[0], maps[1]


def map_agreement(videos: Tensor, first_frame: Tensor, canvas: Tensor) -> Tensor:
    """How well each sampled plan moves what its grounding canvas points at: ``(N, B)``, higher is better.

    videos ``(N, B, C, T, H, W)``: N plans per row, pixels in [-1, 1]; first_frame ``(B, C, H, W)``; canvas
    ``(B, 2, h, w)`` in [0, 1]: the model's own departure and arrival maps from the current frame and the
    instruction (`VideoWorldModel.grounding_canvas`). Each plan's own departure and arrival maps
    (`departure_and_arrival_maps`) weight the canvas: the score is the canvas' mean probability over where the
    plan takes an object from and puts one, so a plan that moves the named block to the named place scores
    near 1 and one that moves another block, or nothing, low. Not in the paper: plan selection (``plan_select``).
    """
    n, b = videos.shape[:2]
    flat = videos.reshape(n * b, *videos.shape[2:])
    departure, arrival = departure_and_arrival_maps(flat, first_frame.repeat(n, 1, 1, 1), canvas.shape[-1])
    plan_maps = torch.cat([departure, arrival], dim=1)  # (N*B, 2, h, w), sample-major rows
    weights = plan_maps.flatten(1)
    agreement = (canvas.repeat(n, 1, 1, 1).flatten(1) * weights).sum(1) / weights.sum(1).clamp(min=1e-6)
    return agreement.view(n, b)


ROLES = ("whole", "departure", "arrival")


def role_target(future: Tensor, first_frame: Tensor, size: int, roles: list[str]) -> Tensor:
    """The two-channel grounding target of each condition ``(N, 2, size, size)``, one row per entry of ``roles``.

    Channel 0 is where the object leaves, channel 1 where it arrives, each zero unless the role names it: "whole"
    (the whole sentence) both, "departure" (the verb phrase) channel 0, "arrival" (a relation phrase) channel 1.
    future / first_frame: one row per condition (the clip it conditions)."""
    unknown = set(roles) - set(ROLES)
    if unknown:
        raise ValueError(f"Unknown grounding roles {sorted(unknown)}: expected one of {ROLES}.")
    departure, arrival = departure_and_arrival_maps(future, first_frame, size)
    keep = torch.tensor([[r != "arrival", r != "departure"] for r in roles], dtype=future.dtype, device=future.device)
    return torch.cat([departure, arrival], dim=1) * keep[:, :, None, None]


def condition_role(condition: str, instruction: str, components: list[str]) -> str:
    """A language condition's grounding role: the whole sentence (or a one-component instruction) "whole", the
    first parsed component (the verb phrase) "departure", a later one (a relation) "arrival"."""
    if condition == instruction or len(components) < 2 or condition not in components:
        return "whole"
    return "departure" if condition == components[0] else "arrival"


class GroundingMap(nn.Module):
    """forward(frame ``(B, 3, S, S)`` in [-1, 1], tokens ``(B, L, D)``, mask ``(B, L)``) -> ``(B, channels, s, s)``.

    ``s = S / downsampling``; downsampling must be a power of two (1 for a pixel U-Net, the autoencoder's factor for
    a latent one). Channel 0 is the logit of `change_map`; the others are free features.
    """

    def __init__(self, cond_dim: int, channels: int = 4, width: int = 32, downsampling: int = 1):
        super().__init__()
        steps = int(round(math.log2(downsampling))) if downsampling >= 1 else -1
        if steps < 0 or 2**steps != downsampling:
            raise ValueError(f"downsampling must be a power of two >= 1: got {downsampling}.")
        if channels < 1:
            raise ValueError(f"A grounding map needs at least one channel: got {channels}.")
        self.channels = channels
        self.embed = nn.Conv2d(3, width, 3, padding=1)
        self.film = nn.Linear(cond_dim, 2 * width)
        layers: list[nn.Module] = []
        for _ in range(steps):
            layers += [nn.SiLU(), nn.Conv2d(width, width, 3, stride=2, padding=1)]
        layers += [nn.SiLU(), nn.Conv2d(width, width, 3, padding=1), nn.SiLU(), nn.Conv2d(width, channels, 1)]
        self.head = nn.Sequential(*layers)

    def forward(self, frame: Tensor, tokens: Tensor, mask: Tensor) -> Tensor:
        mask_f = mask.to(tokens.dtype)[..., None]
        pooled = (tokens * mask_f).sum(1) / mask_f.sum(1).clamp(min=1.0)  # (B, D)
        scale, shift = self.film(pooled)[:, :, None, None].chunk(2, dim=1)
        return self.head(self.embed(frame) * (1 + scale) + shift)  # (B, channels, s, s)
