"""Read the stall re-plan off a LeRobotDataset and write it into checkpoints' configs (not in the paper).

    python benchmarks/recipes/stall_replan.py DATA CHECKPOINT [CHECKPOINT ...] [--steps 8] [--dry-run]

In each CHECKPOINT's own normalised units (its pre-processor's state statistics, its post-processor's action
statistics): the gripper counts as closed above the midpoint of DATA's two gripper commands (the action's last
dimension), and the stall distance is the least any demonstration's state moves over --steps steps with the gripper
commanded closed throughout (`lerobot_robodreamer.stall.demonstration_stall_distance`). The checkpoint's config gets
``stall_replan_steps``, ``stall_replan_distance`` and ``stall_gripper_closed_above``; the loop then re-plans at once
when it moves less than that (`StallDetector`). --dry-run prints what it would write. Both numbers come from the data.
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_robodreamer.stall import demonstration_release_distance, demonstration_stall_distance

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checkpoint_files import config_file, normaliser_statistics, write_config_fields  # noqa: E402


def dataset_episodes(root: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every episode's (states (N, S), actions (N, A)) in the LeRobotDataset v3 at root, raw units."""
    files = sorted(glob.glob(str(root / "data" / "*" / "*.parquet")))
    if not files:
        raise FileNotFoundError(f"{root} is not a LeRobotDataset v3 (expected data/*/*.parquet).")
    frames = pd.concat([pd.read_parquet(f, columns=["observation.state", "action", "episode_index", "frame_index"])
                        for f in files], ignore_index=True).sort_values(["episode_index", "frame_index"])
    return [(np.stack(ep["observation.state"].to_numpy()), np.stack(ep["action"].to_numpy()))
            for _, ep in frames.groupby("episode_index", sort=True)]


def stall_settings(episodes: list[tuple[np.ndarray, np.ndarray]], checkpoint: Path, steps: int,
                   release: bool = False) -> dict:
    """The three config fields for `checkpoint`, from the raw `episodes` of `dataset_episodes`; with `release`, also
    the release after a carry's stall: the 5 % quantile of the demonstrations' carry distances and the open command."""
    s_mean, s_std = normaliser_statistics(checkpoint, "preprocessor", "observation.state")
    a_mean, a_std = normaliser_statistics(checkpoint, "postprocessor", "action")
    gripper = np.concatenate([actions[:, -1] for _, actions in episodes])
    if np.isclose(gripper.min(), gripper.max()):
        raise ValueError(f"The demonstrations' gripper command is always {gripper.min()}: no closed one to tell apart.")
    closed_raw = 0.5 * (gripper.min() + gripper.max())
    normalised = [((states - s_mean) / s_std, actions[:, -1] > closed_raw) for states, actions in episodes]
    settings = {"stall_replan_steps": steps,
                "stall_replan_distance": demonstration_stall_distance(normalised, steps),
                "stall_gripper_closed_above": float((closed_raw - a_mean[-1]) / a_std[-1])}
    if release:
        settings["stall_release_distance"] = demonstration_release_distance(normalised)
        settings["stall_release_gripper"] = float((gripper.min() - a_mean[-1]) / a_std[-1])
    return settings


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data", type=Path)
    p.add_argument("checkpoints", type=Path, nargs="+")
    p.add_argument("--steps", type=int, default=8, help="the window: actions in a row with the gripper closed")
    p.add_argument("--release", action="store_true",
                   help="also open the gripper at a stall after a carry (stall_release_distance / _gripper)")
    p.add_argument("--dry-run", action="store_true")
    args = p.parse_args(argv)
    episodes = dataset_episodes(args.data)
    print(f"{args.data}: {len(episodes)} episodes, {sum(len(s) for s, _ in episodes)} steps")
    written = {}
    for checkpoint in args.checkpoints:
        config_file(checkpoint)  # a policy directory, before any statistics are read
        settings = stall_settings(episodes, checkpoint, args.steps, args.release)
        written[str(checkpoint)] = settings
        print(f"{checkpoint}: {settings}" + (" (dry run)" if args.dry_run else ""))
        if not args.dry_run:
            write_config_fields(checkpoint, settings)
    return written


if __name__ == "__main__":
    main()
