"""The serialised FMU state of the C glue (``fmu_common/c/fmi2Functions.c``): its frame and the backend's payload.

``split`` cuts a blob into the glue's frame and the payload; ``seal`` puts a payload back in a frame with
its length and checksum recomputed (what anyone can do: the checksum guards against corruption, not intent).
The Python FMUs' payload is the slave's own state (``fmu_common.fmu_state.FmuState``):
``python_content``/``python_payload`` read and write its JSON content with its digest recomputed.
"""
from __future__ import annotations

import hashlib
import json
import struct

MAGIC = b"FMUSTATE"
# i32 state | f64 start, stop, time, last successful time | i32 stop defined | u64 steps | f64 last h |
# i32 uniform | i32 last step status | u64 payload length
FIXED = 4 + 8 * 4 + 4 + 8 + 8 + 4 + 4 + 8


def fnv1a(data: bytes) -> int:
    h = 0xcbf29ce484222325
    for b in data:
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def split(blob: bytes) -> tuple[bytes, bytes]:
    """``(frame head, payload)`` of a serialised state (ValueError if it is not one of the glue)."""
    if blob[:8] != MAGIC:
        raise ValueError("not a serialised state of the C glue")
    nid = struct.unpack_from("<I", blob, 12)[0]
    ngu = struct.unpack_from("<I", blob, 16 + nid)[0]
    end = 20 + nid + ngu + FIXED
    (size,) = struct.unpack_from("<Q", blob, end - 8)
    return blob[:end], blob[end:end + size]


def seal(head: bytes, payload: bytes) -> bytes:
    """``head`` with ``payload``, the length and the checksum recomputed."""
    body = head[:-8] + struct.pack("<Q", len(payload)) + payload
    return body + struct.pack("<Q", fnv1a(body))


def python_content(payload: bytes) -> tuple[list[str], dict]:
    """The header fields and the JSON content of a Python FMU's payload."""
    head, _, body = payload.partition(b"\n")
    return head.decode().split(" "), json.loads(body)


def python_payload(fields: list[str], content: dict) -> bytes:
    """A Python FMU's payload of ``content`` with its digest and length recomputed."""
    body = json.dumps(content).encode()
    fields = list(fields)
    fields[4], fields[5] = hashlib.sha256(body).hexdigest(), str(len(body))
    return " ".join(fields).encode() + b"\n" + body
