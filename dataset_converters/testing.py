"""Writers for small TFDS/RLDS datasets: test fixtures, benchmarks, and a way to try a mapping on
hand-made episodes. Output is what `tensorflow_datasets` writes (dataset_info.json, features.json,
TFRecord shards of `tf.train.Example` episodes), produced without TensorFlow.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from .example_proto import make_example
from .tfds_metadata import load_tfds_dataset
from .tfrecord import iter_records, write_tfrecord

_TENSOR = "tensorflow_datasets.core.features.tensor_feature.Tensor"


def _tensor(dtype: str, *shape: int) -> dict:
    return {
        "pythonClassName": _TENSOR,
        "tensor": {"dtype": dtype, "encoding": "none", "shape": {"dimensions": [str(d) for d in shape]}},
    }


def _features_dict(features: dict) -> dict:
    return {
        "pythonClassName": "tensorflow_datasets.core.features.features_dict.FeaturesDict",
        "featuresDict": {"features": features},
    }


def rt1_features_json(image_shape: tuple[int, int, int] = (256, 320, 3)) -> dict:
    """A features.json holding the RT-1 step features the `rt1` mapping reads (a subset of the real spec)."""
    observation = {
        "image": {
            "pythonClassName": "tensorflow_datasets.core.features.image_feature.Image",
            "image": {
                "dtype": "uint8",
                "encodingFormat": "jpeg",
                "shape": {"dimensions": [str(d) for d in image_shape]},
            },
        },
        "natural_language_instruction": {
            "pythonClassName": "tensorflow_datasets.core.features.text_feature.Text",
            "text": {},
        },
        "base_pose_tool_reached": _tensor("float32", 7),
        "gripper_closed": _tensor("float32", 1),
    }
    action = {
        "world_vector": _tensor("float32", 3),
        "rotation_delta": _tensor("float32", 3),
        "gripper_closedness_action": _tensor("float32", 1),
    }
    step = _features_dict(
        {"observation": _features_dict(observation), "action": _features_dict(action), "is_first": _tensor("bool")}
    )
    steps = {
        "pythonClassName": "tensorflow_datasets.core.features.dataset_feature.Dataset",
        "sequence": {"feature": step, "length": "-1"},
    }
    return _features_dict({"steps": steps})


def make_rt1_episode(
    num_steps: int, instruction: str, image_shape: tuple[int, int, int] = (256, 320, 3), seed: int = 0
) -> dict[str, np.ndarray | list]:
    """Feature dict of one RT-1-style episode (pass to `make_example`): smooth random JPEG frames, random floats,
    a gripper closed once halfway (relative command +1 at one step)."""
    rng = np.random.default_rng(seed)
    height, width, _ = image_shape
    jpegs = []
    for _ in range(num_steps):
        # Low-frequency content, so JPEG artefacts stay small and a decoded frame is recognisable.
        small = rng.integers(0, 256, size=(4, 4, 3), dtype=np.uint8)
        frame = cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)
        ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert ok
        jpegs.append(buf.tobytes())
    gripper_command = np.zeros(num_steps, np.float32)
    gripper_command[num_steps // 2] = 1.0
    return {
        "steps/observation/image": jpegs,
        "steps/observation/natural_language_instruction": [instruction.encode()] * num_steps,
        "steps/observation/base_pose_tool_reached": rng.normal(size=(num_steps, 7)).astype(np.float32),
        "steps/observation/gripper_closed": (np.arange(num_steps) > num_steps // 2).astype(np.float32)[:, None],
        "steps/action/world_vector": rng.normal(size=(num_steps, 3)).astype(np.float32),
        "steps/action/rotation_delta": rng.normal(size=(num_steps, 3)).astype(np.float32),
        "steps/action/gripper_closedness_action": gripper_command[:, None],
        "steps/is_first": (np.arange(num_steps) == 0).astype(np.int64),
    }


def write_tfds_dataset(
    root: str | Path,
    shards: Sequence[Iterable[bytes | Mapping]],
    features: dict | None = None,
    name: str = "fractal20220817_data",
    split: str = "train",
) -> Path:
    """Write a TFDS dataset directory at `root`: one TFRecord shard per entry of `shards`, each an iterable of
    records (serialized bytes, or a feature dict for `make_example`), consumed lazily. Returns `root`."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    num_bytes, shard_lengths = 0, []
    for index, records in enumerate(shards):
        path = root / f"{name}-{split}.tfrecord-{index:05d}-of-{len(shards):05d}"
        shard_lengths.append(write_tfrecord(path, (r if isinstance(r, bytes) else make_example(r) for r in records)))
        num_bytes += path.stat().st_size
    info = {
        "name": name,
        "version": root.name,
        "fileFormat": "tfrecord",
        "splits": [
            {
                "name": split,
                "filepathTemplate": "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}",
                "numBytes": str(num_bytes),
                "shardLengths": [str(n) for n in shard_lengths],
            }
        ],
    }
    (root / "dataset_info.json").write_text(json.dumps(info, indent=2))
    (root / "features.json").write_text(json.dumps(features or rt1_features_json(), indent=1))
    return root


def replicate_tfds_dataset(source: str | Path, target: str | Path, num_shards: int, episodes_per_shard: int) -> Path:
    """A bigger copy of the TFDS dataset `source`: its records, cycled, dealt into `num_shards` shards of
    `episodes_per_shard` records each, streamed (one record in memory at a time). For benchmarks."""
    dataset = load_tfds_dataset(source)
    split = next(iter(dataset.splits))
    shard_paths = dataset.shard_paths(split)

    def cycled_records():
        while True:
            for path in shard_paths:
                yield from iter_records(path)

    records = cycled_records()
    shards = [itertools.islice(records, episodes_per_shard) for _ in range(num_shards)]
    features = json.loads((Path(source) / "features.json").read_text())
    return write_tfds_dataset(target, shards, features=features, name=dataset.name, split=split)
