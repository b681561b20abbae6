"""TFRecord framing: CRC-32C masking, round trips against a file TensorFlow wrote, and every framing fault."""

from __future__ import annotations

import struct

import crc32c
import pytest

from lerobot_robodreamer_converters.errors import BadRecordError
from lerobot_robodreamer_converters.tfrecord import iter_records, masked_crc32c, read_records, write_tfrecord


def test_masked_crc_matches_the_tfrecord_definition():
    assert crc32c.crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value: Castagnoli, not zlib's CRC-32
    crc = 0xE3069283
    assert masked_crc32c(b"123456789") == (((crc >> 15) | (crc << 17)) + 0xA282EAD8) % 2**32


def test_rewriting_the_tensorflow_shard_is_byte_identical(rt1_sample, tmp_path):
    (shard,) = sorted(rt1_sample.glob("*.tfrecord-*"))
    payloads = list(iter_records(shard))
    assert len(payloads) == 3
    assert write_tfrecord(tmp_path / "copy.tfrecord", payloads) == 3
    assert (tmp_path / "copy.tfrecord").read_bytes() == shard.read_bytes()


def write_three(tmp_path) -> tuple:
    """A shard of three records; returns (path, byte offset where record 1 starts, length of record 1)."""
    payloads = [b"first record", b"second record, the one we damage", b"third record"]
    path = tmp_path / "shard.tfrecord"
    write_tfrecord(path, payloads)
    return path, 12 + len(payloads[0]) + 4, len(payloads[1])


def damage(path, offset: int, new: bytes | None = None, truncate: bool = False) -> None:
    data = bytearray(path.read_bytes())
    if truncate:
        data = data[:offset]
    else:
        data[offset : offset + len(new)] = new
    path.write_bytes(bytes(data))


def collect(path):
    return [(index, item) for index, item in read_records(path)]


def test_round_trip(tmp_path):
    path, _, _ = write_three(tmp_path)
    assert [p for p in iter_records(path)][1] == b"second record, the one we damage"


def test_payload_crc_mismatch_is_reported_and_the_next_record_still_read(tmp_path):
    path, start, _ = write_three(tmp_path)
    damage(path, start + 12 + 3, b"X")  # a byte inside record 1's payload
    items = collect(path)
    error = items[1][1]
    assert isinstance(error, BadRecordError)
    assert (error.shard, error.record_index, error.key) == (str(path), 1, "payload_crc")
    assert error.shard_readable_after and items[2] == (2, b"third record")
    with pytest.raises(BadRecordError, match=r"shard\.tfrecord: record 1: payload_crc"):
        list(iter_records(path))


def test_length_crc_mismatch_stops_the_shard(tmp_path):
    path, start, _ = write_three(tmp_path)
    damage(path, start + 8, b"\x00\x00\x00\x00")  # record 1's length CRC
    items = collect(path)
    assert len(items) == 2
    error = items[1][1]
    assert (error.record_index, error.key, error.shard_readable_after) == (1, "length_crc", False)


def test_a_corrupted_length_is_caught_by_its_crc(tmp_path):
    path, start, _ = write_three(tmp_path)
    damage(path, start, struct.pack("<Q", 2**40))  # an absurd length: never allocated, the CRC rejects it first
    error = collect(path)[1][1]
    assert (error.record_index, error.key) == (1, "length_crc")


@pytest.mark.parametrize(
    "cut, key",
    [(5, "length"), (12 + 10, "payload")],
    ids=["inside-header", "inside-payload"],
)
def test_truncated_shard(tmp_path, cut, key):
    path, start, _ = write_three(tmp_path)
    damage(path, start + cut, truncate=True)
    items = collect(path)
    assert items[0] == (0, b"first record")
    error = items[1][1]
    assert (error.shard, error.record_index, error.key, error.shard_readable_after) == (str(path), 1, key, False)
    assert "record 1" in str(error) and str(path) in str(error)


def test_bad_record_error_survives_pickling():
    import pickle

    error = pickle.loads(
        pickle.dumps(BadRecordError("s.tfrecord", 7, "steps/observation/image", "bad", shard_readable_after=False))
    )
    assert (error.shard, error.record_index, error.key, error.shard_readable_after) == (
        "s.tfrecord",
        7,
        "steps/observation/image",
        False,
    )
    assert str(error) == "s.tfrecord: record 7: steps/observation/image: bad"
