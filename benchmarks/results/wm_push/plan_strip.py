"""First plans of one episode, the expert's look-ahead above each checkpoint's plan, as one image (session 23).

Usage: python benchmarks/results/wm_push/plan_strip.py OUT.png INSTRUCTION SEED CHECKPOINT [CHECKPOINT ...]
Row 0: the first frame and the expert's 8 look-ahead frames (every 4 steps), at the plan's 32 px; then one row per
checkpoint, the same first frame and its world model's plan (sampled with a generator seeded by SEED).
"""
import sys

import numpy as np
import torch
from PIL import Image

sys.path.insert(0, "benchmarks")
from tabletop_plan_alignment import first_plan, load_policy, resize_frames  # noqa: E402

from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv  # noqa: E402
from lerobot_robodreamer.envs.oracle import ExpertLookahead  # noqa: E402

out, text, seed, checkpoints = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
env = RoboDreamerTabletopEnv(task=text, image_size=64, reward_type="progress")
obs, _ = env.reset(seed=seed)
first = np.asarray(obs["pixels"], dtype=np.uint8)
oracle = ExpertLookahead(env)
oracle.reset()
rows = []
for ck in checkpoints:
    policy, pre = load_policy(ck)
    cfg = policy.config
    if not rows:
        rows.append(resize_frames([first, *oracle.plan(cfg.plan_frames, cfg.frame_stride)], cfg.image_size))
    batch = {cfg.camera_key: torch.from_numpy(first).permute(2, 0, 1).float() / 255,
             "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text}
    rows.append(resize_frames([first, *first_plan(policy, pre, batch, seed)], cfg.image_size))
image = np.concatenate([np.concatenate(list(r), axis=1) for r in rows], axis=0)
Image.fromarray(image).resize((image.shape[1] * 4, image.shape[0] * 4), Image.NEAREST).save(out)
print("rows: oracle,", ", ".join(checkpoints))
