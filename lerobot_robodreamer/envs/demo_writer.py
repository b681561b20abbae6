"""Shards of demonstrations -> one LeRobotDataset v3, in time linear in the number of episodes.

``robodreamer-make-demos`` writes its episodes in resumable shards. LeRobot's own path (a complete
``LeRobotDataset`` per shard, merged with ``lerobot.datasets.aggregate.aggregate_datasets``) costs
time quadratic in the number of shards: for every shard the aggregate reads the whole growing data
file back and rewrites it (embedding every image row by row), and ``DatasetWriter.save_episode`` itself
spends about as long per episode as the simulation (a per-row ``datasets.map`` to embed the images,
and the PNGs reread from disk for the statistics).

Here a shard is a folder holding:

- ``data.parquet``: its frames in the data files' schema (``get_hf_features_from_features``), one row
  group per episode, with their final ``episode_index``, ``index`` and ``task_index`` (the task table
  is known in advance: the instructions in order of first appearance, as ``LeRobotDataset`` numbers
  them), and images as PNG bytes, encoded the way ``DatasetWriter`` does (compress level 6);
- ``episodes.parquet``: LeRobot's episode metadata row of each episode (``tasks``, ``length``, frame
  range, per-episode statistics from ``compute_episode_stats``); the file locations are placeholders
  until the merge (for video, ``to_timestamp`` holds the episode video's duration);
- for video, ``videos/<key>/episode-NNNNNN.mp4``: each episode encoded with ``encode_video_frames``
  from PNG frames, as ``DatasetWriter`` encodes it.

``merge_shards`` then reads each shard once and writes each output file once: the row groups are
copied into ``data/chunk-CCC/file-FFF.parquet`` (a new file when ``data_files_size_in_mb`` would be
exceeded), each video file is one ``concatenate_video_files`` call over its episodes, and ``info.json``,
``stats.json`` (running ``aggregate_stats``, as ``LeRobotDatasetMetadata.save_episode``), ``tasks.parquet``
and the episodes metadata are written at the end. The output is deterministic (a resumed run gives the
same bytes as an uninterrupted one) and matches what ``LeRobotDataset.create`` / ``save_episode`` write
for the same frames (tests/envs/test_tabletop_make_demos.py compares them).
"""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.configs import rgb_encoder_defaults
from lerobot.datasets.compute_stats import (
    DEFAULT_QUANTILES,
    aggregate_stats,
    auto_downsample_height_width,
    compute_episode_stats,
    get_feature_stats,
    sample_indices,
)
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.feature_utils import get_hf_features_from_features, validate_frame
from lerobot.datasets.image_writer import image_array_to_pil_image
from lerobot.datasets.io_utils import write_info, write_stats, write_tasks
from lerobot.datasets.utils import (
    DEFAULT_DATA_PATH,
    DEFAULT_EPISODES_PATH,
    DEFAULT_IMAGE_PATH,
    DEFAULT_VIDEO_PATH,
    IMAGE_FILE_PATTERN,
    update_chunk_file_indices,
)
from lerobot.datasets.video_utils import concatenate_video_files, encode_video_frames, get_video_duration_in_s
from lerobot.utils.constants import DEFAULT_FEATURES
from lerobot.utils.utils import flatten_dict

SHARD_DATA = "data.parquet"
SHARD_EPISODES = "episodes.parquet"
SHARD_STATS = "stats.npz"  # the per-episode statistics in their own dtypes (the parquet row holds float64)
PNG_COMPRESS_LEVEL = {"image": 6, "video": 1}  # DatasetWriter.add_frame's levels
MB = 1024**2


def all_features(features: dict) -> dict:
    """The dataset's features with LeRobot's default columns, in the order LeRobot stores them."""
    return {**features, **DEFAULT_FEATURES}


def task_table(tasks: list[str]) -> pd.DataFrame:
    return pd.DataFrame({"task_index": range(len(tasks))}, index=pd.Index(tasks, name="task"))


def shard_video_path(shard: Path, key: str, episode_index: int) -> Path:
    return shard / "videos" / key / f"episode-{episode_index:06d}.mp4"


