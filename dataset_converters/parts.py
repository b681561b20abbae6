"""One shard -> one temporary LeRobotDataset (a "part"), marked complete by a file written last.

Parts are the unit of parallelism and of resumption: each is written by one process into
``<work_dir>/part-<shard>/`` and only counts once ``<work_dir>/part-<shard>.done.json`` exists. That
marker is written atomically (temp file + rename) after `finalize()`, so a part interrupted at any point
has no marker and is redone from scratch on `--resume`: no episode can be kept twice or lost.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .errors import BadRecordError
from .mapping import RLDSMapping
from .tfrecord import read_records


@dataclass(frozen=True)
class PartPlan:
    """Convert the first `num_records` records of shard number `index` (file `shard`)."""

    index: int
    shard: str
    num_records: int
    num_bytes: int  # size of the shard file, for throughput


@dataclass(frozen=True)
class PartSettings:
    """What every part of one conversion shares (picklable: it travels to worker processes)."""

    input_dir: str
    mapping: RLDSMapping  # the object, not its name: a mapping registered at run time reaches the workers too
    repo_id: str
    work_dir: str
    image_size: tuple[int, int] | None
    use_videos: bool
    skip_bad_episodes: bool


@dataclass
class PartResult:
    """What a part holds; `skipped` has one dict per bad record: shard, record_index, key, reason, episodes_lost."""

    index: int
    episodes: int
    frames: int
    skipped: list[dict] = field(default_factory=list)

    @property
    def episodes_skipped(self) -> int:
        return sum(s["episodes_lost"] for s in self.skipped)


def part_root(work_dir: str | Path, index: int) -> Path:
    return Path(work_dir) / f"part-{index:05d}"


def _marker(work_dir: str | Path, index: int) -> Path:
    return Path(work_dir) / f"part-{index:05d}.done.json"


def read_part_result(work_dir: str | Path, index: int) -> PartResult | None:
    """The result of a completed part, None if the part is absent or incomplete."""
    marker = _marker(work_dir, index)
    if not marker.is_file():
        return None
    return PartResult(**json.loads(marker.read_text()))


def write_json_atomic(path: Path, payload: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    os.replace(tmp, path)  # atomic on POSIX: readers see the old file or the whole new one


def convert_part(plan: PartPlan, settings: PartSettings, on_episode: Callable[[int], None] | None = None) -> PartResult:
    """Convert one shard into `part_root(work_dir, plan.index)` and mark it complete.

    `on_episode(n)` is called after each episode read (converted or skipped), for progress bars.
    Raises `BadRecordError` on the first bad record unless `settings.skip_bad_episodes`.
    """
    # Imported here, not at module top: `--help` and input errors should not wait for torch and LeRobot.
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from .episode import EpisodeDecoder
    from .tfds_metadata import load_tfds_dataset

    on_episode = on_episode or (lambda n: None)
    root = part_root(settings.work_dir, plan.index)
    if root.exists():  # left by an interrupted attempt: LeRobotDataset.create needs a fresh folder
        shutil.rmtree(root)
    mapping = settings.mapping
    decoder = EpisodeDecoder(mapping, load_tfds_dataset(settings.input_dir), settings.image_size)
    dataset = LeRobotDataset.create(
        repo_id=f"{settings.repo_id}_part{plan.index:05d}",
        fps=mapping.fps,
        features=decoder.lerobot_features(settings.use_videos),
        root=root,
        robot_type=mapping.robot_type,
        use_videos=settings.use_videos,
        video_backend="pyav",  # only used for reading back; skips probing torchcodec, which needs system FFmpeg
    )
    result = PartResult(index=plan.index, episodes=0, frames=0)

    def skip_or_raise(error: BadRecordError) -> None:
        if not settings.skip_bad_episodes:
            raise error
        lost = 1 if error.shard_readable_after else plan.num_records - error.record_index
        result.skipped.append(
            {
                "shard": error.shard,
                "record_index": error.record_index,
                "key": error.key,
                "reason": error.reason,
                "episodes_lost": lost,
            }
        )
        on_episode(lost)

    records_seen = 0
    try:
        for record_index, payload in read_records(plan.shard):
            if record_index >= plan.num_records:
                break
            records_seen = record_index + 1
            try:
                if isinstance(payload, BadRecordError):
                    raise payload
                episode = decoder.decode(payload, plan.shard, record_index)
            except BadRecordError as error:
                skip_or_raise(error)
                if not error.shard_readable_after:
                    records_seen = plan.num_records  # the rest of the shard is accounted as lost
                    break
                continue
            for frame in episode.frames():
                dataset.add_frame(frame)
            dataset.save_episode()
            result.episodes += 1
            result.frames += len(episode)
            on_episode(1)
        if records_seen < plan.num_records:
            skip_or_raise(
                BadRecordError(
                    plan.shard,
                    records_seen,
                    "shardLengths",
                    f"shard ends after {records_seen} records; dataset_info.json promises at least {plan.num_records}",
                    shard_readable_after=False,
                )
            )
    finally:
        dataset.finalize()  # also on failure: closes the parquet writer; the part stays unmarked
    write_json_atomic(_marker(settings.work_dir, plan.index), asdict(result))
    return result
