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

_TFDS = "tensorflow_datasets.core.features."


def tensor_spec(dtype: str, *shape: int) -> dict:
    """A features.json Tensor node (per-step shape `shape`; none for a scalar)."""
    shape_json = {"dimensions": [str(d) for d in shape]}
    return {
        "pythonClassName": _TFDS + "tensor_feature.Tensor",
        "tensor": {"dtype": dtype, "encoding": "none", "shape": shape_json},
    }


def image_spec(shape: tuple[int, int, int], encoding: str = "jpeg") -> dict:
    shape_json = {"dimensions": [str(d) for d in shape]}
    return {
        "pythonClassName": _TFDS + "image_feature.Image",
        "image": {"dtype": "uint8", "encodingFormat": encoding, "shape": shape_json},
    }


def text_spec() -> dict:
    return {"pythonClassName": _TFDS + "text_feature.Text", "text": {}}


def features_json(leaves: Mapping[str, dict]) -> dict:
    """The features.json tree of flattened keys -> leaf specs; the top-level ``steps`` becomes an RLDS
    Dataset (one value per step), everything else nests as FeaturesDicts.

    >>> features_json({"steps/observation/image": image_spec((256, 320, 3)), "steps/action": tensor_spec("float32", 7)})
    """
    tree: dict = {}
    for key, leaf in leaves.items():
        *parents, name = key.split("/")
        node = tree
        for parent in parents:
            node = node.setdefault(parent, {})
        node[name] = leaf

    def build(node: dict, top: bool = False) -> dict:
        children = {k: (build(v) if "pythonClassName" not in v else v) for k, v in node.items()}
        if top and "steps" in children:
            step = children["steps"]
            children["steps"] = {
                "pythonClassName": _TFDS + "dataset_feature.Dataset",
                "sequence": {"feature": step, "length": "-1"},
            }
        return {"pythonClassName": _TFDS + "features_dict.FeaturesDict", "featuresDict": {"features": children}}

    return build(tree, top=True)


def rt1_features_json(image_shape: tuple[int, int, int] = (256, 320, 3)) -> dict:
    """A features.json holding the RT-1 step features the `rt1` mapping reads (a subset of the real spec)."""
    return features_json(
        {
            "steps/observation/image": image_spec(image_shape),
            "steps/observation/natural_language_instruction": text_spec(),
            "steps/observation/base_pose_tool_reached": tensor_spec("float32", 7),
            "steps/observation/gripper_closed": tensor_spec("float32", 1),
            "steps/action/world_vector": tensor_spec("float32", 3),
            "steps/action/rotation_delta": tensor_spec("float32", 3),
            "steps/action/gripper_closedness_action": tensor_spec("float32", 1),
            "steps/is_first": tensor_spec("bool"),
        }
    )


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
