"""Inverse dynamics: two consecutive plan frames + robot state -> the actions between them.

Paper appendix: a ResNet-18 backbone followed by an MLP, trained on real consecutive frames of the
dataset. Frames are stacked on channels (6 input channels); the torchvision ResNet-18 is built with
random weights (no download); `pretrained_path` may point to a local torchvision state dict.
"""

from __future__ import annotations

import torch
import torchvision
from torch import Tensor, nn


class InverseDynamicsModel(nn.Module):
    """forward(frame_a (B,C,H,W), frame_b (B,C,H,W), state (B,S)) -> actions (B, actions_per_pair, A).

    ``actions_per_pair`` is the frame stride of the plan: the number of control steps between two frames.
    Frames are in [-1, 1]; state and actions are normalised by the policy's processors.
    """

    def __init__(self, state_dim: int, action_dim: int, actions_per_pair: int, hidden_dim: int = 256,
                 image_channels: int = 3, pretrained_path: str | None = None):
        super().__init__()
        self.action_dim = action_dim
        self.actions_per_pair = actions_per_pair
        backbone = torchvision.models.resnet18(weights=None)
        if pretrained_path:
            backbone.load_state_dict(torch.load(pretrained_path, map_location="cpu", weights_only=True))
        # Two RGB frames in: widen the stem, starting both halves from the (possibly pretrained) RGB filters.
        rgb = backbone.conv1.weight.data
        backbone.conv1 = nn.Conv2d(2 * image_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        backbone.conv1.weight.data = torch.cat([rgb, rgb], dim=1)[:, : 2 * image_channels] / 2
        backbone.fc = nn.Identity()
        self.backbone = backbone
        self.head = nn.Sequential(
            nn.Linear(512 + state_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, actions_per_pair * action_dim),
        )

    def forward(self, frame_a: Tensor, frame_b: Tensor, state: Tensor) -> Tensor:
        features = self.backbone(torch.cat([frame_a, frame_b], dim=1))  # (B, 512)
        out = self.head(torch.cat([features, state], dim=-1))
        return out.view(-1, self.actions_per_pair, self.action_dim)
