"""The frames between the server and its workers: ``<u4 header length, <u4 payload
length``, the JSON header, the binary payload (PCM or angles, little-endian)."""

from __future__ import annotations

import json
import struct

__all__ = ["HEAD", "frame", "read_frame"]

HEAD = struct.Struct("<II")


def read_frame(stream) -> tuple[dict, bytes] | None:
    """One frame from a binary file, or ``None`` at its end."""
    head = stream.read(HEAD.size)
    if len(head) < HEAD.size:
        return None
    n, m = HEAD.unpack(head)
    header, payload = stream.read(n), stream.read(m)
    if len(header) < n or len(payload) < m:
        return None
    return json.loads(header), payload


def frame(header: dict, payload: bytes = b"") -> bytes:
    data = json.dumps(header).encode()
    return HEAD.pack(len(data), len(payload)) + data + payload
