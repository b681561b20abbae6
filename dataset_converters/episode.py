"""One RLDS episode record -> validated, decoded LeRobot frames.

An RLDS episode is one `tf.train.Example` whose step features are concatenated over its T steps
(``steps/action/world_vector`` holds 3*T floats). `EpisodeDecoder` checks every key the mapping needs
against features.json (kind, dtype, per-step shape) once, then each record against that spec, and
decodes everything before the first frame is handed to the writer: a bad episode is rejected whole,
never half-written.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from .errors import BadRecordError, ConversionError
from .example_proto import DecodeError, feature_kind, feature_values, parse_example
from .mapping import RLDSMapping, StepPart, absolute_gripper_target
from .tfds_metadata import FeatureSpec, TfdsDataset

CAMERA_KEY = f"{OBS_IMAGES}.image"


@dataclass
class Episode:
    """A decoded episode of T frames."""

    images: np.ndarray  # (T, H, W, 3) uint8 RGB
    state: np.ndarray  # (T, S) float32
    action: np.ndarray  # (T, A) float32
    tasks: list[str]  # (T,)

    def __len__(self) -> int:
        return len(self.tasks)

    def frames(self) -> Iterator[dict]:
        """Frames as `LeRobotDataset.add_frame` takes them."""
        for t in range(len(self)):
            yield {CAMERA_KEY: self.images[t], OBS_STATE: self.state[t], ACTION: self.action[t], "task": self.tasks[t]}


class EpisodeDecoder:
    """Decodes the episode records of `dataset` according to `mapping`, optionally resizing to `image_size` (H, W)."""

    def __init__(self, mapping: RLDSMapping, dataset: TfdsDataset, image_size: tuple[int, int] | None = None):
        if dataset.name != mapping.tfds_name:
            raise ConversionError(
                f"Mapping {mapping.name!r} is for TFDS dataset {mapping.tfds_name!r}, but {dataset.root} holds "
                f"{dataset.name!r}; pick the matching --mapping."
            )
        self.mapping = mapping
        self.image_spec = self._check_spec(dataset.feature(mapping.image_key), kind="image", dtype="uint8")
        if len(self.image_spec.shape) != 3 or self.image_spec.shape[2] != 3 or self.image_spec.size is None:
            raise ConversionError(
                f"features.json: {mapping.image_key} has shape {self.image_spec.shape}; expected (H, W, 3)."
            )
        self._check_spec(dataset.feature(mapping.instruction_key), kind="text", dtype="string")
        self.part_sizes: dict[str, int] = {}  # key -> values per step, from features.json
        for part in mapping.float_parts:
            spec = self._check_spec(dataset.feature(part.key), kind="tensor", dtype="float32")
            used = part.start + len(part.names)
            if spec.size is None or (spec.size != used if part.offset is None else spec.size < used):
                raise ConversionError(
                    f"features.json: {part.key} has per-step shape {spec.shape} ({spec.size} values), but mapping "
                    f"{mapping.name!r} names {len(part.names)} dimensions {part.names} (offset {part.offset})."
                )
            self.part_sizes[part.key] = spec.size
        source_hw = self.image_spec.shape[:2]
        self.image_size: tuple[int, int] = tuple(image_size or mapping.image_size or source_hw)

    @staticmethod
    def _check_spec(spec: FeatureSpec, kind: str, dtype: str) -> FeatureSpec:
        if spec.kind != kind or spec.dtype != dtype or not spec.per_step:
            raise ConversionError(
                f"features.json: {spec.key} is a {'per-step' if spec.per_step else 'per-episode'} {spec.kind} "
                f"of {spec.dtype}; expected a per-step {kind} of {dtype}."
            )
        return spec

    def lerobot_features(self, use_videos: bool) -> dict[str, dict]:
        """The `features` argument of `LeRobotDataset.create`."""
        height, width = self.image_size
        return {
            CAMERA_KEY: {
                "dtype": "video" if use_videos else "image",
                "shape": (height, width, 3),
                "names": ["height", "width", "channels"],
            },
            OBS_STATE: {
                "dtype": "float32",
                "shape": (len(self.mapping.state_names),),
                "names": self.mapping.state_names,
            },
            ACTION: {
                "dtype": "float32",
                "shape": (len(self.mapping.action_names),),
                "names": self.mapping.action_names,
            },
        }

    def decode(self, payload: bytes, shard: str | Path, record_index: int) -> Episode:
        """Parse, check and decode one record. Raises `BadRecordError(shard, record_index, key)`."""

        def bad(key: str, reason: str) -> BadRecordError:
            return BadRecordError(shard, record_index, key, reason)

        try:
            example = parse_example(payload)
        except DecodeError as e:
            raise bad("tf.train.Example", f"payload is not a serialized tf.train.Example ({e})") from e
        if len(example.features.feature) == 0:
            raise bad("tf.train.Example", "payload parses as a protobuf but holds no features; not an RLDS episode")

        mapping = self.mapping
        jpegs = self._values(example, mapping.image_key, "bytes_list", bad)
        num_steps = len(jpegs)
        if num_steps == 0:
            raise bad(mapping.image_key, "episode has no steps")

        def part_values(part: StepPart) -> np.ndarray:  # (T, len(part.names))
            values = self._values(example, part.key, "float_list", bad)
            size = self.part_sizes[part.key]
            if len(values) != num_steps * size:
                raise bad(part.key, f"{len(values)} values; expected shape ({num_steps}, {size}) for {num_steps} steps")
            return values.reshape(num_steps, size)[:, part.start : part.start + len(part.names)]

        state = np.concatenate([part_values(p) for p in mapping.state_parts], axis=1)
        action_parts = [part_values(p) for p in mapping.action_parts]
        if mapping.gripper_action is not None:
            gripper = part_values(mapping.gripper_action)[:, 0]
            action_parts.append(absolute_gripper_target(gripper, mapping.gripper_convention)[:, None])
        action = np.concatenate(action_parts, axis=1)

        instructions = self._values(example, mapping.instruction_key, "bytes_list", bad)
        if len(instructions) != num_steps:
            raise bad(mapping.instruction_key, f"{len(instructions)} strings; expected one per step ({num_steps})")
        try:
            tasks = [text.decode("utf-8") for text in instructions]
        except UnicodeDecodeError as e:
            raise bad(mapping.instruction_key, f"instruction is not UTF-8 ({e})") from e

        images = np.stack([self._decode_image(jpeg, t, bad) for t, jpeg in enumerate(jpegs)])
        return Episode(images=images, state=state.astype(np.float32), action=action.astype(np.float32), tasks=tasks)

    @staticmethod
    def _values(example, key: str, kind: str, bad) -> np.ndarray | list[bytes]:
        if key not in example.features.feature:
            raise bad(key, "feature missing from the record")
        actual = feature_kind(example, key)
        if actual != kind:
            raise bad(key, f"stored as {actual or 'an empty feature'}; expected {kind}")
        return feature_values(example, key)

    def _decode_image(self, jpeg: bytes, step: int, bad) -> np.ndarray:
        """JPEG bytes -> (H, W, 3) uint8 RGB at `self.image_size`."""
        bgr = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise bad(
                self.mapping.image_key,
                f"step {step}: image bytes cannot be decoded as {self.image_spec.encoding or 'an image'}",
            )
        if bgr.shape != self.image_spec.shape:
            raise bad(
                self.mapping.image_key,
                f"step {step}: decoded image has shape {bgr.shape}; features.json says {self.image_spec.shape}",
            )
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        height, width = self.image_size
        if (height, width) != rgb.shape[:2]:
            # INTER_AREA averages source pixels when shrinking (no aliasing); linear when enlarging.
            shrinking = height * width < rgb.shape[0] * rgb.shape[1]
            rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
        return rgb
