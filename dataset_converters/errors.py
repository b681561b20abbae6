"""The one exception type of the converters: a bad input record, named by where it is.

Every fault found while reading a shard (framing, CRC, protobuf, a missing or misshapen feature, an
undecodable JPEG) raises `BadRecordError` with the same three coordinates, so that the message always
says which file to look at, which record in it, and which part of the record; and so that
`--skip-bad-episodes` can catch exactly these faults and nothing else (a bug in the converter must
still stop the run).
"""

from __future__ import annotations

from pathlib import Path


class ConversionError(RuntimeError):
    """A conversion cannot proceed (bad input directory, metadata, options). Not tied to one record."""


class BadRecordError(ConversionError):
    """Record `record_index` (0-based, in file order) of `shard` is unusable because of `key`.

    `key` is a flattened TFDS feature key (``steps/observation/image``) for content faults, or one of
    the framing parts ``length``, ``length_crc``, ``payload``, ``payload_crc``, ``tf.train.Example``.
    `shard_readable_after` is False when the fault destroys the framing (a bad length or a truncated
    file): the records after this one cannot be located, so skipping must drop the rest of the shard.
    """

    def __init__(
        self, shard: str | Path, record_index: int, key: str, reason: str, *, shard_readable_after: bool = True
    ):
        self.shard = str(shard)
        self.record_index = record_index
        self.key = key
        self.reason = reason
        self.shard_readable_after = shard_readable_after
        super().__init__(f"{self.shard}: record {record_index}: {key}: {reason}")

    def __reduce__(self):
        # Workers are processes: the error must survive pickling with its coordinates intact.
        return (
            _rebuild_bad_record_error,
            (self.shard, self.record_index, self.key, self.reason, self.shard_readable_after),
        )


def _rebuild_bad_record_error(shard, record_index, key, reason, shard_readable_after):
    return BadRecordError(shard, record_index, key, reason, shard_readable_after=shard_readable_after)
