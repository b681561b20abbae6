"""Does the scripted expert recover from states off its own path? Random actions first, then the expert.

    python benchmarks/tabletop_expert_recovery.py --episodes 200 --max-random-steps 15 \
        --out benchmarks/results/tabletop_expert_recovery.json

Each episode resets a split's env from seed ``--seed + i``, takes a uniform random number in
[0, ``--max-random-steps``] of uniform random actions (gripper included), then hands over to a fresh
`ScriptedExpert`, which reads its phase from the state, for the rest of the 80-step episode. The oracle
plans (`envs/oracle.py`) and the recovery demonstrations (`robodreamer-make-demos --perturb-steps`) rely
on this: an expert that only works on its own trajectory is no upper bound for a learned decoder.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


def run(split: str, episodes: int, max_random_steps: int, seed: int) -> dict:
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import ScriptedExpert

    env = RoboDreamerTabletopEnv(task=split, image_size=32)
    rng = np.random.default_rng(seed)
    failures = []
    try:
        for i in range(episodes):
            env.reset(seed=seed + i)
            k = int(rng.integers(0, max_random_steps + 1))
            success = False
            for _ in range(k):
                success |= env.step(rng.uniform(-1, 1, 4).astype(np.float32))[4]["is_success"]
            expert = ScriptedExpert(env)
            for _ in range(env._max_episode_steps - k):
                if success:
                    break
                success = env.step(expert.act())[4]["is_success"]
            if not success:
                failures.append({"seed": seed + i, "instruction": env.instruction.text, "random_steps": k, "phase": expert.phase})
    finally:
        env.close()
    return {"episodes": episodes, "successes": episodes - len(failures), "failures": failures}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", nargs="+", default=["train", "test_unseen", "test_seen"])
    ap.add_argument("--episodes", type=int, default=200, help="per set")
    ap.add_argument("--max-random-steps", type=int, default=15)
    ap.add_argument("--seed", type=int, default=10_000)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    report = {"command": " ".join(["python", *sys.argv]), "max_random_steps": args.max_random_steps, "seed": args.seed, "sets": {}}
    for split in args.sets:
        start = time.time()
        r = run(split, args.episodes, args.max_random_steps, args.seed)
        r["seconds"] = round(time.time() - start, 1)
        report["sets"][split] = r
        print(f"{split}: {r['successes']}/{r['episodes']} after up to {args.max_random_steps} random steps ({r['seconds']} s)", flush=True)
    total = sum(r["successes"] for r in report["sets"].values()), sum(r["episodes"] for r in report["sets"].values())
    report["total"] = {"successes": total[0], "episodes": total[1], "rate": total[0] / total[1]}
    print(f"all: {total[0]}/{total[1]} = {100 * total[0] / total[1]:.1f} %")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
