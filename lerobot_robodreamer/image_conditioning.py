"""Goal image and goal sketch conditions (paper section 4.3): the images, their edge maps, their encoders.

- The goal image is the episode's final frame (paper), the goal sketch its edge map: ControlNet's
  "canny" annotator is ``cv2.Canny(rgb_uint8, low, high)`` (default thresholds 100 / 200), replicated to
  three channels (ControlNet's ``HWC3``) when it is fed to the encoder. `goal_sketch` computes it.
- Both are encoded by ONE image encoder (shared weights, plus a learned per-modality embedding so the
  network can tell an image from a sketch) into patch tokens ``(B, L, cond_dim)``:
  `ConvImageEncoder` (default; trains from scratch, offline) or `VAEImageEncoder` (a frozen diffusers
  `AutoencoderKL`, e.g. the Stable Diffusion VAE the paper uses, loaded from a local directory, with a
  trainable projection of its latent channels). The tokens then go through the Perceiver resampler
  (when enabled) and into the U-Net's cross-attention like any text component.

Images entering the encoders are ``(B, 3, S, S)`` in [-1, 1] (`planner.prepare_frames` output).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

GOAL_MODALITIES = ("goal_image", "goal_sketch")
IMAGE_ENCODERS = ("conv", "vae")


def to_uint8_hwc(images: Tensor) -> np.ndarray:
    """``(B, 3, H, W)`` float in [0, 1] (or uint8) -> ``(B, H, W, 3)`` uint8, exactly inverting ``/ 255``."""
    if images.dtype != torch.uint8:
        images = (images.detach().float().clamp(0, 1) * 255).round().to(torch.uint8)
    return images.permute(0, 2, 3, 1).contiguous().cpu().numpy()


def goal_sketch(images: Tensor, low: int = 100, high: int = 200) -> Tensor:
    """The ControlNet "canny" annotator: ``(B, 3, H, W)`` in [0, 1] -> edges ``(B, 1, H, W)`` in {0, 1}.

    ``cv2.Canny`` on the RGB uint8 image (multi-channel input: the gradient of the strongest channel), the
    same call ControlNet's ``CannyDetector`` makes, then divided by 255.
    """
    import cv2

    edges = np.stack([cv2.Canny(img, low, high) for img in to_uint8_hwc(images)])  # (B, H, W) in {0, 255}
    return torch.from_numpy(edges).to(device=images.device, dtype=torch.float32)[:, None] / 255.0


def as_image_batch(value, name: str) -> Tensor:
    """A goal image from a caller: ``(B, 3, H, W)`` / ``(3, H, W)`` float in [0, 1], or HWC uint8 -> ``(B, 3, H, W)`` float."""
    tensor = torch.as_tensor(np.asarray(value)) if not isinstance(value, Tensor) else value
    if tensor.dim() == 3:
        tensor = tensor[None]
    if tensor.dim() != 4:
        raise ValueError(f"{name} must be (B, 3, H, W) or (B, H, W, 3): got shape {tuple(tensor.shape)}.")
    if tensor.shape[1] != 3 and tensor.shape[-1] == 3:  # channel-last, as environments return images
        tensor = tensor.permute(0, 3, 1, 2)
    if tensor.shape[1] != 3:
        raise ValueError(f"{name} must have 3 colour channels: got shape {tuple(tensor.shape)}.")
    return tensor.float() / 255.0 if tensor.dtype == torch.uint8 else tensor.float()


class ConvImageEncoder(nn.Module):
    """Strided convolutions -> patch tokens ``(B, (S / 2**len(channels))**2, cond_dim)`` + learned positions."""

    def __init__(self, cond_dim: int, image_size: int, channels: tuple[int, ...] = (16, 32, 64), in_channels: int = 3):
        super().__init__()
        stride = 2 ** len(channels)
        if image_size % stride:
            raise ValueError(f"image_size={image_size} must be divisible by 2 ** len(channels) = {stride}.")
        layers: list[nn.Module] = []
        prev = in_channels
        for c in channels:
            layers += [nn.Conv2d(prev, c, 3, stride=2, padding=1), nn.SiLU()]
            prev = c
        layers.append(nn.Conv2d(prev, cond_dim, 1))
        self.net = nn.Sequential(*layers)
        self.position = nn.Parameter(torch.zeros((image_size // stride) ** 2, cond_dim))

    def forward(self, images: Tensor) -> Tensor:
        features = self.net(images)  # (B, D, h, w)
        return features.flatten(2).transpose(1, 2) + self.position  # (B, h*w, D)


class VAEImageEncoder(nn.Module):
    """A frozen diffusers `AutoencoderKL` encoder (posterior mean x scaling factor) + a trainable projection.

    Args:
        path: a local directory written by ``AutoencoderKL.save_pretrained`` or a Stable Diffusion folder
            holding ``vae/``. Never downloads (``local_files_only``).
    """

    def __init__(self, path: str, cond_dim: int, image_size: int):
        super().__init__()
        from diffusers import AutoencoderKL

        root = Path(path)
        subfolder = "vae" if (root / "vae" / "config.json").is_file() else None
        try:
            vae = AutoencoderKL.from_pretrained(str(root), subfolder=subfolder, local_files_only=True)
        except (OSError, EnvironmentError, ValueError) as err:
            raise OSError(
                f"Could not load the image VAE from {path!r}: expected a local directory written by "
                "`AutoencoderKL.save_pretrained` (config.json + weights), or one holding `vae/`."
            ) from err
        vae.decoder = None  # only the encoder is used; do not keep (or checkpoint) the decoder
        vae.post_quant_conv = None
        self.vae = vae.eval().requires_grad_(False)
        factor = 2 ** (len(vae.config.block_out_channels) - 1)
        if image_size % factor:
            raise ValueError(f"image_size={image_size} must be divisible by the VAE's downsampling factor {factor}.")
        self.scaling_factor = float(vae.config.scaling_factor)
        self.project = nn.Linear(vae.config.latent_channels, cond_dim)
        self.position = nn.Parameter(torch.zeros((image_size // factor) ** 2, cond_dim))

    def train(self, mode: bool = True):
        super().train(mode)
        self.vae.eval()  # frozen: never in training mode
        return self

    def forward(self, images: Tensor) -> Tensor:
        with torch.no_grad():
            latents = self.vae.encode(images.to(self.vae.dtype)).latent_dist.mean * self.scaling_factor  # (B, c, h, w)
        return self.project(latents.flatten(2).transpose(1, 2).float()) + self.position


class GoalEncoder(nn.Module):
    """One image encoder shared by the goal modalities, plus a learned embedding per modality.

    forward(images (B, 3, S, S) in [-1, 1], modality) -> tokens (B, L, cond_dim), mask (B, L) all True.

    normalize: layer-normalise every token (no parameters) before the modality embedding. Why: text tokens
    reach the U-Net at about unit scale, but a conv encoder trained from scratch starts at about a tenth of
    it, most of that a bias common to every image. Measured on the CPU recipe's RoboDreamer after 2000 steps
    without it: goal tokens had an RMS of 0.07 (the null token's 0.06, text 0.65) and varied across goal
    images by 0.004 (text across components: 0.42), and swapping the goal image changed the denoising error
    by under 1e-6 (`benchmarks/tabletop_grounding_probe.py --goal-image`): the goal was a second null token.
    """

    def __init__(self, backbone: nn.Module, modalities: tuple[str, ...], cond_dim: int, normalize: bool = True):
        super().__init__()
        unknown = set(modalities) - set(GOAL_MODALITIES)
        if unknown or not modalities:
            raise ValueError(f"goal modalities must be a non-empty subset of {GOAL_MODALITIES}: got {modalities}.")
        self.backbone = backbone
        self.modalities = tuple(modalities)
        self.modality_embedding = nn.Parameter(torch.zeros(len(modalities), cond_dim))
        self.normalize = normalize

    def forward(self, images: Tensor, modality: str) -> tuple[Tensor, Tensor]:
        tokens = self.backbone(images)  # (B, L, cond_dim)
        if self.normalize:
            tokens = F.layer_norm(tokens, tokens.shape[-1:])
        tokens = tokens + self.modality_embedding[self.modalities.index(modality)]
        return tokens, torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device)


def sketch_to_encoder_input(sketch: Tensor) -> Tensor:
    """Edges ``(B, 1, S, S)`` in [-1, 1] -> ``(B, 3, S, S)``: ControlNet's HWC3 (replicate the channel)."""
    return sketch.expand(-1, 3, -1, -1) if sketch.shape[1] == 1 else sketch


def make_goal_encoder(kind: str, modalities: tuple[str, ...], cond_dim: int, image_size: int, path: str | None = None,
                      channels: tuple[int, ...] = (16, 32, 64), normalize: bool = True) -> GoalEncoder:
    if kind == "conv":
        backbone: nn.Module = ConvImageEncoder(cond_dim, image_size, tuple(channels))
    elif kind == "vae":
        if not path:
            raise ValueError("image_condition_encoder='vae' needs image_condition_encoder_path (a local AutoencoderKL).")
        backbone = VAEImageEncoder(path, cond_dim, image_size)
    else:
        raise ValueError(f"Unknown image condition encoder {kind!r}: expected one of {IMAGE_ENCODERS}.")
    return GoalEncoder(backbone, modalities, cond_dim, normalize)
