"""Bad input: every fault stops the conversion with a BadRecordError naming shard, record and key; with
--skip-bad-episodes the episode is skipped, counted and reported instead."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rt1_helpers import TINY_IMAGE, load_dataset, run_convert, tiny_episode

from lerobot_robodreamer_converters.errors import BadRecordError, ConversionError
from lerobot_robodreamer_converters.example_proto import make_example
from lerobot_robodreamer_converters.testing import rt1_features_json, write_tfds_dataset

BAD = 1  # the damaged record of a 3-record shard


def _drop(key):
    def edit(episode):
        del episode[key]

    return edit


def _set(key, value):
    def edit(episode):
        episode[key] = value(episode)

    return edit


# name -> (edit of episode BAD's feature dict or None, edit of the shard's bytes or None, expected key, episodes lost)
FAULTS = {
    "payload-crc": (
        None,
        lambda data, start: data[: start + 20] + bytes([data[start + 20] ^ 0xFF]) + data[start + 21 :],
        "payload_crc",
        1,
    ),
    "length-crc": (None, lambda data, start: data[: start + 8] + b"\0\0\0\0" + data[start + 12 :], "length_crc", 2),
    "truncated": (None, lambda data, start: data[: start + 100], "payload", 2),
    "not-an-example": ("replace", None, "tf.train.Example", 1),
    "missing-feature": (_drop("steps/action/world_vector"), None, "steps/action/world_vector", 1),
    "wrong-shape": (
        _set(
            "steps/observation/base_pose_tool_reached", lambda ep: ep["steps/observation/base_pose_tool_reached"][:, :6]
        ),
        None,
        "steps/observation/base_pose_tool_reached",
        1,
    ),
    "wrong-kind": (
        _set("steps/action/rotation_delta", lambda ep: [b"abc"] * 4),
        None,
        "steps/action/rotation_delta",
        1,
    ),
    "bad-jpeg": (
        _set(
            "steps/observation/image",
            lambda ep: ep["steps/observation/image"][:2] + [b"\xff\xd8 not a jpeg"] + ep["steps/observation/image"][3:],
        ),
        None,
        "steps/observation/image",
        1,
    ),
    "wrong-image-size": (
        _set("steps/observation/image", lambda ep: tiny_image_of_other_size(len(ep["steps/observation/image"]))),
        None,
        "steps/observation/image",
        1,
    ),
}


def tiny_image_of_other_size(num_steps):
    import cv2

    ok, jpeg = cv2.imencode(".jpg", np.zeros((TINY_IMAGE[0] + 2, TINY_IMAGE[1], 3), np.uint8))
    return [jpeg.tobytes()] * num_steps


def write_faulty_dataset(root, fault: str):
    edit_episode, edit_bytes, _, _ = FAULTS[fault]
    episodes = [tiny_episode(i) for i in range(3)]
    records = [make_example(ep) for ep in episodes]
    if edit_episode == "replace":
        records[BAD] = b"this is not a tf.train.Example"
    elif edit_episode is not None:
        edit_episode(episodes[BAD])
        records[BAD] = make_example(episodes[BAD])
    dataset = write_tfds_dataset(
        root / "fractal20220817_data" / "0.1.0", [records], features=rt1_features_json(TINY_IMAGE)
    )
    shard = next(dataset.glob("*.tfrecord-*"))
    if edit_bytes is not None:
        start = 12 + len(records[0]) + 4  # first byte of record BAD's frame
        shard.write_bytes(edit_bytes(shard.read_bytes(), start))
    return dataset, shard


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_fault_stops_with_shard_record_and_key(tmp_path, fault):
    dataset, shard = write_faulty_dataset(tmp_path, fault)
    expected_key = FAULTS[fault][2]
    with pytest.raises(BadRecordError) as caught:
        run_convert(dataset, tmp_path / "out")
    error = caught.value
    assert (error.shard, error.record_index, error.key) == (str(shard), BAD, expected_key)
    assert str(error).startswith(f"{shard}: record {BAD}: {expected_key}: ")
    assert not (tmp_path / "out" / "meta").exists()  # nothing published


@pytest.mark.parametrize("fault", ["payload-crc", "truncated", "bad-jpeg", "missing-feature"])
def test_skip_bad_episodes_counts_and_reports(tmp_path, fault):
    dataset, shard = write_faulty_dataset(tmp_path, fault)
    _, _, key, lost = FAULTS[fault]
    report = run_convert(dataset, tmp_path / "out", skip_bad_episodes=True)
    assert report.episodes == 3 - lost
    assert report.episodes_skipped == lost
    assert [(s["shard"], s["record_index"], s["key"]) for s in report.skipped] == [(str(shard), BAD, key)]
    assert f"Skipped {lost} bad episodes" in report.summary() and f"record {BAD}: {key}" in report.summary()
    converted = load_dataset(tmp_path / "out")
    assert converted.num_episodes == 3 - lost
    # The episodes kept are the good ones, in order: record 0 first (task of tiny_episode(0)).
    assert converted[0]["task"] == "pick coke can"
    saved = json.loads((tmp_path / "out" / "meta" / "robodreamer_conversion.json").read_text())
    assert saved["episodes_skipped"] == lost


def test_shard_shorter_than_dataset_info_says(tmp_path):
    dataset, shard = write_faulty_dataset(tmp_path, "payload-crc")
    info = json.loads((dataset / "dataset_info.json").read_text())
    info["splits"][0]["shardLengths"] = ["4"]
    (dataset / "dataset_info.json").write_text(json.dumps(info))
    report = run_convert(dataset, tmp_path / "out", skip_bad_episodes=True)
    assert [(s["record_index"], s["key"]) for s in report.skipped] == [(1, "payload_crc"), (3, "shardLengths")]
    assert report.episodes == 2 and report.episodes_skipped == 2


def test_all_episodes_bad_is_an_error(tmp_path):
    root = write_tfds_dataset(
        tmp_path / "tfds" / "0.1.0", [[b"not an example"]], features=rt1_features_json(TINY_IMAGE)
    )
    with pytest.raises(ConversionError, match=r"(?s)No episode .* could be converted.*record 0: tf\.train\.Example"):
        run_convert(root, tmp_path / "out", skip_bad_episodes=True)


def test_mapping_for_another_dataset_is_refused(tmp_path):
    root = write_tfds_dataset(
        tmp_path / "bridge" / "0.1.0", [[tiny_episode(0)]], features=rt1_features_json(TINY_IMAGE), name="bridge"
    )
    with pytest.raises(ConversionError, match=r"Mapping 'rt1' is for TFDS dataset 'fractal20220817_data'.*'bridge'"):
        run_convert(root, tmp_path / "out")
