"""Convert the RT-1 sample written by tensorflow_datasets and read it back with LeRobot."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from lerobot.utils.constants import ACTION, OBS_STATE
from PIL import Image
from rt1_helpers import load_dataset, run_convert

from lerobot_robodreamer.dataset_meta import read_components_file
from lerobot_robodreamer.language import parse_instruction
from lerobot_robodreamer_converters.episode import CAMERA_KEY
from lerobot_robodreamer_converters.example_proto import feature_values, parse_example
from lerobot_robodreamer_converters.mapping import absolute_gripper_target
from lerobot_robodreamer_converters.tfds_metadata import load_tfds_dataset
from lerobot_robodreamer_converters.tfrecord import iter_records


def source_episodes(sample_dir) -> list[dict]:
    """The sample's episodes read straight from the TFRecord, independently of the converter's decoder."""
    (shard,) = load_tfds_dataset(sample_dir).shard_paths("train")
    episodes = []
    for payload in iter_records(shard):
        example = parse_example(payload)

        def values(key, size, example=example):
            return feature_values(example, key).reshape(-1, size)

        episodes.append(
            {
                "task": feature_values(example, "steps/observation/natural_language_instruction")[0].decode(),
                "jpegs": feature_values(example, "steps/observation/image"),
                "state": np.concatenate(
                    [
                        values("steps/observation/base_pose_tool_reached", 7),
                        values("steps/observation/gripper_closed", 1),
                    ],
                    axis=1,
                ),
                "world_vector": values("steps/action/world_vector", 3),
                "rotation_delta": values("steps/action/rotation_delta", 3),
                "gripper": values("steps/action/gripper_closedness_action", 1)[:, 0],
            }
        )
    return episodes


@pytest.fixture(scope="module")
def converted_images(rt1_sample, tmp_path_factory):
    output = tmp_path_factory.mktemp("sample") / "rt1_images"
    report = run_convert(rt1_sample, output)
    return output, report


def test_counts_fps_and_robot(converted_images, rt1_sample):
    output, report = converted_images
    source = source_episodes(rt1_sample)
    dataset = load_dataset(output)
    assert dataset.num_episodes == report.episodes == len(source) == 3
    assert list(dataset.meta.episodes["length"]) == [len(ep["jpegs"]) for ep in source]
    assert dataset.num_frames == report.frames == sum(len(ep["jpegs"]) for ep in source)
    assert dataset.fps == 3
    assert dataset.meta.robot_type == "google_robot"
    assert dataset.meta.features[OBS_STATE]["names"][-1] == "gripper_closed"
    assert len(dataset.meta.features[ACTION]["names"]) == 7


def test_values_equal_the_source(converted_images, rt1_sample):
    output, _ = converted_images
    dataset = load_dataset(output)
    frame = 0
    for ep in source_episodes(rt1_sample):
        for t in range(len(ep["jpegs"])):
            item = dataset[frame]
            assert item["task"] == ep["task"]
            np.testing.assert_array_equal(item[OBS_STATE].numpy(), ep["state"][t])  # float32 -> float32, exact
            np.testing.assert_array_equal(item[ACTION][:3].numpy(), ep["world_vector"][t])
            np.testing.assert_array_equal(item[ACTION][3:6].numpy(), ep["rotation_delta"][t])
            frame += 1


def test_gripper_action_is_absolute_closedness(converted_images, rt1_sample):
    output, _ = converted_images
    dataset = load_dataset(output)
    gripper = np.asarray(dataset.hf_dataset[ACTION])[:, 6]
    source = source_episodes(rt1_sample)
    expected = np.concatenate([absolute_gripper_target(ep["gripper"], "relative") for ep in source])
    np.testing.assert_array_equal(gripper, expected)
    # The sample closes the gripper once per episode: open (0) before the +1 command, closed (1) from it on.
    first = source[0]["gripper"]
    close_step = int(np.flatnonzero(first > 0.5)[0])
    assert set(expected[:close_step]) == {0.0} and set(expected[close_step : len(first)]) == {1.0}


def test_first_image_equals_pil_decoding(converted_images, rt1_sample):
    # The converter decodes with OpenCV; PIL is the independent reference. Both wrap libjpeg(-turbo), so
    # with lossless (PNG) image storage they agree up to decoder rounding.
    output, _ = converted_images
    item = load_dataset(output)[0]
    stored = (item[CAMERA_KEY].permute(1, 2, 0).numpy() * 255).round().astype(np.int16)
    jpeg = source_episodes(rt1_sample)[0]["jpegs"][0]
    reference = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"), dtype=np.int16)
    assert stored.shape == reference.shape == (256, 320, 3)
    assert np.abs(stored - reference).max() <= 1


def test_components_side_file(converted_images, rt1_sample):
    output, _ = converted_images
    components = read_components_file(output)
    tasks = [ep["task"] for ep in source_episodes(rt1_sample)]
    assert components == {task: parse_instruction(task) for task in tasks}
    assert set(load_dataset(output).meta.tasks.index) == set(tasks)
    assert not (output / ".partial").exists()
    report = json.loads((output / "meta" / "robodreamer_conversion.json").read_text())
    assert report["episodes"] == 3 and report["mapping"]["name"] == "rt1"


def test_default_video_storage(rt1_sample, tmp_path):
    # The default storage is AV1 video; checked once here (the slow part is encoding).
    output = tmp_path / "rt1_video"
    run_convert(rt1_sample, output, use_videos=True, max_episodes=1)
    dataset = load_dataset(output)
    assert dataset.meta.features[CAMERA_KEY]["dtype"] == "video"
    assert dataset.num_episodes == 1
    decoded = (dataset[0][CAMERA_KEY].permute(1, 2, 0).numpy() * 255).astype(np.float32)
    jpeg = source_episodes(rt1_sample)[0]["jpegs"][0]
    reference = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"), np.float32)
    # Lossy AV1 (CRF 30): measured mean error 1.5 on this frame; swapped R/B channels give 8.
    assert np.abs(decoded - reference).mean() < 3.0


def test_image_size_resizes_by_area_averaging(rt1_sample, tmp_path):
    output = tmp_path / "rt1_small"
    run_convert(rt1_sample, output, image_size=(128, 160), max_episodes=1)
    dataset = load_dataset(output)
    assert tuple(dataset.meta.features[CAMERA_KEY]["shape"]) == (128, 160, 3)
    stored = (dataset[0][CAMERA_KEY].permute(1, 2, 0).numpy() * 255).round().astype(np.int16)
    jpeg = source_episodes(rt1_sample)[0]["jpegs"][0]
    # An exact 2x shrink: OpenCV's INTER_AREA and PIL's BOX both average 2x2 blocks (rounding may differ by 1).
    reference = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB").resize((160, 128), Image.BOX), np.int16)
    assert np.abs(stored - reference).max() <= 1
