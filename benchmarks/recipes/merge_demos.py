"""Merge demonstration datasets into one LeRobotDataset, for a world-model stage that sees more of one skill.

    python benchmarks/recipes/merge_demos.py OUT ROOT ROOT [ROOT ...]

LeRobot's `aggregate_datasets` writes the merged episodes, tasks and statistics; the parsed components' side file
(`meta/robodreamer_components.json`, as `robodreamer-make-demos` writes it) is written for the merged tasks. The
shipped fourth world-model stage trains on detour demonstrations merged with push demonstrations
(`world_model_push_stage_cpu.sh`, session 23).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def merge_demos(out: Path, roots: list[Path]) -> Path:
    """Merge the LeRobotDatasets at `roots` into a new one at `out` (which must not exist). Returns `out`."""
    import pandas as pd
    from lerobot.datasets.aggregate import aggregate_datasets

    from lerobot_robodreamer.dataset_meta import write_components_file

    if len(roots) < 2:
        raise ValueError(f"merge_demos needs at least two dataset roots to merge, got {[str(r) for r in roots]}.")
    missing = [str(r) for r in roots if not (r / "meta" / "info.json").is_file()]
    if missing:
        raise FileNotFoundError(f"Not LeRobotDataset roots (no meta/info.json): {missing}.")
    if out.exists():
        raise FileExistsError(f"Output {out} exists: choose a new folder, so that nothing already written is touched.")
    aggregate_datasets([f"local/part{k}" for k in range(len(roots))], "local/robodreamer_tabletop", roots=roots,
                       aggr_root=out)
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")  # LeRobot v3: the task strings are its index
    write_components_file(out, list(tasks.index))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=Path, help="the merged dataset's root (must not exist)")
    parser.add_argument("roots", type=Path, nargs="+", help="the dataset roots to merge, in order")
    parser.add_argument("--statistics-from", type=Path, default=None, metavar="CHECKPOINT",
                        help="give the merged dataset this checkpoint's state and action statistics, for an IDM stage "
                             "that continues it (checkpoint_files.pin_dataset_statistics)")
    args = parser.parse_args(argv)
    out = merge_demos(args.output, args.roots)
    if args.statistics_from is not None:
        import sys

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from checkpoint_files import pin_dataset_statistics

        pin_dataset_statistics(out, args.statistics_from)
    print(f"merged {len(args.roots)} datasets into {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
