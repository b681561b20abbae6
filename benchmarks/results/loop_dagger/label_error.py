"""How far each inverse dynamics is from the loop-DAgger labels, and from its own demonstrations (session 34).

    python benchmarks/results/loop_dagger/label_error.py CHECKPOINT [CHECKPOINT ...] \
        --dagger outputs/idm_loop_dagger_aligned/data --expert outputs/idm3/data > label_error.txt

For 128 windows of each dataset (a fixed draw), the IDM stage's own loss in normalised units: on the loop-DAgger pairs
(the recorded plan frame against the expert's label) over every pair and over the aligned ones, and on the expert's
demonstrations (real frame pairs up to 8 frames apart, the shipped goal gap).
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "benchmarks"))


def batch_of(dataset, n: int = 128) -> dict:
    idx = np.random.default_rng(0).choice(len(dataset), n, replace=False)
    items = [dataset[int(i)] for i in idx]
    batch = {k: torch.stack([it[k] for it in items]) for k in items[0] if isinstance(items[0][k], torch.Tensor)}
    return batch | {"task": [it["task"] for it in items]}


def main() -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tabletop_plan_alignment import load_policy

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--dagger", type=Path, required=True, help="a loop_dagger_demos.py dataset (with the verdicts)")
    ap.add_argument("--expert", type=Path, required=True, help="the IDM's expert demonstrations")
    args = ap.parse_args()
    window = [k * 4 / 10 for k in range(9)]  # the shipped plan window: 9 frames every 4 steps at 10 fps
    real = {"observation.image": window, "observation.state": window, "action": [k / 10 for k in range(32)]}
    plan = {f"observation.plan_target{s}": window for s in ("", "_gap", "_aligned")}
    data = {"dagger": batch_of(LeRobotDataset("local/dagger", root=args.dagger, delta_timestamps=real | plan)),
            "expert": batch_of(LeRobotDataset("local/expert", root=args.expert, delta_timestamps=real))}
    for checkpoint in args.checkpoints:
        policy, pre = load_policy(checkpoint)
        cfg = policy.config
        cfg.train_parts, cfg.idm_goal_gap = ("inverse_dynamics",), 8
        policy.train()
        errors = {}
        with torch.no_grad():
            torch.manual_seed(0)
            cfg.idm_plan_target_key = "observation.plan_target"
            for aligned_only in (False, True):
                cfg.idm_plan_target_aligned_only = aligned_only
                errors["dagger_aligned" if aligned_only else "dagger_all"] = policy(pre(dict(data["dagger"])))[0].item()
            cfg.idm_plan_target_key = None
            torch.manual_seed(0)
            errors["expert_real_pairs"] = policy(pre(dict(data["expert"])))[0].item()
        print(checkpoint, {k: round(v, 3) for k, v in errors.items()}, flush=True)


if __name__ == "__main__":
    main()
