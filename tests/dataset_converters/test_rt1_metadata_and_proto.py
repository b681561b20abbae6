"""tf.train.Example messages, TFDS metadata (dataset_info.json, features.json) and the mapping layer."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_robodreamer_converters.errors import ConversionError
from lerobot_robodreamer_converters.example_proto import (
    DecodeError,
    feature_kind,
    feature_values,
    make_example,
    parse_example,
)
from lerobot_robodreamer_converters.mapping import (
    RT1,
    RLDSMapping,
    StepPart,
    absolute_gripper_target,
    get_mapping,
    register_mapping,
)
from lerobot_robodreamer_converters.tfds_metadata import load_tfds_dataset


def test_example_round_trip_keeps_kinds_and_values():
    floats = np.arange(6, dtype=np.float32).reshape(2, 3) / 7
    payload = make_example({"f": floats, "i": [1, 0, 5], "b": [b"\xffjpeg", "text"]})
    example = parse_example(payload)
    assert [feature_kind(example, k) for k in "fib"] == ["float_list", "int64_list", "bytes_list"]
    np.testing.assert_array_equal(feature_values(example, "f"), floats.reshape(-1))
    assert feature_values(example, "i").dtype == np.int64
    assert feature_values(example, "b") == [b"\xffjpeg", b"text"]
    assert feature_kind(example, "absent") is None
    with pytest.raises(KeyError):
        feature_values(example, "absent")


def test_text_is_not_an_example():
    with pytest.raises(DecodeError):
        parse_example(b"this is not a tf.train.Example")


def test_sample_metadata(rt1_sample):
    dataset = load_tfds_dataset(rt1_sample)
    assert (dataset.name, dataset.version) == ("fractal20220817_data", "0.1.0")
    assert dataset.split("train").shard_lengths == (3,)
    (shard,) = dataset.shard_paths("train")
    assert shard.name == "fractal20220817_data-train.tfrecord-00000-of-00001"
    image = dataset.feature("steps/observation/image")
    assert (image.kind, image.shape, image.encoding, image.per_step) == ("image", (256, 320, 3), "jpeg", True)
    assert dataset.feature("steps/observation/orientation_box").shape == (2, 3)
    assert dataset.feature("steps/action/terminate_episode").dtype == "int32"
    assert not dataset.feature("attributes/task_family_name").per_step


def test_missing_input_dir_and_metadata_are_named(tmp_path):
    with pytest.raises(ConversionError, match=r"does not exist.*TFDS dataset directory"):
        load_tfds_dataset(tmp_path / "nowhere")
    with pytest.raises(ConversionError, match=r"dataset_info\.json not found"):
        load_tfds_dataset(tmp_path)


def test_missing_shard_is_named(rt1_sample, tmp_path):
    copy = tmp_path / "fractal20220817_data" / "0.1.0"
    copy.mkdir(parents=True)
    for name in ("dataset_info.json", "features.json"):
        (copy / name).write_text((rt1_sample / name).read_text())
    with pytest.raises(ConversionError, match=r"Shard 0 .* missing: expected .*-train\.tfrecord-00000-of-00001"):
        load_tfds_dataset(copy).shard_paths("train")


def test_unknown_feature_is_named(rt1_sample):
    with pytest.raises(ConversionError, match=r"features\.json declares no feature 'steps/observation/wrist_image'"):
        load_tfds_dataset(rt1_sample).feature("steps/observation/wrist_image")


@pytest.mark.parametrize(
    "convention, command, expected",
    [
        # RT-1: +1 close, -1 open, 0 keep. Before the first command the gripper is the opposite of it.
        ("relative", [0, 0, 1, 0, 0, -1, 0], [0, 0, 1, 1, 1, 0, 0]),
        ("relative", [0, -1, 0, 1], [1, 0, 0, 1]),
        ("relative", [0, 0, 0], [0, 0, 0]),  # never commanded: open
        ("relative", [0.05, 0.6, -0.05], [0, 1, 1]),  # |value| <= 0.1 is "keep"
        ("absolute_closed", [0, 1, 1.2], [0, 1, 1]),
        ("absolute_open", [1, 0, 1], [0, 1, 0]),
    ],
)
def test_gripper_conventions_become_absolute_closedness(convention, command, expected):
    np.testing.assert_array_equal(absolute_gripper_target(np.array(command, np.float32), convention), expected)


def test_rt1_mapping_names_every_dimension():
    mapping = get_mapping("rt1")
    assert mapping is RT1 and mapping.fps == 3 and mapping.robot_type == "google_robot"
    assert len(mapping.state_names) == 8 and len(mapping.action_names) == 7
    with pytest.raises(ValueError, match="already registered"):
        register_mapping(RT1)
    with pytest.raises(KeyError, match="registered: .*rt1"):
        get_mapping("bridge_typo")


def test_mapping_rejects_unknown_gripper_convention():
    with pytest.raises(ValueError, match="gripper_convention"):
        RLDSMapping(
            name="x",
            tfds_name="x",
            image_key="i",
            instruction_key="t",
            state_parts=(),
            action_parts=(),
            gripper_action=StepPart("g", ("g",)),
            gripper_convention="binary",
            fps=5,
            robot_type="r",
        )


def test_features_json_shape_must_match_the_mapping(rt1_sample, tmp_path):
    from lerobot_robodreamer_converters.episode import EpisodeDecoder

    copy = tmp_path / "fractal20220817_data" / "0.1.0"
    copy.mkdir(parents=True)
    (copy / "dataset_info.json").write_text((rt1_sample / "dataset_info.json").read_text())
    features = json.loads((rt1_sample / "features.json").read_text())
    action = features["featuresDict"]["features"]["steps"]["sequence"]["feature"]["featuresDict"]["features"]["action"]
    action["featuresDict"]["features"]["world_vector"]["tensor"]["shape"]["dimensions"] = ["4"]
    (copy / "features.json").write_text(json.dumps(features))
    with pytest.raises(ConversionError, match=r"steps/action/world_vector has per-step shape \(4,\).*names 3"):
        EpisodeDecoder(RT1, load_tfds_dataset(copy))


def test_generated_features_json_matches_the_tensorflow_one(rt1_sample):
    # The fixture writer's spec, flattened, equals what tensorflow_datasets wrote for the same keys.
    from lerobot_robodreamer_converters.testing import rt1_features_json
    from lerobot_robodreamer_converters.tfds_metadata import _flatten

    generated: dict = {}
    _flatten(rt1_features_json(), prefix="", per_step=False, out=generated)
    written = load_tfds_dataset(rt1_sample).features
    assert len(generated) == 8 and all(written[key] == spec for key, spec in generated.items())