def _png(image: np.ndarray, compress_level: int) -> bytes:
    buf = io.BytesIO()
    image_array_to_pil_image(image).save(buf, format="PNG", compress_level=compress_level)
    return buf.getvalue()


def _image_stats(images: np.ndarray) -> dict:
    """``compute_episode_stats`` of an image feature, from the (N, H, W, C) uint8 frames in memory
    (LeRobot samples the same frames from their lossless PNGs)."""
    chosen = sample_indices(len(images))
    sampled = np.stack([auto_downsample_height_width(images[i].transpose(2, 0, 1)) for i in chosen])
    stats = get_feature_stats(sampled, axis=(0, 2, 3), keepdims=True, quantile_list=DEFAULT_QUANTILES)
    return {k: v if k == "count" else np.squeeze(v / 255.0, axis=0) for k, v in stats.items()}


def _column(values: np.ndarray | list, type_: pa.DataType) -> pa.Array:
    if pa.types.is_fixed_size_list(type_):
        flat = pa.array(np.ascontiguousarray(values).reshape(-1), type=type_.value_type)
        return pa.FixedSizeListArray.from_arrays(flat, type=type_)
    if isinstance(values, np.ndarray) and values.ndim == 2 and values.shape[1] == 1:
        values = values.reshape(-1)  # LeRobot stores a shape-(1,) feature as a scalar column
    if isinstance(values, np.ndarray) and pa.types.is_floating(type_):
        values = values.astype(type_.to_pandas_dtype())  # LeRobot casts float64 timestamps the same way
    return pa.array(values, type=type_)


