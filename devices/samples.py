"""The record every source produces: one decoded device sample.

``DeviceSample`` is what the parsers return, what the session log stores (schema name
``stepmirror.DeviceSample`` on topic ``DEVICE_SAMPLE_TOPIC``) and what ``replay:`` reads back.
Times are nanoseconds: ``t_ns`` is the host's receive time since the Unix epoch (so logs from
different sources line up), ``device_t_ns`` is the device's own clock (arbitrary epoch) when the
format carries one; out-of-order detection uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

DEVICE_SAMPLE_SCHEMA_NAME = "stepmirror.DeviceSample"
DEVICE_SAMPLE_TOPIC = "/tracker/samples"

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# Hostile input can put anything in a string field: keep logged strings short.
MAX_ID_CHARS = 128

_VEC3 = {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 3, "maxItems": 3}

DEVICE_SAMPLE_JSON_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": DEVICE_SAMPLE_SCHEMA_NAME,
    "description": "One decoded tracker sample as received from a phone app or IMU.",
    "type": "object",
    "required": ["t_ns", "sender", "protocol"],
    "additionalProperties": False,
    "properties": {
        "t_ns": {"type": "integer", "description": "host receive time, ns since the Unix epoch"},
        "sender": {"type": "string", "maxLength": MAX_ID_CHARS,
                   "description": "where it came from: IP:PORT, serial device, sim, replay"},
        "protocol": {"type": "string", "maxLength": 64, "description": "format name"},
        "device_t_ns": {"type": ["integer", "null"],
                        "description": "the device's own timestamp in ns (arbitrary epoch)"},
        "device_id": {"type": ["string", "null"], "maxLength": MAX_ID_CHARS},
        "quat_wxyz": {"type": ["array", "null"], "items": {"type": "number"},
                      "minItems": 4, "maxItems": 4,
                      "description": "orientation, device frame to its world frame"},
        "accel_g": {**_VEC3, "description": "accelerometer in g"},
        "gyro_dps": {**_VEC3, "description": "gyroscope in degrees per second"},
        "mag_ut": {**_VEC3, "description": "magnetometer in uT (x-IMU3: arbitrary units)"},
        "fused": {"type": "boolean",
                  "description": "true when quat_wxyz was fused by stepmirror from raw sensors"},
    },
}


_object_setattr = object.__setattr__


@dataclass(frozen=True, init=False)
class DeviceSample:
    t_ns: int
    sender: str
    protocol: str
    device_t_ns: int | None = None
    device_id: str | None = None
    quat_wxyz: Quat | None = None
    accel_g: Vec3 | None = None
    gyro_dps: Vec3 | None = None
    mag_ut: Vec3 | None = None
    fused: bool = False

    def __init__(self, t_ns: int, sender: str, protocol: str, device_t_ns: int | None = None,
                 device_id: str | None = None, quat_wxyz: Quat | None = None,
                 accel_g: Vec3 | None = None, gyro_dps: Vec3 | None = None,
                 mag_ut: Vec3 | None = None, fused: bool = False) -> None:
        # The generated frozen __init__ makes one object.__setattr__ call per field; a sample
        # is made per datagram at 1 kHz, so all ten fields go in with one call (the instance
        # dict, set whole). Still frozen: assigning a field raises FrozenInstanceError.
        _object_setattr(self, "__dict__", {
            "t_ns": t_ns, "sender": sender, "protocol": protocol, "device_t_ns": device_t_ns,
            "device_id": device_id, "quat_wxyz": quat_wxyz, "accel_g": accel_g,
            "gyro_dps": gyro_dps, "mag_ut": mag_ut, "fused": fused})

    @property
    def has_raw(self) -> bool:
        return self.gyro_dps is not None or self.accel_g is not None

    def to_json_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"t_ns": int(self.t_ns), "sender": self.sender,
                             "protocol": self.protocol}
        if self.device_t_ns is not None:
            d["device_t_ns"] = int(self.device_t_ns)
        if self.device_id is not None:
            d["device_id"] = self.device_id
        for name in ("quat_wxyz", "accel_g", "gyro_dps", "mag_ut"):
            v = getattr(self, name)
            if v is not None:
                # JSON has no NaN: a non-finite value is logged as null rather than break the log
                d[name] = [float(x) if math.isfinite(x) else None for x in v]
                if None in d[name]:
                    d[name] = None
        if self.fused:
            d["fused"] = True
        return d

    @classmethod
    def from_json_dict(cls, d: dict[str, Any]) -> DeviceSample:
        """Inverse of ``to_json_dict``; raises ValueError on a malformed record."""
        if not isinstance(d, dict):
            raise ValueError("a DeviceSample must be a JSON object")
        try:
            t_ns = d["t_ns"]
            sender = d["sender"]
            protocol = d["protocol"]
        except KeyError as exc:
            raise ValueError(f"DeviceSample lacks {exc.args[0]!r}") from None
        if not isinstance(t_ns, int) or isinstance(t_ns, bool):
            raise ValueError("t_ns must be an integer")
        if not isinstance(sender, str) or not isinstance(protocol, str):
            raise ValueError("sender and protocol must be strings")
        dev_t = d.get("device_t_ns")
        if dev_t is not None and (not isinstance(dev_t, int) or isinstance(dev_t, bool)):
            raise ValueError("device_t_ns must be an integer or null")
        dev_id = d.get("device_id")
        if dev_id is not None and not isinstance(dev_id, str):
            raise ValueError("device_id must be a string or null")
        return cls(
            t_ns=t_ns, sender=sender[:MAX_ID_CHARS], protocol=protocol[:64],
            device_t_ns=dev_t, device_id=None if dev_id is None else dev_id[:MAX_ID_CHARS],
            quat_wxyz=_vec(d.get("quat_wxyz"), 4),  # type: ignore[arg-type]
            accel_g=_vec(d.get("accel_g"), 3),  # type: ignore[arg-type]
            gyro_dps=_vec(d.get("gyro_dps"), 3),  # type: ignore[arg-type]
            mag_ut=_vec(d.get("mag_ut"), 3),  # type: ignore[arg-type]
            fused=bool(d.get("fused", False)),
        )


def _vec(v: Any, n: int) -> tuple[float, ...] | None:
    if v is None:
        return None
    if not isinstance(v, list | tuple) or len(v) != n:
        raise ValueError(f"expected {n} numbers")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise ValueError("expected numbers")
        out.append(float(x))
    return tuple(out)
