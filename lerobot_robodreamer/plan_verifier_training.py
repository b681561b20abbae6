"""``robodreamer-train-verifier``: the plan verifier (`plan_verifier.PlanVerifier`) from demonstrations, into checkpoints.

    robodreamer-train-verifier --dataset.root outputs/idm3/data \
        --checkpoint checkpoints/robodreamer_tabletop_cpu [--checkpoint checkpoints/monolithic_tabletop_cpu] \
        [--samples 8] [--steps 2000] [--batch-size 32] [--seed 0]

Per episode it takes four frames (the first, at 25 % and 60 % of the episode, and the last), at the policy's
``image_size``, and the parser's components of the episode's task. A training step draws a batch of episodes and,
for each, one of its components c, and regresses (binary cross-entropy, positives and negatives weighed equally):

- (first, last, c) -> 1: a demonstration ends with each of its components done;
- (first, last, another component of c's slot) -> 0 (`negative_component`);
- (first, first, c), (first, 25 %, c) -> 0: nothing done yet; and (first, 60 %, c) -> 0 for a relation component
  (the block is on its way).

With a latent world model the frames go through its frozen autoencoder half of the time, so that the verifier
reads plans decoded from latents as it reads camera frames. The verifier is then written into every
``--checkpoint``: its tensors as ``planner.verifier.*`` in ``model.safetensors``, and ``plan_select="verifier"``,
``plan_samples`` and its sizes in ``config.json``, with a line in ``training_log.txt``; ``--log`` gets the losses
and timings. Not in the paper.
"""

from __future__ import annotations

import argparse
import json
import random
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lerobot_robodreamer.plan_verifier import PlanVerifier

PREFIX = "planner.verifier."
OPPOSITE = {"to the left of": "to the right of", "to the right of": "to the left of",
            "in front of": "behind", "behind": "in front of"}


def load_episode_frames(root: str, repo_id: str, camera_key: str | None, size: int
                        ) -> tuple[torch.Tensor, list[list[str]], str]:
    """Each episode's (first, 25 %, 60 %, last) frames ``(E, 4, 3, S, S)`` in [-1, 1], its components, the camera key.

    Episodes shorter than 4 frames are skipped."""
    from lerobot_robodreamer.video_backend import shorten_torchcodec_warning

    shorten_torchcodec_warning()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_policy_robodreamer.processor_robodreamer import parse_cached
    from lerobot_robodreamer.planner import prepare_frames

    dataset = LeRobotDataset(repo_id, root=root)
    cameras = dataset.meta.camera_keys
    key = camera_key or (cameras[0] if cameras else None)
    if key not in cameras:
        raise ValueError(f"--camera-key {camera_key!r} is not a camera of {root}; it has {cameras}.")
    starts, ends = (np.asarray(dataset.meta.episodes[c]) for c in ("dataset_from_index", "dataset_to_index"))
    tasks = dataset.meta.episodes["tasks"]
    picks, components = [], []
    for start, end, task in zip(starts, ends, tasks):
        n = int(end - start)
        if n < 4:
            continue
        picks += [int(start), int(start) + max(1, int(0.25 * n)), int(start) + int(0.6 * n), int(end) - 1]
        components.append(list(parse_cached(task[0])))
    if not components:
        raise ValueError(f"{root} has no episode of at least 4 frames to train a plan verifier on.")
    if dataset.meta.video_keys:
        images = torch.stack([dataset[i][key] for i in picks])
    else:
        images = torch.stack(list(dataset.hf_dataset.select(picks)[key]))
    frames = prepare_frames(images, size)
    return frames.reshape(len(components), 4, *frames.shape[1:]), components, key


