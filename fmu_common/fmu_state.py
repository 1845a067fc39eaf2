"""The FMU-state format of the pythonfmu slaves: :class:`FmuState` (the identity of the FMU that made it and its
content as canonical JSON, serialised with a header and a SHA-256 digest), :data:`STATE_VERSION`, the
serialise/deserialise entry points that never raise (:func:`state_to_bytes`, :func:`state_from_bytes`) and
:func:`finite_numbers`, which checks a restored state's numbers.

Imports only the standard library.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

__all__ = ["STATE_VERSION", "FmuState", "finite_numbers", "state_to_bytes", "state_from_bytes"]

STATE_VERSION = 1
_STATE_MAGIC = "fmurobust-state"


def finite_numbers(what: str, seq, n: int) -> tuple:
    """``seq`` as a tuple of ``n`` finite floats, or ValueError naming ``what`` (checks a restored state)."""
    if len(seq) != n or not all(isinstance(v, float | int) and not isinstance(v, bool) and math.isfinite(v)
                                for v in seq):
        raise ValueError(f"{what} = {seq!r} is not {n} finite numbers")
    return tuple(float(v) for v in seq)


@dataclass(frozen=True)
class FmuState:
    """An FMU state: the identity of the FMU that made it and its content as canonical JSON.

    Immutable, so a state held by the host never changes; the slave's fmi2SetFMUstate
    (:meth:`fmu_common.slave.SlaveBase._set_fmu_state`) checks the identity and every field before restoring
    anything. ``problem`` is set
    (and ``payload`` empty) for bytes that :meth:`from_bytes` could not accept.
    """

    model: str
    guid: str
    version: int
    payload: bytes
    problem: str | None = None

    def to_bytes(self) -> bytes:
        """``fmurobust-state VERSION MODEL GUID SHA256 LENGTH`` on one line, then the JSON payload."""
        if self.problem is not None:
            return f"{_STATE_MAGIC} invalid\n{self.problem}".encode()
        digest = hashlib.sha256(self.payload).hexdigest()
        head = f"{_STATE_MAGIC} {self.version} {self.model} {self.guid} {digest} {len(self.payload)}\n"
        return head.encode() + self.payload

    @classmethod
    def from_bytes(cls, blob: bytes) -> FmuState:
        """Parse a serialised state; a blob that is not one gives a state with ``problem`` set."""
        def invalid(reason):
            return cls("", "", 0, b"", reason)
        if not isinstance(blob, bytes):
            return invalid(f"expected bytes, got {type(blob).__name__}")
        head, sep, payload = blob.partition(b"\n")
        try:
            fields = head.decode("ascii").split(" ")
        except UnicodeDecodeError:
            fields = []
        if not sep or len(fields) < 2 or fields[0] != _STATE_MAGIC:
            return invalid(f"{len(blob)} bytes that are not a serialised state of these FMUs "
                           f"(they start with {blob[:24]!r})")
        if fields[1] == "invalid":
            return invalid(payload.decode(errors="replace"))
        if len(fields) != 6 or not fields[1].isdigit() or not fields[5].isdigit():
            return invalid(f"malformed header {head[:120]!r}")
        version, model, guid, digest, length = int(fields[1]), fields[2], fields[3], fields[4], int(fields[5])
        if version != STATE_VERSION:
            return invalid(f"state format version {version}, this FMU reads version {STATE_VERSION}")
        if len(payload) != length:
            return invalid(f"truncated or padded: {len(payload)} bytes of content, the header says {length}")
        if hashlib.sha256(payload).hexdigest() != digest:
            return invalid("the content does not match its SHA-256 digest (corrupted)")
        return cls(model, guid, version, payload)


def state_to_bytes(state) -> bytes:
    """fmi2SerializedFMUstateSize / fmi2SerializeFMUstate (pythonfmu calls them on the class:
    nothing to log to; what is not a state serialises to bytes that restore as refused)."""
    try:
        return state.to_bytes()
    except BaseException as exc:  # noqa: BLE001 - must return bytes
        return FmuState("", "", 0, b"", f"fmi2SerializeFMUstate got a {type(state).__name__}, not a state "
                        f"of these FMUs ({type(exc).__name__})").to_bytes()


def state_from_bytes(blob) -> FmuState:
    """fmi2DeSerializeFMUstate (called on the class): bytes that are not a valid state give a
    state that fmi2SetFMUstate refuses, naming why."""
    try:
        return FmuState.from_bytes(blob)
    except BaseException as exc:  # noqa: BLE001 - must return a state
        return FmuState("", "", 0, b"", f"unreadable: {type(exc).__name__}")
