"""Learning probe: can the default world model overfit 8 tabletop clips, and how does guidance affect it?

    robodreamer-make-demos --split train --episodes 24 --output /tmp/probe_data --no-video
    python benchmarks/probe_overfit.py --data /tmp/probe_data [--steps 400]

Trains the default video world model (no inverse dynamics) on a fixed batch of 8 clips, then samples
plans (raw weights) and reports their mean absolute error to the true future frames, against the
"nothing moves" plan (the current frame repeated). Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_robodreamer.language import parse_instruction
from lerobot_robodreamer.planner import prepare_frames
from lerobot_robodreamer.text_encoding import make_text_encoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", required=True, help="a robodreamer-make-demos dataset root")
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lr", type=float, default=3e-4)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    stride_s = 4 / 10  # frame_stride 4 at the tabletop's 10 Hz
    ds = LeRobotDataset("local/probe", root=args.data, video_backend="pyav",
                        delta_timestamps={"observation.image": [k * stride_s for k in range(5)]})
    items = [ds[i] for i in range(0, min(len(ds), 400), max(1, min(len(ds), 400) // 8))][:8]
    frames = prepare_frames(torch.stack([it["observation.image"] for it in items]), 32)
    first, future = frames[:, 0], frames[:, 1:].transpose(1, 2)
    tasks = [it["task"] for it in items]
    components = [parse_instruction(t) for t in tasks]
    model = VideoWorldModel(VideoUNetConfig(), make_text_encoder("hashed", 64, None, 4096, 16))
    opt = torch.optim.AdamW(model.denoiser.parameters(), lr=args.lr)
    start, losses = time.time(), []
    for _ in range(args.steps):
        loss, _ = model.loss(future, first, tasks, components)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.denoiser.parameters(), 1.0)
        opt.step()
        losses.append(loss.item())
    result = {"steps": args.steps, "lr": args.lr, "train_s": time.time() - start, "final_loss": sum(losses[-20:]) / 20,
              "no_change_plan_error": (future - first[:, :, None]).abs().mean().item(), "plan_error_by_guidance": {}}
    for w in (1.0, 3.0):
        plan = model.sample(first, tasks, components, 4, 20, w, generator=torch.Generator().manual_seed(0), use_ema=False)
        result["plan_error_by_guidance"][w] = (plan - future).abs().mean().item()
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
