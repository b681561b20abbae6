"""The RT-1 conversion as datatrove pipeline steps, to spread shards over many machines (Slurm).

The same parts as `robodreamer-convert-rt1` (one temporary LeRobotDataset per shard, with completion
markers, under OUTPUT/.partial), so both front ends resume each other's work. Two executors, as LeRobot's
``examples/port_datasets`` do: `ConvertShards` with N tasks (task r converts shards r, r+N, ...), then
`MergeParts` with one task, started once every conversion task has completed::

    python -m lerobot_robodreamer_converters.datatrove_step --input .../fractal20220817_data/0.1.0 \
        --output /shared/rt1_lerobot --repo-id user/rt1 --tasks 256 --slurm --partition cpu --logs-dir /shared/logs

OUTPUT must be on a filesystem every node sees. datatrove is an optional dependency:
``pip install -e ".[datatrove]"``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

try:
    from datatrove.executor import LocalPipelineExecutor
    from datatrove.pipeline.base import PipelineStep
except ImportError as e:  # only this front end needs it; the CLI converter never imports this module
    raise ImportError(
        'The datatrove front end of the RT-1 converter needs datatrove: pip install -e ".[datatrove]" '
        "(or pip install datatrove). For one machine, robodreamer-convert-rt1 --workers N needs nothing extra."
    ) from e

from .convert_rt1 import ConversionOptions, build_parser, is_finished_dataset, merge_parts, prepare
from .parts import PartPlan, PartSettings, convert_part, read_part_result


class ConvertShards(PipelineStep):
    """Task `rank` of `world_size` converts every `world_size`-th shard not already complete."""

    name = "RT-1 shards -> LeRobot parts"
    type = "CONVERT"

    def __init__(self, plans: Sequence[PartPlan], settings: PartSettings):
        super().__init__()
        self.plans, self.settings = list(plans), settings  # dataclasses: pickled to every task (to disk for Slurm)

    def run(self, data=None, rank: int = 0, world_size: int = 1):
        import datasets

        datasets.disable_progress_bars()
        settings = self.settings
        if not Path(settings.work_dir).is_dir():  # resumed after the merge already published everything
            return data
        for plan in self.plans[rank::world_size]:
            result = read_part_result(settings.work_dir, plan.index) or convert_part(plan, settings)
            self.stat_update("episodes", value=result.episodes)
            self.stat_update("episodes_skipped", value=result.episodes_skipped)
        return data


class MergeParts(PipelineStep):
    """One task: aggregate every part into OUTPUT with LeRobot's `aggregate_datasets`, then publish."""

    name = "merge LeRobot parts"
    type = "MERGE"

    def __init__(self, plans: Sequence[PartPlan], settings: PartSettings, output: Path):
        super().__init__()
        self.plans, self.settings, self.output = list(plans), settings, str(output)

    def run(self, data=None, rank: int = 0, world_size: int = 1):
        if rank != 0 or is_finished_dataset(Path(self.output)):
            return data
        settings, plans = self.settings, self.plans
        results = [read_part_result(settings.work_dir, p.index) for p in plans]
        missing = [p.shard for p, r in zip(plans, results, strict=True) if r is None]
        if missing:
            raise RuntimeError(f"Cannot merge: {len(missing)} shards have no complete part, e.g. {missing[:3]}.")
        report = merge_parts(plans, results, settings, Path(self.output))
        print(report.summary())
        return data


def make_executors(options: ConversionOptions, tasks: int, logs_dir: Path, slurm: bool = False, **slurm_kwargs):
    """The conversion and merge executors (the merge depends on the conversion). Call `.run()` on the last."""
    plans, settings = prepare(options)
    convert_step, merge_step = ConvertShards(plans, settings), MergeParts(plans, settings, options.output)
    tasks = max(1, min(tasks, len(plans)))
    if not slurm:
        convert = LocalPipelineExecutor(
            [convert_step], tasks=tasks, workers=options.workers, logging_dir=str(logs_dir / "convert")
        )
        merge = LocalPipelineExecutor(
            [merge_step], tasks=1, workers=1, logging_dir=str(logs_dir / "merge"), depends=convert
        )
        return convert, merge
    from datatrove.executor.slurm import SlurmPipelineExecutor

    common = {"time": slurm_kwargs.pop("time", "08:00:00"), "partition": slurm_kwargs.pop("partition")}
    convert = SlurmPipelineExecutor(
        [convert_step],
        tasks=tasks,
        logging_dir=str(logs_dir / "convert"),
        job_name="rt1_convert",
        **common,
        **slurm_kwargs,
    )
    merge = SlurmPipelineExecutor(
        [merge_step],
        tasks=1,
        logging_dir=str(logs_dir / "merge"),
        job_name="rt1_merge",
        depends=convert,
        **common,
        cpus_per_task=slurm_kwargs.get("cpus_per_task", 1),
        mem_per_cpu_gb=slurm_kwargs.get("mem_per_cpu_gb", 2),
    )
    return convert, merge


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    parser.prog = "python -m lerobot_robodreamer_converters.datatrove_step"
    parser.add_argument("--tasks", type=int, default=1, help="datatrove tasks (shards are dealt round-robin to them).")
    parser.add_argument("--logs-dir", type=Path, required=True, help="datatrove logging/completion folder.")
    parser.add_argument("--slurm", action="store_true", help="Submit Slurm array jobs instead of running locally.")
    parser.add_argument("--partition", help="Slurm partition (CPU nodes suffice).")
    parser.add_argument("--time", default="08:00:00", help="Slurm time limit per task.")
    parser.add_argument("--cpus-per-task", type=int, default=4)
    parser.add_argument("--mem-per-cpu-gb", type=int, default=2)
    args = vars(parser.parse_args(argv))
    executor_args = {k: args.pop(k) for k in ("tasks", "logs_dir", "slurm")}
    slurm_args = {k: args.pop(k) for k in ("partition", "time", "cpus_per_task", "mem_per_cpu_gb")}
    if executor_args["slurm"] and not slurm_args["partition"]:
        parser.error("--slurm needs --partition")
    if args["push_to_hub"]:  # on Slurm, run() only submits: nothing is finished to push when it returns
        parser.error(
            "--push-to-hub: once the merge job is done, run robodreamer-convert-rt1 with the same options "
            "and --resume --push-to-hub."
        )
    options = ConversionOptions(**args)
    _, merge = make_executors(options, **executor_args, **(slurm_args if executor_args["slurm"] else {}))
    merge.run()  # runs (or submits) the conversion first: `depends`
    return 0


if __name__ == "__main__":
    sys.exit(main())
