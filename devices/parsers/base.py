"""What every parser returns, and the shared limits on hostile input.

A parser never raises on input: every packet, frame or line it cannot use ends up as one
reason string in ``Parsed.rejects`` (so sources can count rejects by reason), and lines that
are valid but carry no sample (headers, comments, other message types) are counted as
``ignored``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from devices.samples import MAX_ID_CHARS, DeviceSample, Quat, Vec3

MAX_DATAGRAM_BYTES = 65_536
MAX_JSON_BYTES = 16_384  # a ZIG SIM packet with every sensor on is about 2 KB
MAX_LINE_BYTES = 512  # the longest text line of a supported serial format is ~120 bytes
MAX_STREAM_BUFFER_BYTES = 4_096

G_MPS2 = 9.80665
RAD_TO_DEG = 180.0 / math.pi

# Orders a positional quaternion can arrive in; parsers take one where the format's docs are
# ambiguous and the config can override it per protocol.
QUAT_ORDERS = ("wxyz", "xyzw")


@dataclass(slots=True)
class Parsed:
    samples: list[DeviceSample] = field(default_factory=list)
    rejects: list[str] = field(default_factory=list)
    ignored: int = 0

    def extend(self, other: Parsed) -> None:
        self.samples.extend(other.samples)
        self.rejects.extend(other.rejects)
        self.ignored += other.ignored

    @property
    def accepted(self) -> int:
        return len(self.samples) + self.ignored


class Parser(Protocol):
    """A datagram parser or a stream framer: ``feed`` takes bytes as they arrive."""

    name: str

    def feed(self, data: bytes, t_ns: int, sender: str) -> Parsed: ...

    def reset(self) -> None: ...


class Reject(Exception):  # internal control flow: caught inside every parser, never escapes
    """Raised inside a parser to reject the current packet with a reason."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def reorder(vals: tuple[float, float, float, float], order: str) -> Quat:
    if order == "wxyz":
        return vals
    if order == "xyzw":
        return (vals[3], vals[0], vals[1], vals[2])
    raise ValueError(f"unknown quaternion order {order!r} (use one of {QUAT_ORDERS})")


def floats(parts: list[str] | list[bytes], n: int | None = None) -> list[float]:
    """Parse numbers; a non-number or a non-finite value rejects the packet."""
    if n is not None and len(parts) != n:
        raise Reject("field_count")
    out = []
    for p in parts:
        try:
            v = float(p)
        except (ValueError, OverflowError):
            raise Reject("not_a_number") from None
        if not math.isfinite(v):
            raise Reject("non_finite")
        out.append(v)
    return out


def num(v: object) -> float:
    """A JSON number (bool excluded) that is finite."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise Reject("not_a_number")
    f = float(v)
    if not math.isfinite(f):
        raise Reject("non_finite")
    return f


def vec3(vals: list[float], scale: float = 1.0) -> Vec3:
    return (vals[0] * scale, vals[1] * scale, vals[2] * scale)


def clip_id(s: str) -> str:
    return s[:MAX_ID_CHARS]
