"""The one frame the isolated child sends back: a JSON header, then raw bytes.

Layout: the 4 bytes ``RPI1``, the header's length (8 bytes, big-endian), the header (UTF-8
JSON), the payload's length (8 bytes, big-endian), the payload. A terrain's payload is its
elevations as little-endian float64, row-major, ``rows × cols`` of them.

The parent treats the child as untrusted (it has just parsed a hostile file): no pickles, every
length bounded by the caller before anything is allocated, the payload size checked against the
shape the header claims.
"""

from __future__ import annotations

import json
import math
import struct
from typing import IO, Any

MAGIC = b"RPI1"
_LENGTH = struct.Struct(">Q")


class ProtocolError(Exception):
    """The child's answer is not a well-formed frame within the bounds."""


def _plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars to Python numbers, tuples to lists, NaN to None."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def write_frame(out: IO[bytes], header: dict[str, Any], payload: bytes | memoryview = b"") -> None:
    """Write one frame; ``payload`` may be any bytes-like object (a memoryview of an array
    is written as it is, without a copy)."""
    encoded = json.dumps(_plain(header), allow_nan=False).encode()
    size = memoryview(payload).nbytes
    out.write(MAGIC + _LENGTH.pack(len(encoded)) + encoded + _LENGTH.pack(size))
    out.write(payload)
    out.flush()


def read_frame_from(
    stream: IO[bytes], *, max_header_bytes: int, max_payload_bytes: int
) -> tuple[dict[str, Any], bytearray] | None:
    """Read one frame from a stream: ``(header, payload)``, or None when the stream ends
    before its first byte; ProtocolError when malformed, over a bound, cut short or followed
    by more. The payload is read into one buffer of the announced size (checked against the
    bound before it is allocated), so a big terrain is held once, never as pieces and a join.
    """
    start = stream.read(len(MAGIC) + _LENGTH.size)
    if not start:
        return None
    start += _read_exact(stream, len(MAGIC) + _LENGTH.size - len(start))
    if not start.startswith(MAGIC):
        raise ProtocolError("no answer frame")
    (header_length,) = _LENGTH.unpack_from(start, len(MAGIC))
    if header_length > max_header_bytes:
        raise ProtocolError("header too long")
    try:
        header = json.loads(_read_exact(stream, header_length))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ProtocolError(f"header is not JSON ({error})") from None
    if not isinstance(header, dict):
        raise ProtocolError("header is not an object")
    (payload_length,) = _LENGTH.unpack(_read_exact(stream, _LENGTH.size))
    if payload_length > max_payload_bytes:
        raise ProtocolError("payload too long")
    payload = bytearray(payload_length)
    view = memoryview(payload)
    filled = 0
    while filled < payload_length:
        count = stream.readinto(view[filled:])  # type: ignore[attr-defined]
        if not count:
            raise ProtocolError("payload cut short")
        filled += count
    if stream.read(1):
        raise ProtocolError("payload followed by more")
    return header, payload


def _read_exact(stream: IO[bytes], size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = stream.read(size - len(data))
        if not chunk:
            raise ProtocolError("answer cut short")
        data += chunk
    return data