def negative_component(components: list[str], slot: int, pool: list[list[str]], rng: random.Random) -> str:
    """A component that the episode's last frame should not satisfy, for the component in `slot`.

    Tabletop instructions: the verb phrase gets another block; a relation another reference block, or another
    relation that excludes its own (the opposite side, or "on" for "near": "near" and "to the left of" overlap, so
    neither is the other's negative). Other datasets: another component of the same slot from `pool` (the
    dataset's component lists)."""
    from lerobot_robodreamer.envs.tasks import COLOR_WORDS, DIRECTIONS, parse_task

    own = components[slot]
    try:
        ins = parse_task(" ".join(components))
    except ValueError:
        ins = None
    if ins is not None:
        if slot == 0:
            return own.replace(ins.obj, rng.choice([c for c in COLOR_WORDS if c != ins.obj]), 1)
        others = [c for c in COLOR_WORDS if c not in (ins.obj, ins.ref)]
        if ins.ref is None:  # "into bowl" / "from bowl": a relation to a block instead
            return f"{rng.choice(['near', 'on', 'to the left of'])} {rng.choice(others)} block"
        if rng.random() < 0.5:
            return own.replace(ins.ref, rng.choice(others))
        if ins.relation == "near":
            relations = ["on"]
        elif ins.relation == "on":
            relations = ["near", *DIRECTIONS]
        else:
            relations = [OPPOSITE[ins.relation], "on", *(r for r in DIRECTIONS if r not in (ins.relation, OPPOSITE[ins.relation]))]
        return own.replace(ins.relation, rng.choice(relations), 1)
    candidates = sorted({c[slot] for c in pool if len(c) > slot and c[slot] != own})
    if not candidates:
        raise ValueError(f"No other component for slot {slot} ({own!r}) among the dataset's components.")
    return rng.choice(candidates)


def training_batch(frames: torch.Tensor, components: list[list[str]], idx: list[int], rng: random.Random
                   ) -> tuple[torch.Tensor, torch.Tensor, list[str], torch.Tensor]:
    """(first, other frame, component, label) rows for episodes `idx` of ``frames (E, 4, 3, S, S)``."""
    firsts, others, texts, labels = [], [], [], []
    for e in idx:
        first, early, mid, last = frames[e]
        slot = rng.randrange(len(components[e]))
        c = components[e][slot]
        rows = [(last, c, 1.0), (last, negative_component(components[e], slot, components, rng), 0.0),
                (first, c, 0.0), (early, c, 0.0)]
        if slot > 0:
            rows.append((mid, c, 0.0))
        for frame, text, label in rows:
            firsts.append(first)
            others.append(frame)
            texts.append(text)
            labels.append(label)
    return torch.stack(firsts), torch.stack(others), texts, torch.tensor(labels)


def train_verifier(frames: torch.Tensor, components: list[list[str]], steps: int, batch_size: int, seed: int,
                   decoded: torch.Tensor | None = None, lr: float = 1e-3, log_every: int = 200,
                   **sizes) -> tuple[PlanVerifier, list[dict]]:
    """Train a `PlanVerifier` on ``frames (E, 4, 3, S, S)``; `decoded`, the same frames through the world model's
    autoencoder, is used for half of the steps. Returns the verifier (eval mode) and the logged losses."""
    torch.manual_seed(seed)
    rng = random.Random(seed)
    verifier = PlanVerifier(image_size=frames.shape[-1], **sizes)
    optimizer = torch.optim.AdamW(verifier.parameters(), lr=lr, weight_decay=1e-4)
    warmup = min(100, steps)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: min(1.0, (s + 1) / warmup) * 0.5 * (1 + np.cos(np.pi * s / steps)))
    log, t0 = [], time.time()
    for step in range(1, steps + 1):
        source = decoded if decoded is not None and rng.random() < 0.5 else frames
        idx = [rng.randrange(len(frames)) for _ in range(batch_size)]
        first, other, texts, labels = training_batch(source, components, idx, rng)
        other = other + 0.03 * torch.randn_like(other)  # plans are never exact frames
        logits = verifier(first, other, verifier.token_ids(texts))
        positives = labels.sum().clamp(min=1)
        weights = torch.where(labels > 0, 1.0, positives / (len(labels) - positives).clamp(min=1))
        loss = (F.binary_cross_entropy_with_logits(logits, labels, reduction="none") * weights).sum() / weights.sum()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        if step % log_every == 0 or step == steps:
            accuracy = ((logits > 0).float() == labels).float().mean().item()
            log.append({"step": step, "loss": round(loss.item(), 4), "accuracy": round(accuracy, 3),
                        "s": round(time.time() - t0, 1)})
            print(json.dumps(log[-1]), flush=True)
    return verifier.eval(), log


