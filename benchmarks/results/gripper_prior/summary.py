"""The gripper prior per verb over the fourth stage's training seeds: pooled success with 95 % Wilson intervals.

    python benchmarks/results/gripper_prior/summary.py   # -> benchmarks/results/gripper_prior/summary.json

The same pooling as seed_stage4/summary.py (every instruction, 3 episodes each, per evaluation seed), on the rows with
the prior: seed 0 is the shipped checkpoint (benchmarks/results/full_eval_*.json, which hold the prior; at seeds from
2000, run.sh's copies), seeds 1 and 2 are run_seeds.sh's. The rows without it are seed_stage4's, side by side.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPORTS = {
    "composed": {
        0: {1000: "full_eval_robodreamer_tabletop_cpu.json",
            2000: "gripper_prior/full_eval_composed_held_gripper_unseen_seed2000.json"},
        1: {1000: "gripper_prior/full_eval_composed_seed1_held_gripper.json"},
        2: {1000: "gripper_prior/full_eval_composed_seed2_held_gripper.json"},
    },
    "monolithic": {
        0: {1000: "full_eval_monolithic_tabletop_cpu.json",
            2000: "gripper_prior/full_eval_monolithic_held_gripper_unseen_seed2000.json"},
        1: {1000: "gripper_prior/full_eval_monolithic_seed1_held_gripper.json"},
        2: {1000: "gripper_prior/full_eval_monolithic_seed2_held_gripper.json"},
    },
}


def seed_stage4():
    spec = importlib.util.spec_from_file_location("seed_stage4_summary", HERE.parent / "seed_stage4" / "summary.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    module = seed_stage4()
    summary = {"held_gripper": module.pooled(REPORTS), "paper_loop": module.pooled()}
    for name, rows in summary.items():
        print(f"-- {name}")
        module.print_rows(rows)
    (HERE / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {HERE / 'summary.json'}")


if __name__ == "__main__":
    main()
