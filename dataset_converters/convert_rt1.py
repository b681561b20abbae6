"""`robodreamer-convert-rt1`: RT-1 (Open X-Embodiment RLDS, TFDS TFRecord form) -> one LeRobotDataset v3.

Pipeline, and the on-disk states it goes through (OUTPUT is `--output`)::

    prepare   check OUTPUT, write OUTPUT/.partial/plan.json          (refuse a foreign or finished OUTPUT)
    parts     shard i -> OUTPUT/.partial/part-i/ + part-i.done.json   (`--workers` processes; see parts.py)
    merge     parts -> OUTPUT/.partial/merged/ with LeRobot's aggregate_datasets, + components side file
    publish   move merged/{data,videos,...} into OUTPUT, meta/ last, then delete .partial

OUTPUT only looks like a dataset (has meta/info.json) once every episode is in it. `--resume` picks
up at the first incomplete state: complete parts are reused, incomplete ones redone whole.
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing
import os
import queue
import shutil
import sys
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

from .errors import ConversionError
from .mapping import MAPPINGS, RLDSMapping, get_mapping
from .parts import PartPlan, PartResult, PartSettings, convert_part, part_root, read_part_result, write_json_atomic
from .tfds_metadata import TfdsDataset, load_tfds_dataset

logger = logging.getLogger(__name__)

WORK_DIR = ".partial"
REPORT_FILE = "meta/robodreamer_conversion.json"


@dataclass
class ConversionOptions:
    """The CLI's options. `image_size` (H, W) None: the mapping's default; `max_episodes` counts source records."""

    input: Path
    output: Path
    repo_id: str
    mapping: str | RLDSMapping = "rt1"  # a registered name, or a mapping object
    max_episodes: int | None = None
    workers: int = 1
    resume: bool = False
    overwrite: bool = False
    image_size: tuple[int, int] | None = None
    use_videos: bool = True
    skip_bad_episodes: bool = False
    push_to_hub: bool = False


@dataclass
class ConversionReport:
    output: str
    episodes: int
    frames: int
    episodes_skipped: int
    skipped: list[dict] = field(default_factory=list)
    seconds: float = 0.0  # whole run; of which:
    seconds_merge: float = 0.0  # aggregate_datasets + publish (it copies every part once)
    input_bytes: int = 0

    def summary(self) -> str:
        lines = [
            f"Wrote {self.episodes} episodes ({self.frames} frames) to {self.output} in {self.seconds:.1f} s "
            f"(merge {self.seconds_merge:.1f} s)."
        ]
        if self.skipped:
            lines.append(self.faults())
        return "\n".join(lines)

    def faults(self) -> str:
        lines = [f"Skipped {self.episodes_skipped} bad episodes ({len(self.skipped)} faults):"]
        lines += [f"  {s['shard']}: record {s['record_index']}: {s['key']}: {s['reason']}" for s in self.skipped]
        return "\n".join(lines)


# ---- prepare --------------------------------------------------------------------------------------------


def plan_parts(dataset: TfdsDataset, split: str, max_episodes: int | None) -> list[PartPlan]:
    """One part per shard, in shard order; with `max_episodes`, the first records up to that many."""
    plans, budget = [], max_episodes if max_episodes is not None else float("inf")
    for index, length in enumerate(dataset.split(split).shard_lengths):
        take = int(min(length, budget))
        if take <= 0:
            break
        path = dataset.shard_path(split, index)  # only planned shards must exist: a partial download converts
        plans.append(PartPlan(index=index, shard=str(path), num_records=take, num_bytes=path.stat().st_size))
        budget -= take
    return plans


def is_finished_dataset(output: Path) -> bool:
    return (output / "meta" / "info.json").is_file() and not (output / WORK_DIR).exists()


# What this converter (or LeRobot's writer) puts in OUTPUT; --overwrite deletes nothing else.
_OUR_ENTRIES = {"meta", "data", "videos", "images", WORK_DIR}


def prepare(options: ConversionOptions) -> tuple[list[PartPlan], PartSettings]:
    """Validate the input, claim OUTPUT (or find the conversion to resume there) and write the plan."""
    from .episode import EpisodeDecoder

    # The input and mapping are checked before OUTPUT is touched, so a typo in --input deletes nothing.
    mapping = options.mapping if isinstance(options.mapping, RLDSMapping) else get_mapping(options.mapping)
    dataset = load_tfds_dataset(options.input)
    EpisodeDecoder(mapping, dataset, options.image_size)
    plans = plan_parts(dataset, mapping.split, options.max_episodes)
    if not plans:
        raise ConversionError(f"{options.input}: split {mapping.split!r} has no records to convert.")
    _claim_output(options)
    work = options.output / WORK_DIR
    settings = PartSettings(
        input_dir=str(options.input.resolve()),
        mapping=mapping,
        repo_id=options.repo_id,
        work_dir=str(work),
        image_size=tuple(options.image_size) if options.image_size else None,
        use_videos=options.use_videos,
        skip_bad_episodes=options.skip_bad_episodes,
    )
    if not is_finished_dataset(options.output):
        _check_or_write_plan(work / "plan.json", plans, settings)
    return plans, settings


def _claim_output(options: ConversionOptions) -> None:
    """Empty or absent OUTPUT: fine. Otherwise --overwrite deletes it, --resume needs our work in it."""
    output = options.output
    if not output.exists() or not any(output.iterdir()):
        return
    if options.overwrite:
        foreign = sorted(p.name for p in output.iterdir() if p.name not in _OUR_ENTRIES)
        if foreign:
            raise ConversionError(
                f"--overwrite: refusing to delete {output}: it holds {foreign[:5]}, which a conversion does not "
                f"write. Point --output at a new folder or empty this one yourself."
            )
        shutil.rmtree(output)
    elif not options.resume:
        what = "a finished dataset" if is_finished_dataset(output) else "files"
        raise ConversionError(
            f"Output {output} already holds {what}. Pass --resume to continue an interrupted conversion "
            f"into it, or --overwrite to delete it and convert again."
        )
    elif not (output / WORK_DIR / "plan.json").is_file() and not (output / REPORT_FILE).is_file():
        raise ConversionError(
            f"--resume: {output} holds neither a conversion in progress ({WORK_DIR}/plan.json) nor a dataset "
            f"this converter finished ({REPORT_FILE}); pass --overwrite to replace it, or pick another --output."
        )


def _check_or_write_plan(plan_path: Path, plans: Sequence[PartPlan], settings: PartSettings) -> None:
    # Everything that decides the content of the parts: a resume with other values would mix two datasets.
    plan_record = {
        "input_dir": settings.input_dir,
        "mapping": asdict(settings.mapping),
        "repo_id": settings.repo_id,
        "image_size": list(settings.image_size) if settings.image_size else None,
        "use_videos": settings.use_videos,
        "parts": [asdict(p) for p in plans],
    }
    plan_record = json.loads(json.dumps(plan_record))  # tuples -> lists, as they will read back
    if not plan_path.is_file():
        plan_path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(plan_path, plan_record)
        return
    previous = json.loads(plan_path.read_text())
    changed = sorted(k for k in plan_record if previous.get(k) != plan_record[k])
    if changed:
        raise ConversionError(
            f"--resume: {plan_path.parent.parent} holds a conversion started with other settings "
            f"({', '.join(changed)} differ, see {plan_path}). Resume with the same options, or pass --overwrite."
        )


# ---- parts ----------------------------------------------------------------------------------------------

_progress_queue = None  # set in each worker process by _init_worker


def _init_worker(progress_queue) -> None:
    global _progress_queue
    _progress_queue = progress_queue
    import cv2

    cv2.setNumThreads(1)  # one process per core already; OpenCV's own threads would only contend


def _convert_part_in_worker(plan: PartPlan, settings: PartSettings) -> PartResult:
    return convert_part(plan, settings, on_episode=_progress_queue.put)


def run_parts(plans: Sequence[PartPlan], settings: PartSettings, workers: int) -> list[PartResult]:
    """Convert every part without a completion marker; return the results of all parts, in plan order."""
    todo = [p for p in plans if read_part_result(settings.work_dir, p.index) is None]
    done_episodes = sum(p.num_records for p in plans) - sum(p.num_records for p in todo)
    bar = tqdm(
        total=sum(p.num_records for p in plans),
        initial=done_episodes,
        unit="episode",
        desc="Converting",
        dynamic_ncols=True,
    )
    try:
        if workers <= 1 or len(todo) <= 1:
            for plan in todo:
                convert_part(plan, settings, on_episode=bar.update)
        else:
            _run_parts_in_pool(todo, settings, workers, bar)
    finally:
        bar.close()
    return [read_part_result(settings.work_dir, p.index) for p in plans]


def _run_parts_in_pool(todo: Sequence[PartPlan], settings: PartSettings, workers: int, bar: tqdm) -> None:
    # forkserver, not fork: the parent may hold threads (torch, tqdm), which fork does not copy safely. The
    # server imports LeRobot once and forks each worker from that, instead of every worker importing it again.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["lerobot.datasets.lerobot_dataset", "lerobot_robodreamer_converters.parts"])
    progress = context.Queue()
    with ProcessPoolExecutor(
        max_workers=min(workers, len(todo)), mp_context=context, initializer=_init_worker, initargs=(progress,)
    ) as pool:
        pending = {pool.submit(_convert_part_in_worker, plan, settings) for plan in todo}
        try:
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_EXCEPTION)
                _drain(progress, bar)
                for future in finished:
                    future.result()  # re-raises a worker's BadRecordError here, with its coordinates
        finally:
            for future in pending:
                future.cancel()
            _drain(progress, bar)


def _drain(progress, bar: tqdm) -> None:
    while True:
        try:
            bar.update(progress.get_nowait())
        except queue.Empty:
            return


# ---- merge and publish ----------------------------------------------------------------------------------


def merge_parts(
    plans: Sequence[PartPlan], results: Sequence[PartResult], settings: PartSettings, output: Path
) -> ConversionReport:
    """Aggregate the complete parts into `output` (via `.partial/merged`), write the side files, publish."""
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot_robodreamer.dataset_meta import write_components_file

    work = Path(settings.work_dir)
    merged, merged_marker = work / "merged", work / "merged.done.json"
    report = ConversionReport(
        output=str(output),
        episodes=sum(r.episodes for r in results),
        frames=sum(r.frames for r in results),
        episodes_skipped=sum(r.episodes_skipped for r in results),
        skipped=[s for r in results for s in r.skipped],
        input_bytes=sum(p.num_bytes for p in plans),
    )
    if not merged_marker.is_file():
        if merged.exists():
            shutil.rmtree(merged)
        nonempty = [r.index for r in results if r.episodes > 0]
        if not nonempty:
            raise ConversionError(f"No episode of {settings.input_dir} could be converted. {report.faults()}")
        aggregate_datasets(
            repo_ids=[f"{settings.repo_id}_part{i:05d}" for i in nonempty],
            aggr_repo_id=settings.repo_id,
            roots=[part_root(work, i) for i in nonempty],
            aggr_root=merged,
        )
        tasks = LeRobotDatasetMetadata(settings.repo_id, root=merged).tasks.index
        write_components_file(merged, tasks)
        counts = {k: v for k, v in asdict(report).items() if not k.startswith("seconds")}  # not known yet
        provenance = {"source": settings.input_dir, "mapping": asdict(settings.mapping), **counts}
        write_json_atomic(merged / REPORT_FILE, provenance)
        write_json_atomic(merged_marker, {"episodes": report.episodes})
    _publish(merged, output)
    shutil.rmtree(work)
    return report


def _publish(merged: Path, output: Path) -> None:
    """Move the merged dataset's top-level entries into `output`, `meta/` last: each move is an atomic
    rename, and LeRobot sees a dataset only once meta/info.json arrives. Safe to repeat after a crash."""
    for entry in sorted(merged.iterdir(), key=lambda p: p.name == "meta"):
        target = output / entry.name
        if target.exists():
            shutil.rmtree(target) if target.is_dir() else target.unlink()
        os.replace(entry, target)


# ---- entry points ---------------------------------------------------------------------------------------


def convert(options: ConversionOptions) -> ConversionReport:
    """Run (or resume) a whole conversion. Raises ConversionError / BadRecordError naming the bad input."""
    import datasets

    datasets.disable_progress_bars()  # one bar per episode from `datasets` would bury ours
    start = time.perf_counter()
    plans, settings = prepare(options)
    if is_finished_dataset(options.output):  # only reached with --resume: _claim_output refuses otherwise
        logger.info("%s already holds the finished conversion; nothing to do.", options.output)
        saved = json.loads((options.output / REPORT_FILE).read_text())
        report = ConversionReport(**{k: saved[k] for k in ConversionReport.__dataclass_fields__ if k in saved})
    else:
        results = run_parts(plans, settings, options.workers)
        merge_start = time.perf_counter()
        report = merge_parts(plans, results, settings, options.output)
        report.seconds_merge = time.perf_counter() - merge_start
        report.seconds = time.perf_counter() - start
    if options.push_to_hub:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        LeRobotDataset(options.repo_id, root=options.output).push_to_hub()
    return report


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robodreamer-convert-rt1",
        description="Convert RT-1 / Open X-Embodiment RLDS episodes (TFDS TFRecord shards) into a LeRobotDataset v3, "
        "with the parsed language components in meta/robodreamer_components.json. No TensorFlow needed.",
    )
    parser.add_argument(
        "--input", type=Path, required=True, help="TFDS dataset directory, e.g. .../fractal20220817_data/0.1.0"
    )
    parser.add_argument(
        "--output", type=Path, required=True, help="Folder of the LeRobotDataset to write (its root, holding meta/)."
    )
    parser.add_argument(
        "--repo-id", required=True, help="Dataset repo id, e.g. local/rt1 or user/rt1 (used by --push-to-hub)."
    )
    parser.add_argument(
        "--mapping",
        default="rt1",
        choices=sorted(MAPPINGS),
        help="Feature mapping of the source dataset (default: rt1). "
        + "; ".join(f"{name}: {m.description}" for name, m in sorted(MAPPINGS.items())),
    )
    parser.add_argument(
        "--max-episodes", type=int, default=None, help="Convert only the first N episodes (source records)."
    )
    parser.add_argument("--workers", type=int, default=1, help="Processes converting shards in parallel (default: 1).")
    parser.add_argument("--resume", action="store_true", help="Continue an interrupted conversion in --output.")
    parser.add_argument("--overwrite", action="store_true", help="Delete whatever --output holds first.")
    parser.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        metavar=("H", "W"),
        default=None,
        help="Resize frames to H x W (default: the mapping's; RT-1 keeps its 256 x 320).",
    )
    parser.add_argument(
        "--video",
        dest="use_videos",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="Store the camera as AV1 video (default) or, with --no-video, as PNG images in the parquet files.",
    )
    parser.add_argument(
        "--skip-bad-episodes",
        action="store_true",
        help="Skip (and report) episodes with a bad record instead of stopping.",
    )
    parser.add_argument(
        "--push-to-hub", action="store_true", help="Upload the finished dataset to the Hugging Face Hub as --repo-id."
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    options = ConversionOptions(**vars(args))
    if options.resume and options.overwrite:
        print("robodreamer-convert-rt1: --resume and --overwrite exclude each other.", file=sys.stderr)
        return 2
    if options.workers < 1:
        print(f"robodreamer-convert-rt1: --workers must be >= 1, got {options.workers}.", file=sys.stderr)
        return 2
    try:
        report = convert(options)
    except ConversionError as e:
        print(f"robodreamer-convert-rt1: error: {e}", file=sys.stderr)
        return 1
    print(report.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
