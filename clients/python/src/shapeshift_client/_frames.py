"""The frame stream formats (api/openapi.yaml): f32, per frame little-endian
``[u32 index][f32 δ][u32 vertex count][count×3 f32]``, and ndjson lines."""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from typing import IO, NamedTuple

import numpy as np
import numpy.typing as npt

_HEADER = struct.Struct("<IfI")


class Frame(NamedTuple):
    """One frame: its index in the request, δ (0 for blends), positions ``[V, 3]``."""

    index: int  # type: ignore[assignment]  # the field, not tuple.index: the format's name
    delta: float
    positions: npt.NDArray[np.float32]


def _read_exactly(stream: IO[bytes], n: int) -> bytearray | None:
    """``n`` bytes, or None at a clean end before the first; a cut is ValueError."""
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = stream.readinto(view[got:])  # type: ignore[attr-defined]
        if not k:
            if got == 0:
                return None
            raise ValueError(f"the frame stream ended inside a frame ({got} of {n} bytes)")
        got += k
    return buf


def read_f32(stream: IO[bytes]) -> Iterator[Frame]:
    """Frames of an f32 body as they arrive (each read blocks for one frame only)."""
    while True:
        head = _read_exactly(stream, _HEADER.size)
        if head is None:
            return
        index, delta, count = _HEADER.unpack(head)
        body = _read_exactly(stream, count * 12) if count else bytearray()
        if body is None:
            raise ValueError(f"the frame stream ended after frame {index}'s header")
        positions = np.frombuffer(body, dtype="<f4").astype(np.float32, copy=False).reshape(count, 3)
        yield Frame(index, delta, positions)


def parse_f32(data: bytes) -> list[Frame]:
    """The frames of one whole f32 body."""
    import io

    return list(read_f32(io.BytesIO(data)))


def write_f32(frame: Frame) -> bytes:
    """A frame as the f32 format has it (the inverse of ``read_f32``)."""
    p = np.ascontiguousarray(frame.positions, dtype="<f4")
    return _HEADER.pack(frame.index, frame.delta, p.shape[0]) + p.tobytes()


def read_ndjson(stream: IO[bytes]) -> Iterator[Frame]:
    """Frames of an ndjson body as the lines arrive."""
    for line in stream:
        if line.strip():
            f = json.loads(line)
            p = np.asarray(f["positions"], dtype=np.float32).reshape(-1, 3)
            yield Frame(int(f["index"]), float(f["delta"]), p)
