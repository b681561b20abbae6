"""``robodreamer-train-autoencoder``: the frozen frame autoencoder of a latent world model, from a LeRobotDataset.

    robodreamer-train-autoencoder --dataset.root data/tabletop_train --output outputs/autoencoder
        [--camera-key observation.image] [--image-size 32] [--channels 32,64,64] [--latent-channels 4]
        [--steps 1500] [--batch-size 32] [--frames 20000] [--seed 0]

It samples ``--frames`` frames of the dataset (episodes split 95 / 5 into training and held-out), trains a
diffusers `AutoencoderKL` on them (pixel MSE + a small KL term, so the latent stays a smooth, near-Gaussian
space for diffusion), and writes to ``--output``:

- the autoencoder (``save_pretrained``: ``config.json`` + weights) and ``latent_stats.json``, the latents'
  per-channel mean and std, with which `FrameAutoencoder` standardises them;
- ``training_log.json``: the command, the losses every ``--log-every`` steps, the wall time, and on the
  held-out frames the reconstruction MSE and what the benchmark's colour detector still finds (blocks kept,
  centroid shift in pixels), the number that matters to plan alignment.

Then: ``lerobot-train --policy.type=robodreamer --policy.latent_world_model=true --policy.autoencoder_path=OUTPUT``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lerobot_robodreamer.frame_autoencoder import LATENT_STATS_FILE, make_autoencoder_kl

KL_WEIGHT = 1e-4  # per latent element, against the per-pixel MSE: reconstructions first, a tame latent second


def load_frames(root: str, repo_id: str, camera_key: str | None, count: int, size: int, seed: int,
                held_out_fraction: float = 0.05) -> tuple[torch.Tensor, torch.Tensor, str]:
    """``count`` random frames of the dataset at ``size`` px in [-1, 1]: (train (N, 3, S, S), held-out, camera key).

    The held-out frames come from the last `held_out_fraction` of the episodes, none of which is trained on.
    """
    from lerobot_robodreamer.video_backend import shorten_torchcodec_warning

    shorten_torchcodec_warning()  # before LeRobot's dataset module probes the video backends
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_robodreamer.planner import prepare_frames

    dataset = LeRobotDataset(repo_id, root=root)
    cameras = dataset.meta.camera_keys
    key = camera_key or (cameras[0] if cameras else None)
    if key not in cameras:
        raise ValueError(f"--camera-key {camera_key!r} is not a camera of {root}; it has {cameras}.")
    starts = np.asarray(dataset.meta.episodes["dataset_from_index"])
    episodes = len(starts)
    if episodes < 2:
        raise ValueError(f"{root} has {episodes} episode(s); the autoencoder needs >= 2 (one is held out).")
    split = int(starts[min(episodes - 1, max(1, int(round(episodes * (1 - held_out_fraction)))))])
    rng = np.random.default_rng(seed)
    n_train = min(count, split)
    n_held = min(max(count // 20, 64), len(dataset) - split)
    train_idx = np.sort(rng.choice(split, n_train, replace=False))
    held_idx = np.sort(rng.choice(np.arange(split, len(dataset)), n_held, replace=False))

    def frames(indices: np.ndarray) -> torch.Tensor:
        if dataset.meta.video_keys:  # decoded frame by frame (slow but general)
            images = torch.stack([dataset[int(i)][key] for i in indices])
        else:
            images = torch.stack(list(dataset.hf_dataset.select(indices.tolist())[key]))
        return prepare_frames(images, size)

    return frames(train_idx), frames(held_idx), key


def detector_agreement(frames: torch.Tensor, recon: torch.Tensor) -> dict:
    """The colour detector on frames and on their reconstructions ((N, 3, S, S) in [-1, 1]): blocks kept, shift."""
    from lerobot_robodreamer.envs.alignment import HUE_WINDOWS, detect

    def to_uint8(x: torch.Tensor) -> np.ndarray:
        return ((x.clamp(-1, 1) + 1) * 127.5).round().byte().permute(0, 2, 3, 1).numpy()

    size = frames.shape[-1]
    found = kept = 0
    shifts = []
    for a, b in zip(to_uint8(frames), to_uint8(recon)):
        da, db = detect(a), detect(b)
        for colour in HUE_WINDOWS:
            if da[colour] is None:
                continue
            found += 1
            if db[colour] is not None:
                kept += 1
                shifts.append(float(np.linalg.norm((da[colour].xy - db[colour].xy) * size)))
    return {"blocks": found, "blocks_kept": kept,
            "centroid_shift_px_median": float(np.median(shifts)) if shifts else None,
            "centroid_shift_px_p95": float(np.percentile(shifts, 95)) if shifts else None}


def train(args: argparse.Namespace) -> dict:
    torch.manual_seed(args.seed)
    t0 = time.time()
    train_frames, held_frames, key = load_frames(args.dataset_root, args.dataset_repo_id, args.camera_key, args.frames,
                                                 args.image_size, args.seed)
    load_s = time.time() - t0
    vae = make_autoencoder_kl(tuple(args.channels), args.latent_channels, args.image_size)
    optimizer = torch.optim.AdamW(vae.parameters(), lr=args.lr)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, args.lr, total_steps=args.steps, pct_start=0.05)
    g = torch.Generator().manual_seed(args.seed)
    log, t1 = [], time.time()
    for step in range(1, args.steps + 1):
        x = train_frames[torch.randint(0, len(train_frames), (args.batch_size,), generator=g)]
        posterior = vae.encode(x).latent_dist
        recon = vae.decode(posterior.sample(generator=g)).sample
        mse = F.mse_loss(recon, x)
        kl = posterior.kl().mean() / posterior.mean[0].numel()
        loss = mse + KL_WEIGHT * kl
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        scheduler.step()
        if step % args.log_every == 0 or step == args.steps:
            log.append({"step": step, "mse": mse.item(), "kl": kl.item(), "s": round(time.time() - t1, 1)})
            print(json.dumps(log[-1]), flush=True)
    train_s = time.time() - t1
    vae.eval()
    with torch.no_grad():
        means = torch.cat([vae.encode(c).latent_dist.mean for c in train_frames.split(256)])
        held_recon = torch.cat([vae.decode(vae.encode(c).latent_dist.mean).sample for c in held_frames.split(256)])
    stats = {"mean": means.mean((0, 2, 3)).tolist(), "std": means.std((0, 2, 3)).tolist()}
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    vae.save_pretrained(str(out))
    (out / LATENT_STATS_FILE).write_text(json.dumps(stats, indent=2) + "\n")
    record = {
        "command": shlex.join(["robodreamer-train-autoencoder", *sys.argv[1:]]),
        "dataset": args.dataset_root, "camera_key": key, "image_size": args.image_size,
        "latent_shape": [args.latent_channels, *means.shape[-2:]],
        "parameters": sum(p.numel() for p in vae.parameters()),
        "train_frames": len(train_frames), "held_out_frames": len(held_frames),
        "steps": args.steps, "batch_size": args.batch_size, "seed": args.seed,
        "torch_threads": torch.get_num_threads(), "load_s": round(load_s, 1), "train_s": round(train_s, 1),
        "held_out": {"mse": F.mse_loss(held_recon, held_frames).item(), **detector_agreement(held_frames, held_recon)},
        "latent_stats": stats, "log": log,
    }
    (out / "training_log.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="robodreamer-train-autoencoder", description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset.root", dest="dataset_root", required=True, help="a LeRobotDataset directory")
    p.add_argument("--dataset.repo_id", dest="dataset_repo_id", default="local/robodreamer_tabletop")
    p.add_argument("--camera-key", default=None, help="default: the dataset's first camera")
    p.add_argument("--output", required=True)
    p.add_argument("--image-size", type=int, default=32, help="the policy's image_size")
    p.add_argument("--channels", type=lambda s: [int(c) for c in s.split(",")], default=[32, 64, 64],
                   help="block widths (the policy's autoencoder_channels)")
    p.add_argument("--latent-channels", type=int, default=4)
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--frames", type=int, default=20_000, help="frames sampled from the dataset")
    p.add_argument("--log-every", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.image_size % 2 ** (len(args.channels) - 1):
        p.error(f"--image-size {args.image_size} must be divisible by 2 ** (len(channels) - 1) = {2 ** (len(args.channels) - 1)}")
    if args.steps < 1 or args.batch_size < 1 or args.frames < 1:
        p.error("--steps, --batch-size and --frames must be >= 1")
    record = train(args)
    print(json.dumps({k: record[k] for k in ("latent_shape", "parameters", "train_s", "held_out")}, indent=2))


if __name__ == "__main__":
    main()
