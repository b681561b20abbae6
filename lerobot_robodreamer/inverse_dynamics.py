"""Inverse dynamics: two consecutive plan frames + robot state -> the actions between them.

Paper appendix: a ResNet-18 backbone followed by an MLP, trained on real consecutive frames of the
dataset. Frames are stacked on channels (6 input channels). The backbone comes from
`image_backbones` (ResNet-18 by default; ``"small_cnn"`` for small CPU checkpoints).

With ``max_gap`` (not in the paper) the model also reads how many plan frames ahead frame_b is: an IDM trained on
pairs up to G frames apart (``idm_goal_gap``) otherwise cannot tell a near subgoal from a far one that looks alike,
and the actions towards them differ (a push goes behind the block first).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_robodreamer.image_backbones import make_image_backbone


class InverseDynamicsModel(nn.Module):
    """forward(frame_a (B,C,H,W), frame_b (B,C,H,W), state (B,S), gap (B,) long | None) -> (B, actions_per_pair, A).

    ``actions_per_pair`` is the frame stride of the plan: the number of control steps between two frames.
    Frames are in [-1, 1]; state and actions are normalised by the policy's processors.
    ``max_gap`` = G: ``gap`` (how many frames frame_b is ahead of frame_a; default 1, clamped to [1, G]) adds a
    learned vector to the head's first layer. The vectors start at zero, so the model starts as the same model
    without gap input (a checkpoint trained without it loads, and continues unchanged). ``None``: gap is ignored.
    """

    def __init__(self, state_dim: int, action_dim: int, actions_per_pair: int, hidden_dim: int = 256,
                 image_channels: int = 3, pretrained_path: str | None = None, backbone: str = "resnet18",
                 max_gap: int | None = None):
        super().__init__()
        self.action_dim = action_dim
        self.actions_per_pair = actions_per_pair
        self.backbone, feature_dim = make_image_backbone(backbone, 2 * image_channels, pretrained_path)
        self.head = nn.Sequential(
            nn.Linear(feature_dim + state_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, actions_per_pair * action_dim),
        )
        self.max_gap = max_gap
        self.gap_embedding = None
        if max_gap is not None:
            if max_gap < 1:
                raise ValueError(f"max_gap must be >= 1 frames (or None for no gap input), got {max_gap}.")
            self.gap_embedding = nn.Embedding(max_gap + 1, hidden_dim)  # row 0 unused: gaps are >= 1
            nn.init.zeros_(self.gap_embedding.weight)

    def forward(self, frame_a: Tensor, frame_b: Tensor, state: Tensor, gap: Tensor | None = None) -> Tensor:
        features = self.backbone(torch.cat([frame_a, frame_b], dim=1))  # (B, feature_dim)
        hidden = self.head[0](torch.cat([features, state], dim=-1))  # (B, hidden_dim), before the first ReLU
        if self.gap_embedding is not None:
            if gap is None:
                gap = torch.ones(hidden.shape[0], dtype=torch.long, device=hidden.device)
            hidden = hidden + self.gap_embedding(gap.long().clamp(1, self.max_gap))
        out = self.head[1:](hidden)
        return out.view(-1, self.actions_per_pair, self.action_dim)
