"""Decode a ``.viser`` recording independently of viser's client: zstd, then msgpack and raw buffers.

Layout (viser 1.1 ``StateSerializer.serialize``): 8 bytes little-endian inner size, then a zstd
stream of [8 bytes msgpack length][msgpack {durationSeconds, messages, viserVersion,
binaryBufferLengths}][binary buffers, each 8-byte aligned].
"""

from __future__ import annotations

from dataclasses import dataclass

import msgspec
import numpy as np
import zstandard


@dataclass
class Recording:
    """A decoded recording: duration [s], [(time [s], message dict)], the binary buffers."""

    duration_s: float
    messages: list[tuple[float, dict]]
    buffers: list[bytes]
    version: str

    def array(self, placeholder: dict) -> np.ndarray:
        """The flat numpy array a ``{"__binary_index", "dtype"}`` placeholder points to."""
        return np.frombuffer(
            self.buffers[placeholder["__binary_index"]], dtype=np.dtype(placeholder["dtype"])
        )

    def named(self, kind: str, name: str) -> list[tuple[float, dict]]:
        """The messages of one type for one scene node, in time order."""
        return [(t, m) for t, m in self.messages if m.get("type") == kind and m.get("name") == name]


def decode(data: bytes) -> Recording:
    """Decode ``data``; raises ValueError if it is not a well-formed recording."""
    if len(data) < 16:
        raise ValueError(f"a recording of {len(data)} bytes is too short")
    inner_size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=inner_size)
    if len(inner) != inner_size:
        raise ValueError(f"inner payload is {len(inner)} bytes, header says {inner_size}")
    length = int.from_bytes(inner[:8], "little")
    payload = msgspec.msgpack.decode(inner[8 : 8 + length])
    offset = 8 + length
    buffers = []
    for size in payload["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(inner[offset : offset + size])
        offset += size
    if offset != inner_size:
        raise ValueError(f"buffers end at {offset}, payload has {inner_size} bytes")
    messages = [(float(t), m) for t, m in payload["messages"]]
    return Recording(float(payload["durationSeconds"]), messages, buffers, payload["viserVersion"])