def write_into_checkpoint(checkpoint: Path, verifier: PlanVerifier, samples: int, note: str) -> None:
    """The verifier's tensors into ``model.safetensors`` (replacing any), the config fields that build and use it."""
    from safetensors.torch import load_file, save_file

    weights_path, config_path = checkpoint / "model.safetensors", checkpoint / "config.json"
    for path in (weights_path, config_path):
        if not path.is_file():
            raise FileNotFoundError(f"--checkpoint {checkpoint}: no {path.name}; expected a pretrained_model directory.")
    tensors = {k: v for k, v in load_file(weights_path).items() if not k.startswith(PREFIX)}
    tensors.update({PREFIX + k: v.detach().contiguous() for k, v in verifier.state_dict().items()})
    config = json.loads(config_path.read_text())
    config.update(plan_select="verifier", plan_samples=samples, verifier_width=verifier.convs[0].out_channels,
                  verifier_dim=verifier.embedding.embedding_dim)
    tmp = weights_path.with_suffix(".tmp")
    save_file(tensors, str(tmp), metadata={"format": "pt"})
    tmp.replace(weights_path)  # never a half-written checkpoint
    config_path.write_text(json.dumps(config, indent=4) + "\n")
    with (checkpoint / "training_log.txt").open("a") as f:
        f.write(note + "\n")


def decoded_frames(checkpoint: Path, frames: torch.Tensor) -> torch.Tensor | None:
    """The frames through the checkpoint's frozen autoencoder (None for a pixel-space world model)."""
    from lerobot_policy_robodreamer.modeling_robodreamer import RoboDreamerPolicy

    autoencoder = RoboDreamerPolicy.from_pretrained(str(checkpoint)).planner.world_model.autoencoder
    if autoencoder is None:
        return None
    flat = frames.reshape(-1, *frames.shape[2:])
    with torch.no_grad():
        out = torch.cat([autoencoder.decode(autoencoder.encode(chunk)) for chunk in flat.split(512)])
    return out.reshape(frames.shape)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="robodreamer-train-verifier", description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset.root", dest="dataset_root", required=True, help="a LeRobotDataset directory")
    p.add_argument("--dataset.repo_id", dest="dataset_repo_id", default="local/robodreamer_tabletop")
    p.add_argument("--camera-key", default=None, help="default: the dataset's first camera")
    p.add_argument("--checkpoint", action="append", type=Path, required=True,
                   help="a RoboDreamer pretrained_model directory to write the verifier into (repeatable); the "
                        "first one's image_size and autoencoder are used")
    p.add_argument("--samples", type=int, default=8, help="plans imagined per re-plan (plan_samples)")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--batch-size", type=int, default=32, help="episodes per step (4-5 rows each)")
    p.add_argument("--width", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log", type=Path, default=None, help="write the losses and timings here (JSON)")
    args = p.parse_args(argv)
    if args.samples < 2 or args.steps < 1 or args.batch_size < 1:
        p.error("--samples must be >= 2 (one plan leaves nothing to choose), --steps and --batch-size >= 1")
    image_size = json.loads((args.checkpoint[0] / "config.json").read_text())["image_size"]
    t0 = time.time()
    frames, components, key = load_episode_frames(args.dataset_root, args.dataset_repo_id, args.camera_key, image_size)
    decoded = decoded_frames(args.checkpoint[0], frames)
    load_s = time.time() - t0
    verifier, log = train_verifier(frames, components, args.steps, args.batch_size, args.seed, decoded, width=args.width)
    train_s = time.time() - t0 - load_s
    command = shlex.join(["robodreamer-train-verifier", *(sys.argv[1:] if argv is None else argv)])
    note = (f"plan verifier: {args.steps} steps at batch {args.batch_size} on {len(components)} episodes of "
            f"{args.dataset_root} ({train_s / 60:.1f} min, {torch.get_num_threads()} thread(s)); plan_select=verifier, "
            f"plan_samples={args.samples}: {command}")
    for checkpoint in args.checkpoint:
        write_into_checkpoint(checkpoint, verifier, args.samples, note)
    record = {"command": command, "dataset": args.dataset_root, "camera_key": key, "episodes": len(components),
              "image_size": image_size, "autoencoder_round_trip": decoded is not None, "steps": args.steps,
              "batch_size": args.batch_size, "seed": args.seed, "torch_threads": torch.get_num_threads(),
              "load_s": round(load_s, 1), "train_s": round(train_s, 1),
              "parameters": sum(p.numel() for p in verifier.parameters()), "log": log,
              "checkpoints": [str(c) for c in args.checkpoint]}
    if args.log:
        args.log.parent.mkdir(parents=True, exist_ok=True)
        args.log.write_text(json.dumps(record, indent=2) + "\n")
    print(note)


if __name__ == "__main__":
    main()
