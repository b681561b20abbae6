"""Inverse dynamics: two consecutive plan frames + robot state -> the actions between them.

Paper appendix: a ResNet-18 backbone followed by an MLP, trained on real consecutive frames of the
dataset. Frames are stacked on channels (6 input channels). The backbone comes from
`image_backbones` (ResNet-18 by default; ``"small_cnn"`` for small CPU checkpoints).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_robodreamer.image_backbones import make_image_backbone


class InverseDynamicsModel(nn.Module):
    """forward(frame_a (B,C,H,W), frame_b (B,C,H,W), state (B,S)) -> actions (B, actions_per_pair, A).

    ``actions_per_pair`` is the frame stride of the plan: the number of control steps between two frames.
    Frames are in [-1, 1]; state and actions are normalised by the policy's processors.
    """

    def __init__(self, state_dim: int, action_dim: int, actions_per_pair: int, hidden_dim: int = 256,
                 image_channels: int = 3, pretrained_path: str | None = None, backbone: str = "resnet18"):
        super().__init__()
        self.action_dim = action_dim
        self.actions_per_pair = actions_per_pair
        self.backbone, feature_dim = make_image_backbone(backbone, 2 * image_channels, pretrained_path)
        self.head = nn.Sequential(
            nn.Linear(feature_dim + state_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, actions_per_pair * action_dim),
        )

    def forward(self, frame_a: Tensor, frame_b: Tensor, state: Tensor) -> Tensor:
        features = self.backbone(torch.cat([frame_a, frame_b], dim=1))  # (B, feature_dim)
        out = self.head(torch.cat([features, state], dim=-1))
        return out.view(-1, self.actions_per_pair, self.action_dim)
