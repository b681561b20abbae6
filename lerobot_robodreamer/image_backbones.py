"""Image feature extractors shared by the inverse dynamics and the Image-BC baseline.

``make_image_backbone(name, in_channels)`` -> ``(module, feature_dim)``; the module maps
``(B, in_channels, H, W)`` in [-1, 1] to ``(B, feature_dim)``.

- ``"resnet18"``: torchvision's ResNet-18 (the paper's inverse-dynamics backbone), built with random
  weights (no download); ``pretrained_path`` may name a local torchvision state dict. 11.2 M parameters.
- ``"small_cnn"``: four strided conv blocks and a global average pool, about 0.6 M parameters. ResNet-18
  on 32x32 frames is mostly unused capacity; this one keeps a CPU checkpoint small enough to ship in a
  git repository (~3 MB instead of ~50 MB) and trains faster. Built from torchvision's
  ``Conv2dNormActivation`` blocks rather than a bespoke layer.
"""

from __future__ import annotations

import torch
import torchvision
from torch import nn
from torchvision.ops.misc import Conv2dNormActivation

IMAGE_BACKBONES = ("resnet18", "small_cnn")
SMALL_CNN_WIDTHS = (32, 64, 128, 128)


def make_image_backbone(name: str, in_channels: int, pretrained_path: str | None = None) -> tuple[nn.Module, int]:
    if name == "resnet18":
        backbone = torchvision.models.resnet18(weights=None)
        if pretrained_path:
            backbone.load_state_dict(torch.load(pretrained_path, map_location="cpu", weights_only=True))
        # More than 3 input channels (stacked frames): widen the stem, starting every group of 3 from the
        # (possibly pretrained) RGB filters, scaled so the summed response keeps its magnitude.
        rgb = backbone.conv1.weight.data
        repeats = -(-in_channels // 3)
        backbone.conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        backbone.conv1.weight.data = torch.cat([rgb] * repeats, dim=1)[:, :in_channels] / repeats
        backbone.fc = nn.Identity()
        return backbone, 512
    if name == "small_cnn":
        if pretrained_path:
            raise ValueError(f"pretrained_path is only for the resnet18 backbone; got it with {name!r}.")
        layers, width = [], in_channels
        for out in SMALL_CNN_WIDTHS:
            layers.append(Conv2dNormActivation(width, out, kernel_size=3, stride=2, norm_layer=lambda c: nn.GroupNorm(8, c)))
            layers.append(Conv2dNormActivation(out, out, kernel_size=3, norm_layer=lambda c: nn.GroupNorm(8, c)))
            width = out
        return nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten()), width
    raise ValueError(f"Unknown image backbone {name!r}; expected one of {IMAGE_BACKBONES}.")
