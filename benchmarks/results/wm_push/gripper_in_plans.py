"""Does a world model draw the gripper? First plans of test_unseen, scored by a dark-pixel gripper detector (session 23).

Usage: python benchmarks/results/wm_push/gripper_in_plans.py OUT.json SEEDS AFTER CHECKPOINT [CHECKPOINT ...]
For each instruction of test_unseen and each seed in 1000 .. 1000+SEEDS-1, the expert first acts for AFTER steps
(0: the episode's first frame, where the gripper is at home near the top edge). Then the expert's look-ahead (8 frames
every 4 steps), its round trip through the first checkpoint's autoencoder, and each checkpoint's first plan are resized
to the plan's 32 px. In each frame the gripper is the set of pixels whose brightest channel is below 90 (the table is
about 150, the blocks are saturated colours and the bowl is white); it is "drawn" with at least 5 such pixels. Per
verb (push / move / put / pick) the report gives the share of plan frames 1-8 with a gripper drawn, and the median
distance (px) between the plan's gripper centroid and the expert's at the same frame where both are drawn,
over all frames and frame by frame.
"""
import json
import sys
from collections import defaultdict

import numpy as np
import torch

sys.path.insert(0, "benchmarks")
from tabletop_oracle_plans import degrade_plan, oracle_video  # noqa: E402
from tabletop_plan_alignment import first_plan, load_policy, resize_frames  # noqa: E402

from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv  # noqa: E402
from lerobot_robodreamer.envs.oracle import ExpertLookahead  # noqa: E402
from lerobot_robodreamer.envs.split import split_instructions  # noqa: E402
from lerobot_robodreamer.image_conditioning import to_uint8_hwc  # noqa: E402

DARK, MIN_PIXELS = 90, 5


def gripper(frame: np.ndarray):
    """(H, W, 3) uint8 -> the gripper's centroid (y, x) in px, or None where fewer than MIN_PIXELS are dark."""
    ys, xs = np.nonzero(frame.astype(int).max(-1) < DARK)
    return (ys.mean(), xs.mean()) if len(ys) >= MIN_PIXELS else None


def score(plan, expert) -> tuple[list[bool], list[tuple[int, float]]]:
    """-> whether each plan frame draws a gripper, and (frame, distance to the expert's gripper) where both do."""
    drawn, errors = [], []
    for t, (p, e) in enumerate(zip(plan, expert, strict=True)):
        gp, ge = gripper(p), gripper(e)
        drawn.append(gp is not None)
        if gp is not None and ge is not None:
            errors.append((t, float(np.hypot(gp[0] - ge[0], gp[1] - ge[1]))))
    return drawn, errors


def median(values: list[float]):
    return round(float(np.median(values)), 2) if values else None


def main() -> None:
    out, seeds, after, checkpoints = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
    policies = {ck: load_policy(ck) for ck in checkpoints}
    first_policy = policies[checkpoints[0]][0]
    cfg = first_policy.config  # the plan layout and size, the same for every checkpoint compared
    rows = {name: defaultdict(lambda: {"drawn": [], "errors": []}) for name in ["oracle", "oracle_autoencoder", *checkpoints]}
    episodes = [(ins.text, ins.verb, 1000 + s) for ins in split_instructions("test_unseen") for s in range(seeds)]
    for text, verb, seed in episodes:
        env = RoboDreamerTabletopEnv(task=text, image_size=64)
        obs, _ = env.reset(seed=seed)
        oracle = ExpertLookahead(env)
        oracle.reset()
        for _ in range(after):
            obs, *_ = env.step(oracle.expert.act())
        first = np.asarray(obs["pixels"], dtype=np.uint8)
        expert = resize_frames(list(oracle.plan(cfg.plan_frames, cfg.frame_stride)), cfg.image_size)
        with torch.no_grad():  # the best a latent plan can be: the expert's frames through the autoencoder
            trip = degrade_plan(oracle_video(expert, cfg.image_size), "autoencoder", torch.Generator(),
                                first_policy.planner.world_model.autoencoder)
        plans = {"oracle": expert, "oracle_autoencoder": to_uint8_hwc((trip[0].transpose(0, 1) + 1) / 2)}  # (T, 32, 32, 3)
        batch = {cfg.camera_key: torch.from_numpy(first).permute(2, 0, 1).float() / 255,
                 "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text}
        for ck, (policy, pre) in policies.items():
            plans[ck] = resize_frames(list(first_plan(policy, pre, batch, seed)), cfg.image_size)
        for name, plan in plans.items():
            drawn, errors = score(plan, expert)
            rows[name][verb]["drawn"] += drawn
            rows[name][verb]["errors"] += errors
    report = {"command": "python " + " ".join(sys.argv), "episodes": len(episodes), "after_expert_steps": after,
              "plans": {}}
    for name, verbs in rows.items():
        report["plans"][name] = {verb: {"frames": len(v["drawn"]), "gripper_drawn": round(float(np.mean(v["drawn"])), 3),
                                        "median_error_px": median([e for _, e in v["errors"]]),
                                        "median_error_px_by_frame": [median([e for t, e in v["errors"] if t == k])
                                                                     for k in range(cfg.plan_frames)]}
                                 for verb, v in sorted(verbs.items())}
        print(name, report["plans"][name])
    with open(out, "w") as f:
        json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()
