"""The metadata of a TFDS dataset directory (``<data_dir>/<name>/<version>/``), read as plain JSON.

- ``dataset_info.json``: per split the `shardLengths` (records per shard) and `filepathTemplate`
  (``{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}``), which locate the shard files.
- ``features.json``: the feature spec, a tree of FeaturesDict / Dataset (the RLDS `steps`) / Tensor /
  Image / Text nodes. It is flattened here to the ``/``-joined keys the Example records use, each with
  its dtype and shape (per step for keys under a Dataset node).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from .errors import ConversionError

DEFAULT_TEMPLATE = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"


@dataclass(frozen=True)
class FeatureSpec:
    """One leaf of features.json. `shape` is per step when `per_step`; -1 marks an unknown dimension."""

    key: str
    kind: str  # "tensor" | "image" | "text" | another TFDS node name, kept for error messages
    dtype: str  # TFDS dtype name ("float32", "int64", "bool", "uint8", "string")
    shape: tuple[int, ...]
    per_step: bool
    encoding: str | None = None  # "jpeg"/"png" for images

    @property
    def size(self) -> int | None:
        """Values per step (per episode if not `per_step`); None if a dimension is unknown."""
        return None if any(d < 0 for d in self.shape) else math.prod(self.shape)


@dataclass(frozen=True)
class SplitInfo:
    name: str
    shard_lengths: tuple[int, ...]
    num_bytes: int
    filepath_template: str


@dataclass(frozen=True)
class TfdsDataset:
    """A TFDS dataset directory: its name, version, splits and flattened feature spec."""

    root: Path
    name: str
    version: str
    file_format: str
    splits: dict[str, SplitInfo]
    features: dict[str, FeatureSpec]

    def split(self, name: str) -> SplitInfo:
        if name not in self.splits:
            raise ConversionError(
                f"{self.root / 'dataset_info.json'} has no split {name!r}; it has {sorted(self.splits)}."
            )
        return self.splits[name]

    def shard_paths(self, split: str) -> list[Path]:
        """Paths of all shards of `split`, in shard order; raises ConversionError naming a missing one."""
        return [self.shard_path(split, index) for index in range(len(self.split(split).shard_lengths))]

    def shard_path(self, split: str, index: int) -> Path:
        """Path of shard `index` of `split`, from the filepathTemplate; raises ConversionError if it is missing."""
        info = self.split(split)
        num_shards = len(info.shard_lengths)
        filename = info.filepath_template.format(
            DATASET=self.name,
            SPLIT=split,
            FILEFORMAT=self.file_format,
            SHARD_INDEX=index,
            NUM_SHARDS=num_shards,
            SHARD_X_OF_Y=f"{index:05d}-of-{num_shards:05d}",
        )
        path = self.root / filename
        if not path.is_file():
            raise ConversionError(
                f"Shard {index} of split {split!r} is missing: expected {path} "
                f"(from filepathTemplate {info.filepath_template!r} in dataset_info.json)."
            )
        return path

    def feature(self, key: str) -> FeatureSpec:
        if key not in self.features:
            raise ConversionError(
                f"{self.root / 'features.json'} declares no feature {key!r}; expected one for the mapping. "
                f"Step features it has: {sorted(k for k, f in self.features.items() if f.per_step)}."
            )
        return self.features[key]


def load_tfds_dataset(root: str | Path) -> TfdsDataset:
    """Read `root`/dataset_info.json and `root`/features.json. Raises ConversionError with the path on any problem."""
    root = Path(root)
    if not root.is_dir():
        raise ConversionError(
            f"Input directory {root} does not exist; expected a TFDS dataset directory such as "
            f".../fractal20220817_data/0.1.0 holding dataset_info.json, features.json and the shards."
        )
    info = _read_json(root / "dataset_info.json")
    features_json = _read_json(root / "features.json")
    file_format = info.get("fileFormat", "tfrecord")
    if file_format != "tfrecord":
        raise ConversionError(
            f"{root / 'dataset_info.json'}: fileFormat is {file_format!r}; only 'tfrecord' is supported."
        )
    splits = {}
    for split in info.get("splits", []):
        if "shardLengths" not in split:
            raise ConversionError(f"{root / 'dataset_info.json'}: split {split.get('name')!r} has no shardLengths.")
        splits[split["name"]] = SplitInfo(
            name=split["name"],
            shard_lengths=tuple(int(n) for n in split["shardLengths"]),
            num_bytes=int(split.get("numBytes", 0)),
            filepath_template=split.get("filepathTemplate", DEFAULT_TEMPLATE),
        )
    features: dict[str, FeatureSpec] = {}
    _flatten(features_json, prefix="", per_step=False, out=features)
    return TfdsDataset(
        root=root,
        name=info.get("name", root.parent.name),
        version=info.get("version", root.name),
        file_format=file_format,
        splits=splits,
        features=features,
    )


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise ConversionError(
            f"{path} not found: {path.parent} is not a TFDS dataset directory (expected dataset_info.json and "
            f"features.json as written by tensorflow_datasets, e.g. in .../fractal20220817_data/0.1.0)."
        )
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ConversionError(f"{path} is not valid JSON: {e}") from e


def _flatten(node: dict, prefix: str, per_step: bool, out: dict[str, FeatureSpec]) -> None:
    """Walk a features.json node, adding one FeatureSpec per leaf under its ``/``-joined key."""
    if "featuresDict" in node:
        for name, child in node["featuresDict"]["features"].items():
            _flatten(child, f"{prefix}{name}/", per_step, out)
        return
    if "sequence" in node:  # an RLDS `steps` Dataset: its leaves hold one value per step
        _flatten(node["sequence"]["feature"], prefix, True, out)
        return
    key = prefix.rstrip("/")
    if "tensor" in node:
        spec = node["tensor"]
        out[key] = FeatureSpec(key, "tensor", spec["dtype"], _shape(spec), per_step, spec.get("encoding"))
    elif "image" in node:
        spec = node["image"]
        out[key] = FeatureSpec(
            key, "image", spec.get("dtype", "uint8"), _shape(spec), per_step, spec.get("encodingFormat")
        )
    elif "text" in node:
        out[key] = FeatureSpec(key, "text", "string", (), per_step)
    else:
        kind = node.get("pythonClassName", "unknown").rsplit(".", 1)[-1]
        out[key] = FeatureSpec(key, kind, "unknown", (-1,), per_step)


def _shape(spec: dict) -> tuple[int, ...]:
    return tuple(int(d) for d in spec.get("shape", {}).get("dimensions", []))
