"""The frozen frame autoencoder of a latent world model (not in the paper, which diffuses pixels).

A latent world model diffuses the plan in the latent space of a small diffusers `AutoencoderKL`, trained
beforehand on the benchmark's frames (`robodreamer-train-autoencoder`, `autoencoder_training.py`) and frozen.
The U-Net then runs on ``(c, h, w)`` latents, e.g. 4 x 8 x 8 = 256 numbers for a 32 x 32 RGB frame (3072),
and the plan is decoded back to frames for the inverse dynamics.

`FrameAutoencoder` keeps the autoencoder and its latents' per-channel mean and std as buffers, so a policy
checkpoint holds everything needed to encode and decode: the autoencoder's directory is read once, when a
policy is built for training, and never again (a shipped checkpoint does not depend on it).

Shapes: frames ``(N, 3, H, W)`` in [-1, 1] <-> latents ``(N, c, H / f, W / f)``, standardised per channel,
with ``f = 2 ** (len(channels) - 1)``.

Encoding can be memoised (``memoise=True``, what the world model's training loss and denoising error ask for):
the autoencoder is frozen, so a frame's latent never changes, and a training run sees each dataset frame many
times (every clip has plan_frames + 1 of them). Encoding all of a clip's frames afresh would cost more than the
U-Net step on its latents; from the memo it costs a hash per frame. Planning encodes without it: a camera frame
at inference is new every time, and the memo would only grow.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from pathlib import Path

import torch
from torch import Tensor, nn

LATENT_STATS_FILE = "latent_stats.json"  # per-channel mean / std of the latents, written by the trainer
CACHE_FRAMES = 300_000  # memoised latents (about 300 MB at 4 x 8 x 8 floats); the oldest go first


def make_autoencoder_kl(channels: tuple[int, ...], latent_channels: int, image_size: int):
    """A new (untrained) diffusers `AutoencoderKL` of the given widths: one down / up block per entry."""
    from diffusers import AutoencoderKL

    groups = min(8, *channels)
    if any(c % groups for c in channels):
        raise ValueError(f"autoencoder_channels must all be divisible by {groups}: got {channels}.")
    return AutoencoderKL(
        in_channels=3, out_channels=3, latent_channels=latent_channels,
        down_block_types=("DownEncoderBlock2D",) * len(channels), up_block_types=("UpDecoderBlock2D",) * len(channels),
        block_out_channels=tuple(channels), layers_per_block=1, norm_num_groups=groups, sample_size=image_size,
    )


class FrameAutoencoder(nn.Module):
    """A frozen `AutoencoderKL` with standardised latents. encode (N, 3, H, W) -> (N, c, h, w); decode back.

    Args:
        channels, latent_channels, image_size: the architecture (what `make_autoencoder_kl` builds).
        path: a directory written by ``AutoencoderKL.save_pretrained`` (+ ``latent_stats.json``). None, or a path
            that no longer exists, builds the architecture only: a policy checkpoint brings the weights (they are
            in its state dict), and without one the first encode raises, naming the missing path.
    """

    def __init__(self, channels: tuple[int, ...], latent_channels: int, image_size: int, path: str | None = None):
        super().__init__()
        self.vae = make_autoencoder_kl(tuple(channels), latent_channels, image_size)
        self.register_buffer("latent_mean", torch.zeros(latent_channels))
        self.register_buffer("latent_std", torch.ones(latent_channels))
        # False until weights arrive (from `path` or a checkpoint): encoding with a random autoencoder is an error.
        self.register_buffer("is_trained", torch.tensor(False))
        self._cache: OrderedDict[bytes, Tensor] = OrderedDict()  # frame bytes digest -> latent (c, h, w)
        self._missing_path = path if path is not None and not Path(path).exists() else None
        if path is not None and self._missing_path is None:
            self.load_trained(path)
        self.requires_grad_(False)
        self.eval()

    @property
    def downsampling(self) -> int:
        return 2 ** (len(self.vae.config.block_out_channels) - 1)

    def load_trained(self, path: str) -> None:
        """Weights and latent statistics from an autoencoder directory; its architecture must match."""
        from diffusers import AutoencoderKL

        root = Path(path)
        if not (root / "config.json").is_file():
            raise FileNotFoundError(
                f"autoencoder_path={path!r} is not an AutoencoderKL directory (no config.json): write one with "
                "`robodreamer-train-autoencoder --output DIR`."
            )
        trained = AutoencoderKL.from_pretrained(str(root), local_files_only=True)
        mine, theirs = self.vae.config, trained.config
        for field in ("block_out_channels", "latent_channels", "layers_per_block"):
            if tuple(_as_tuple(mine[field])) != tuple(_as_tuple(theirs[field])):
                raise ValueError(
                    f"The autoencoder at {path!r} has {field}={theirs[field]}, this config builds {mine[field]}: set "
                    f"--policy.autoencoder_channels / autoencoder_latent_channels to the autoencoder's."
                )
        self.vae.load_state_dict(trained.state_dict())
        stats_file = root / LATENT_STATS_FILE
        if stats_file.is_file():
            stats = json.loads(stats_file.read_text())
            self.latent_mean.copy_(torch.tensor(stats["mean"]))
            self.latent_std.copy_(torch.tensor(stats["std"]))
        else:  # e.g. Stable Diffusion's VAE: its one scaling factor
            self.latent_mean.zero_()
            self.latent_std.fill_(1.0 / float(theirs.get("scaling_factor", 1.0)))
        self.is_trained.fill_(True)
        self._cache.clear()

    def _load_from_state_dict(self, *args, **kwargs):
        self._cache.clear()  # new weights: memoised latents are stale
        super()._load_from_state_dict(*args, **kwargs)

    def _check_trained(self) -> None:
        if not bool(self.is_trained):
            missing = f" (autoencoder_path={self._missing_path!r} does not exist)" if self._missing_path else ""
            raise RuntimeError(
                f"This latent world model's autoencoder has no trained weights{missing}: train one with "
                "`robodreamer-train-autoencoder --output DIR` and pass --policy.autoencoder_path=DIR, or load a "
                "checkpoint that holds one."
            )

    @torch.no_grad()
    def encode(self, frames: Tensor, memoise: bool = False) -> Tensor:
        """frames (N, 3, H, W) in [-1, 1] -> standardised latents (N, c, H/f, W/f) (posterior mean)."""
        self._check_trained()
        if not memoise:
            return self._encode_uncached(frames)
        flat = frames.detach().float().contiguous().cpu().numpy()
        keys = [hashlib.blake2b(f.tobytes(), digest_size=16).digest() for f in flat]
        missing = [i for i, k in enumerate(keys) if k not in self._cache]
        if missing:
            fresh = self._encode_uncached(frames[missing])
            for i, latent in zip(missing, fresh):
                self._cache[keys[i]] = latent
            while len(self._cache) > CACHE_FRAMES:
                self._cache.popitem(last=False)
        return torch.stack([self._cache[k] for k in keys]).to(frames.device)

    def _encode_uncached(self, frames: Tensor) -> Tensor:
        latents = self.vae.encode(frames).latent_dist.mean
        return (latents - self.latent_mean[:, None, None]) / self.latent_std[:, None, None]

    @torch.no_grad()
    def decode(self, latents: Tensor) -> Tensor:
        """standardised latents (N, c, h, w) -> frames (N, 3, h*f, w*f) in [-1, 1]."""
        self._check_trained()
        raw = latents * self.latent_std[:, None, None] + self.latent_mean[:, None, None]
        return self.vae.decode(raw).sample.clamp(-1, 1)

    def encode_video(self, video: Tensor, memoise: bool = False) -> Tensor:
        """(B, 3, T, H, W) -> (B, c, T, h, w)."""
        b, _, t = video.shape[:3]
        flat = self.encode(video.transpose(1, 2).reshape(b * t, *video.shape[1:2], *video.shape[3:]), memoise)
        return flat.reshape(b, t, *flat.shape[1:]).transpose(1, 2)

    def decode_video(self, latents: Tensor) -> Tensor:
        """(B, c, T, h, w) -> (B, 3, T, H, W)."""
        b, _, t = latents.shape[:3]
        flat = self.decode(latents.transpose(1, 2).reshape(b * t, latents.shape[1], *latents.shape[3:]))
        return flat.reshape(b, t, *flat.shape[1:]).transpose(1, 2)

    def train(self, mode: bool = True) -> "FrameAutoencoder":
        """Always in eval mode: frozen, whatever the policy around it does."""
        return super().train(False)


def _as_tuple(value):
    return value if isinstance(value, (list, tuple)) else (value,)