class ShardWriter:
    """Writes consecutive episodes (global indices from `first_episode` / `first_frame`) into `root`."""

    def __init__(self, root: Path, features: dict, fps: int, tasks: list[str], first_episode: int, first_frame: int):
        self.root, self.fps = Path(root), fps
        self.features = all_features(features)
        self.image_keys = [k for k, ft in self.features.items() if ft["dtype"] == "image"]
        self.video_keys = [k for k, ft in self.features.items() if ft["dtype"] == "video"]
        self.hf_schema = get_hf_features_from_features(self.features).arrow_schema
        self.task_index = {task: i for i, task in enumerate(tasks)}
        self.next_episode, self.next_frame = first_episode, first_frame
        self.rows: list[dict] = []
        self.stats: list[dict] = []
        self.root.mkdir(parents=True)
        self._pq = pq.ParquetWriter(self.root / SHARD_DATA, self.hf_schema, compression="snappy", use_dictionary=True)

    @property
    def num_frames(self) -> int:
        return sum(row["length"] for row in self.rows)

    def add_episode(self, frames: list[dict], task: str) -> None:
        """One episode: `frames` are dicts of the user features (no ``task``), all with instruction `task`."""
        for frame in frames:
            validate_frame({**frame, "task": task}, self.features)
        n, episode, first = len(frames), self.next_episode, self.next_frame
        user_keys = [k for k in self.features if k not in DEFAULT_FEATURES]
        values = {k: np.stack([f[k] for f in frames]) for k in user_keys}
        values |= {
            "timestamp": np.array([i / self.fps for i in range(n)]),
            "frame_index": np.arange(n),
            "episode_index": np.full(n, episode),
            "index": np.arange(first, first + n),
            "task_index": np.full(n, self.task_index[task]),
        }
        stats = {}
        for key in self.features:
            if key in self.image_keys or key in self.video_keys:
                stats[key] = _image_stats(values[key])
            else:
                stats[key] = compute_episode_stats({key: values[key]}, self.features)[key]

        columns = {}
        for field in self.hf_schema:
            if field.name in self.image_keys:
                level = PNG_COMPRESS_LEVEL["image"]
                data = [_png(img, level) for img in values[field.name]]
                names = [IMAGE_FILE_PATTERN.format(frame_index=i) for i in range(n)]
                columns[field.name] = pa.StructArray.from_arrays(
                    [pa.array(data, pa.binary()), pa.array(names, pa.string())], fields=list(field.type)
                )
            else:
                columns[field.name] = _column(values[field.name], field.type)
        self._pq.write_table(pa.table(columns, schema=self.hf_schema))  # one row group per episode

        row = {
            "episode_index": episode, "tasks": [task], "length": n,
            "data/chunk_index": 0, "data/file_index": 0, "dataset_from_index": first, "dataset_to_index": first + n,
        }  # fmt: skip
        for key in self.video_keys:
            duration = self._encode(key, episode, values[key])
            row |= {
                f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                f"videos/{key}/from_timestamp": 0.0, f"videos/{key}/to_timestamp": duration,
            }  # fmt: skip
        row |= flatten_dict({"stats": stats})
        self.stats.append(stats)
        row |= {"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
        self.rows.append(row)
        self.next_episode, self.next_frame = episode + 1, first + n

    def _encode(self, key: str, episode: int, images: np.ndarray) -> float:
        """Encode one episode's video as ``DatasetWriter`` does; returns its duration in seconds."""
        img_dir = (self.root / DEFAULT_IMAGE_PATH.format(image_key=key, episode_index=episode, frame_index=0)).parent
        img_dir.mkdir(parents=True)
        for i, img in enumerate(images):
            png = _png(img, PNG_COMPRESS_LEVEL["video"])
            (img_dir / IMAGE_FILE_PATTERN.format(frame_index=i)).write_bytes(png)
        path = shard_video_path(self.root, key, episode)
        path.parent.mkdir(parents=True, exist_ok=True)
        encode_video_frames(img_dir, path, self.fps, video_encoder=rgb_encoder_defaults(), overwrite=True)
        shutil.rmtree(img_dir)
        return float(get_video_duration_in_s(path))

    def close(self) -> None:
        self._pq.close()
        if not self.rows:
            raise ValueError(f"Shard {self.root} has no episodes.")
        # as LeRobotDatasetMetadata._flush_metadata_buffer builds its table
        combined = {k: [r[k].tolist() if isinstance(r[k], np.ndarray) else r[k] for r in self.rows]
                    for k in self.rows[0]}  # fmt: skip
        pq.write_table(pa.Table.from_pydict(combined), self.root / SHARD_EPISODES)
        flat = [flatten_dict(st) for st in self.stats]  # one array per statistic, stacked over the episodes
        np.savez(self.root / SHARD_STATS, **{k: np.stack([st[k] for st in flat]) for k in flat[0]})

    def abort(self) -> None:
        """Release the open file after an exception (the shard stays incomplete: a resume deletes it)."""
        self._pq.close()


def _shard_stats(shard: Path) -> list[dict]:
    """The per-episode statistics of a shard, in episode order, as ``compute_episode_stats`` returned them."""
    with np.load(shard / SHARD_STATS) as saved:
        stacked = {name: saved[name] for name in saved.files}
    episodes: list[dict] = [{} for _ in range(len(next(iter(stacked.values()))))]
    for name, values in stacked.items():
        key, stat = name.split("/", 1)
        for stats, value in zip(episodes, values, strict=True):
            stats.setdefault(key, {})[stat] = value
    return episodes


def merge_shards(
    shards: list[Path], root: Path, *, repo_id: str, fps: int, features: dict, robot_type: str, tasks: list[str],
    data_files_size_in_mb: float | None = None, video_files_size_in_mb: float | None = None,
) -> None:
    """Write the dataset at `root` (must not exist) from complete `shards`, in order; each shard is read once.
    The file size limits default to LeRobot's (100 MB of data, 200 MB of video per file)."""
    video_keys = [k for k, ft in features.items() if ft["dtype"] == "video"]
    meta = LeRobotDatasetMetadata.create(
        repo_id=repo_id, fps=fps, features=features, robot_type=robot_type, root=root, use_videos=bool(video_keys),
        data_files_size_in_mb=data_files_size_in_mb, video_files_size_in_mb=video_files_size_in_mb,
    )  # fmt: skip
    info = meta.info
    shard_episodes = [pq.read_table(s / SHARD_EPISODES) for s in shards]
    episodes = pa.concat_tables(shard_episodes)
    n_episodes = episodes.num_rows
    if episodes.column("episode_index").to_pylist() != list(range(n_episodes)):
        raise ValueError("The shards do not hold episodes 0, 1, ... in order.")

    # data: copy each episode's row group; a new file before one would pass data_files_size_in_mb
    data_loc = np.zeros((n_episodes, 2), dtype=np.int64)
    chunk, file, size, writer, episode = 0, 0, 0, None, 0
    try:
        for shard in shards:
            source = pq.ParquetFile(shard / SHARD_DATA)
            for g in range(source.num_row_groups):
                group = source.metadata.row_group(g)
                group_size = sum(group.column(c).total_compressed_size for c in range(group.num_columns))
                if writer is not None and size + group_size >= info.data_files_size_in_mb * MB:
                    writer.close()
                    writer, size = None, 0
                    chunk, file = update_chunk_file_indices(chunk, file, info.chunks_size)
                if writer is None:
                    path = root / DEFAULT_DATA_PATH.format(chunk_index=chunk, file_index=file)
                    path.parent.mkdir(parents=True, exist_ok=True)
                    writer = pq.ParquetWriter(path, source.schema_arrow, compression="snappy", use_dictionary=True)
                writer.write_table(source.read_row_group(g))
                data_loc[episode], size, episode = (chunk, file), size + group_size, episode + 1
    finally:
        if writer is not None:
            writer.close()
    if episode != n_episodes:
        raise ValueError(f"The shards hold {episode} episodes of data but {n_episodes} of metadata.")
    locations = {"data/chunk_index": data_loc[:, 0], "data/file_index": data_loc[:, 1]}

    # videos: one concatenation per output file, over its episodes' videos
    for key in video_keys:
        sources = [
            shard_video_path(s, key, e) for s, t in zip(shards, shard_episodes, strict=True)
            for e in t.column("episode_index").to_pylist()
        ]  # fmt: skip
        durations = episodes.column(f"videos/{key}/to_timestamp").to_numpy()
        loc, start = np.zeros((n_episodes, 2), dtype=np.int64), np.zeros(n_episodes)
        groups: list[list[int]] = [[]]
        chunk, file, size, offset = 0, 0, 0.0, 0.0
        for e, src in enumerate(sources):
            src_size = src.stat().st_size / MB
            if groups[-1] and size + src_size >= info.video_files_size_in_mb:
                chunk, file = update_chunk_file_indices(chunk, file, info.chunks_size)
                groups.append([])
                size, offset = 0.0, 0.0
            groups[-1].append(e)
            loc[e], start[e] = (chunk, file), offset
            size, offset = size + src_size, offset + durations[e]
        for group in groups:
            c, f = loc[group[0]]
            dst = root / DEFAULT_VIDEO_PATH.format(video_key=key, chunk_index=c, file_index=f)
            dst.parent.mkdir(parents=True, exist_ok=True)
            if len(group) == 1:
                shutil.copyfile(sources[group[0]], dst)
            else:
                concatenate_video_files([sources[e] for e in group], dst)
        meta.update_video_info(key, video_encoder=rgb_encoder_defaults())
        locations |= {
            f"videos/{key}/chunk_index": loc[:, 0], f"videos/{key}/file_index": loc[:, 1],
            f"videos/{key}/from_timestamp": start, f"videos/{key}/to_timestamp": start + durations,
        }  # fmt: skip
    for name, values in locations.items():
        i = episodes.schema.get_field_index(name)
        field = episodes.schema.field(i)
        episodes = episodes.set_column(i, field, pa.array(values, type=field.type))
    path = root / DEFAULT_EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(episodes, path, compression="snappy", use_dictionary=True)

    stats = None  # running aggregate, as LeRobotDatasetMetadata.save_episode keeps it
    for ep_stats in (st for shard in shards for st in _shard_stats(shard)):
        stats = ep_stats if stats is None else aggregate_stats([stats, ep_stats])
    order = all_features(features)
    write_stats({k: stats[k] for k in order if k in stats}, root)  # features order: stable across processes
    write_tasks(task_table(tasks), root)
    info.total_episodes, info.total_frames = n_episodes, sum(episodes.column("length").to_pylist())
    info.total_tasks, info.splits = len(tasks), {"train": f"0:{n_episodes}"}
    write_info(info, root)
