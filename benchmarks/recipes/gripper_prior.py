"""Read the gripper prior per verb off a LeRobotDataset and write it into checkpoints' configs (not in the paper).

    python benchmarks/recipes/gripper_prior.py DATA CHECKPOINT [CHECKPOINT ...] [--dry-run] [--min-fraction 0.995] [--min-steps 100]

For every verb of DATA's tasks (the instruction parser's), the gripper command (the action's last dimension) of all
its steps: a verb that holds one command in >= --min-fraction of them (on the tabletop: push, closed into a paddle in
every step) gets that command, normalised with each CHECKPOINT's own action statistics, in the checkpoint's
``held_gripper`` config field (`lerobot_robodreamer.gripper_prior`). The loop then holds it for those instructions.
--dry-run prints what it would write. Which verbs are held comes from the data; nothing here names one.
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_robodreamer.gripper_prior import constant_gripper_verbs, task_verb

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checkpoint_files import config_file, normaliser_statistics, write_config_fields  # noqa: E402


def dataset_verbs_and_gripper(root: Path) -> tuple[list[str | None], np.ndarray]:
    """Every step's instruction verb and gripper command (the action's last dimension) in the dataset at root."""
    files = sorted(glob.glob(str(root / "data" / "*" / "*.parquet")))
    tasks_file = root / "meta" / "tasks.parquet"
    if not files or not tasks_file.is_file():
        raise FileNotFoundError(f"{root} is not a LeRobotDataset v3 (expected data/*/*.parquet and meta/tasks.parquet).")
    tasks = pd.read_parquet(tasks_file)
    task_of = {int(i): text for text, i in tasks["task_index"].items()}
    frames = pd.concat([pd.read_parquet(f, columns=["action", "task_index"]) for f in files], ignore_index=True)
    gripper = np.stack(frames["action"].to_numpy())[:, -1]
    return [task_verb(task_of[int(i)]) for i in frames["task_index"]], gripper


def action_statistics(checkpoint: Path) -> tuple[float, float]:
    """The mean and std of the gripper action that the checkpoint's post-processor un-normalises with."""
    mean, std = normaliser_statistics(checkpoint, "postprocessor", "action")
    return float(mean[-1]), float(std[-1])


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data", type=Path)
    p.add_argument("checkpoints", type=Path, nargs="+")
    p.add_argument("--min-fraction", type=float, default=0.995)
    p.add_argument("--min-steps", type=int, default=100, help="steps a verb needs in DATA to be judged")
    p.add_argument("--dry-run", action="store_true")
    args = p.parse_args(argv)
    verbs, gripper = dataset_verbs_and_gripper(args.data)
    raw = constant_gripper_verbs(gripper, verbs, args.min_fraction, args.min_steps)
    print(f"{args.data}: {len(gripper)} steps; verbs with one gripper command: {raw or 'none'}")
    written = {}
    for checkpoint in args.checkpoints:
        config_file(checkpoint)  # a policy directory, before any statistics are read
        mean, std = action_statistics(checkpoint)
        held = {verb: (value - mean) / std for verb, value in raw.items()}
        written[str(checkpoint)] = held
        print(f"{checkpoint}: held_gripper = {held}" + (" (dry run)" if args.dry_run else ""))
        if not args.dry_run:
            write_config_fields(checkpoint, {"held_gripper": held})
    return written


if __name__ == "__main__":
    main()
