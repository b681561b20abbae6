"""TFRecord framing, read and written without TensorFlow.

A TFRecord file is a sequence of frames, little-endian::

    uint64 length | uint32 masked_crc32c(length bytes) | payload (length bytes) | uint32 masked_crc32c(payload)

with CRC-32C (Castagnoli) masked as ``((crc >> 15) | (crc << 17)) + 0xa282ead8`` mod 2**32 (the mask keeps a
CRC of data that itself holds CRCs from being trivially zero). Both CRCs are checked.

`read_records` reads one frame at a time from the open file: memory is one payload (one RLDS episode)
whatever the shard size.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import crc32c

from .errors import BadRecordError

_HEADER = struct.Struct("<QI")  # length, masked crc of the 8 length bytes
_FOOTER = struct.Struct("<I")  # masked crc of the payload
_MASK_DELTA = 0xA282EAD8


def masked_crc32c(data: bytes) -> int:
    """CRC-32C of `data`, masked the way TFRecord stores it."""
    crc = crc32c.crc32c(data)
    return (((crc >> 15) | (crc << 17)) + _MASK_DELTA) & 0xFFFFFFFF


def iter_records(path: str | Path) -> Iterator[bytes]:
    """Yield the payload of each record of the TFRecord file `path`; raise the first `BadRecordError`."""
    for _, payload in read_records(path):
        if isinstance(payload, BadRecordError):
            raise payload
        yield payload


def read_records(path: str | Path) -> Iterator[tuple[int, bytes | BadRecordError]]:
    """Yield ``(record_index, payload)`` per record in file order, a `BadRecordError` in place of a bad payload.

    Faults are yielded, not raised, so that a caller skipping bad episodes can go on: after a bad payload
    CRC the next frame is still found (the length was verified); a bad length CRC or a truncation is
    yielded last, with `shard_readable_after=False`, since nothing after it can be located.
    """
    path = Path(path)
    with open(path, "rb", buffering=1 << 20) as f:
        remaining = os.fstat(f.fileno()).st_size
        index = 0
        while remaining > 0:
            header = f.read(_HEADER.size)
            remaining -= len(header)
            fault = None  # (part, reason) of a fault that ends the shard
            if len(header) < _HEADER.size:
                fault = "length", f"file ends inside the 12-byte record header ({len(header)} bytes left)"
            else:
                length, length_crc = _HEADER.unpack(header)
                if masked_crc32c(header[:8]) != length_crc:
                    # Checked before the length is used: a corrupt length must not drive a huge read.
                    fault = "length_crc", "masked CRC-32C of the length field does not match"
                elif length + _FOOTER.size > remaining:
                    fault = "payload", f"record declares {length} payload bytes, {remaining} left (truncated shard)"
            if fault is not None:
                yield index, BadRecordError(path, index, *fault, shard_readable_after=False)
                return
            payload = f.read(length)
            (payload_crc,) = _FOOTER.unpack(f.read(_FOOTER.size))
            remaining -= length + _FOOTER.size
            if masked_crc32c(payload) != payload_crc:
                yield index, BadRecordError(path, index, "payload_crc", "masked CRC-32C of the payload does not match")
            else:
                yield index, payload
            index += 1


def write_tfrecord(path: str | Path, payloads: Iterable[bytes]) -> int:
    """Write `payloads` as a TFRecord file (for fixtures and benchmarks). Returns the number of records."""
    written = 0
    with open(path, "wb") as f:
        for payload in payloads:
            header = struct.pack("<Q", len(payload))
            frame = (
                header + struct.pack("<I", masked_crc32c(header)) + payload + struct.pack("<I", masked_crc32c(payload))
            )
            f.write(frame)
            written += 1
    return written
