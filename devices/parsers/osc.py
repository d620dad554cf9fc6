"""OSC formats, decoded with python-osc: ZIG SIM OSC, Sensors2OSC, GyrOSC, x-io NGIMU.

One datagram (a message or a bundle) gives at most one sample that merges the messages it
holds. A bundle's time tag is the device's clock when it is not "immediately".

Addresses and argument orders used:
- ZIG SIM: ``/ZIGSIM/<uuid>/quaternion`` x, y, z, w (its docs: "in the order of x, y, z, w");
  ``.../accel`` (G), ``.../gyro`` (rad/s). The uuid is the device id used for pairing.
- Sensors2OSC: ``/rotationvector`` x, y, z[, w[, accuracy]] (Android's order, w last and
  rebuilt when missing); ``/accelerometer`` m/s^2, ``/gyroscope`` rad/s, ``/magneticfield`` uT.
- GyrOSC: ``/gyrosc/quat`` four floats. Its documentation gives no order; the
  re-implementations we read send w first (CoreMotion's w, x, y, z), so ``wxyz`` is the
  default and the ``order`` option overrides it. ``/gyrosc/rrate`` rad/s, ``/gyrosc/accel`` G.
- NGIMU: ``/quaternion`` w, x, y, z (x-io's documented order); ``/sensors`` gyroscope (deg/s),
  accelerometer (g), magnetometer (uT), barometer.
"""

from __future__ import annotations

import logging
import math
import struct
from typing import Any

from pythonosc.osc_message import OscMessage
from pythonosc.osc_packet import OscPacket

from devices import quat as Q
from devices.parsers.base import (
    G_MPS2,
    MAX_DATAGRAM_BYTES,
    QUAT_ORDERS,
    RAD_TO_DEG,
    Parsed,
    Reject,
    clip_id,
    reorder,
)
from devices.samples import DeviceSample

_isfinite = math.isfinite
_NTP_TO_UNIX_S = 2_208_988_800
_BUNDLE = b"#bundle\x00"
MAX_BUNDLE_DEPTH = 4


class _QuietPythonOsc(logging.Filter):
    """python-osc reports malformed packets with logging.warning on the root logger: on hostile
    input that is one log line per datagram. We count rejects ourselves, so drop those."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "pythonosc" not in record.pathname


logging.getLogger().addFilter(_QuietPythonOsc())


def _bundle_framing_ok(d: bytes, depth: int = 0) -> bool:
    """Check a bundle's element sizes before python-osc sees it.

    python-osc 1.10 loops for ever on an element size <= 0 (it steps back to the same size
    field), so the sizes of hostile bundles are validated here: positive, multiples of 4,
    inside the datagram, and each element a message or a (bounded-depth) bundle.
    """
    if depth > MAX_BUNDLE_DEPTH or len(d) < 16 or not d.startswith(_BUNDLE):
        return False
    i, n = 16, len(d)
    while i < n:
        if i + 4 > n:
            return False
        size = int.from_bytes(d[i:i + 4], "big", signed=True)
        i += 4
        if size <= 0 or size % 4 or i + size > n:
            return False
        el = d[i:i + size]
        if el.startswith(_BUNDLE):
            if not _bundle_framing_ok(el, depth + 1):
                return False
        elif not el.startswith(b"/"):
            return False
        i += size
    return True


def _decode(data: bytes) -> tuple[list[tuple[str, list[Any]]], int | None]:
    if len(data) > MAX_DATAGRAM_BYTES:
        raise Reject("oversized")
    if not data.startswith((b"/", b"#bundle\x00")):
        raise Reject("not_osc")
    dev_t = None
    if data.startswith(b"#") and not _bundle_framing_ok(data):
        raise Reject("bad_osc")
    if data.startswith(_BUNDLE) and len(data) >= 16:
        sec, frac = struct.unpack(">II", data[8:16])
        if (sec, frac) != (0, 1):
            dev_t = (sec - _NTP_TO_UNIX_S) * 1_000_000_000 + (frac * 1_000_000_000 >> 32)
    try:
        if data[:1] == b"/":  # one message: what OscPacket would wrap, without its layers
            m = OscMessage(data)
            msgs = [(m.address, m.params)]
        else:
            msgs = [(m.message.address, list(m.message.params))
                    for m in OscPacket(data).messages]
    except Exception:  # python-osc raises ParseError, but hostile bytes reach other errors too
        raise Reject("bad_osc") from None
    if len(msgs) > 64:
        raise Reject("oversized")
    return msgs, dev_t


def _f(args: list[Any], n_min: int, n_max: int) -> list[float]:
    if not n_min <= len(args) <= n_max:
        raise Reject("field_count")
    # the common message: OSC 'f' arguments, all floats; a finite sum means all finite
    for a in args:
        if type(a) is not float:
            break
    else:
        if _isfinite(sum(args)):
            return args
    out = []
    for a in args:
        if isinstance(a, bool) or not isinstance(a, int | float):
            raise Reject("not_a_number")
        v = float(a)
        if not math.isfinite(v):
            raise Reject("non_finite")
        out.append(v)
    return out


class _Acc:
    """Collects the fields of one sample from the messages of a packet."""

    def __init__(self) -> None:
        self.quat: tuple[float, float, float, float] | None = None
        self.accel: tuple[float, float, float] | None = None
        self.gyro: tuple[float, float, float] | None = None
        self.mag: tuple[float, float, float] | None = None
        self.device_id: str | None = None
        self.known = 0


def _finish(acc: _Acc, protocol: str, t_ns: int, sender: str, dev_t: int | None) -> Parsed:
    out = Parsed()
    if acc.known == 0:
        out.rejects.append(f"not_{protocol.replace('-', '_')}")
    elif acc.quat is None and acc.accel is None and acc.gyro is None and acc.mag is None:
        out.ignored += 1
    else:
        out.samples.append(DeviceSample(
            t_ns=t_ns, sender=sender, protocol=protocol, device_t_ns=dev_t,
            device_id=acc.device_id, quat_wxyz=acc.quat, accel_g=acc.accel, gyro_dps=acc.gyro,
            mag_ut=acc.mag))
    return out


def _run(data: bytes, protocol: str, t_ns: int, sender: str, handle: Any) -> Parsed:
    if not data.startswith((b"/", b"#")):
        return Parsed(rejects=["not_osc"])  # the common garbage case, without an exception
    try:
        msgs, dev_t = _decode(data)
        acc = _Acc()
        for address, args in msgs:
            handle(acc, address, args)
        return _finish(acc, protocol, t_ns, sender, dev_t)
    except Reject as r:
        return Parsed(rejects=[r.reason])


def _v3(v: list[float], scale: float = 1.0) -> tuple[float, float, float]:
    return (v[0] * scale, v[1] * scale, v[2] * scale)


def _handle_zigsim_osc(acc: _Acc, address: str, args: list[Any]) -> None:
    parts = [p for p in address.split("/") if p]
    if len(parts) < 2 or (len(parts) == 3 and parts[0] != "ZIGSIM") or len(parts) > 3:
        return
    kind, uuid = parts[-1], parts[-2]
    if kind == "quaternion":
        x, y, z, w = _f(args, 4, 4)
        acc.quat = (w, x, y, z)
    elif kind == "accel":
        acc.accel = _v3(_f(args, 3, 3))
    elif kind == "gyro":
        acc.gyro = _v3(_f(args, 3, 3), RAD_TO_DEG)
    elif parts[0] != "ZIGSIM":
        return  # a two-part address that is not one of ours
    acc.device_id = clip_id(uuid)
    acc.known += 1


def parse_zigsim_osc(data: bytes, t_ns: int = 0, sender: str = "") -> Parsed:
    return _run(data, "zigsim-osc", t_ns, sender, _handle_zigsim_osc)


def _handle_sensors2osc(acc: _Acc, address: str, args: list[Any]) -> None:
    if address in ("/rotationvector", "/gamerotationvector"):
        v = _f(args, 3, 5)
        acc.quat = Q.from_vector_part(v[0], v[1], v[2], v[3] if len(v) >= 4 else None)
    elif address == "/accelerometer":
        acc.accel = _v3(_f(args, 3, 3), 1.0 / G_MPS2)
    elif address == "/gyroscope":
        acc.gyro = _v3(_f(args, 3, 3), RAD_TO_DEG)
    elif address == "/magneticfield":
        acc.mag = _v3(_f(args, 3, 3))
    else:
        return
    acc.known += 1


def parse_sensors2osc(data: bytes, t_ns: int = 0, sender: str = "") -> Parsed:
    return _run(data, "sensors2osc", t_ns, sender, _handle_sensors2osc)


def _gyrosc_handler(order: str) -> Any:
    def handle(acc: _Acc, address: str, args: list[Any]) -> None:
        if not address.startswith("/gyrosc/"):
            return
        kind = address[8:]
        if kind == "quat":
            a, b, c, d = _f(args, 4, 4)
            acc.quat = reorder((a, b, c, d), order)
        elif kind == "rrate":
            acc.gyro = _v3(_f(args, 3, 3), RAD_TO_DEG)
        elif kind == "accel":
            acc.accel = _v3(_f(args, 3, 3))
        acc.known += 1  # other /gyrosc/ messages (gyro Euler, buttons, compass) are ignored

    return handle


# one handler per order, made once (not a closure per datagram)
_GYROSC_HANDLERS = {order: _gyrosc_handler(order) for order in QUAT_ORDERS}


def parse_gyrosc(data: bytes, t_ns: int = 0, sender: str = "", order: str = "wxyz") -> Parsed:
    handle = _GYROSC_HANDLERS.get(order) or _gyrosc_handler(order)  # (make_parser checks it)
    return _run(data, "gyrosc", t_ns, sender, handle)


def _handle_ngimu(acc: _Acc, address: str, args: list[Any]) -> None:
    if address == "/quaternion":
        w, x, y, z = _f(args, 4, 4)
        acc.quat = (w, x, y, z)
    elif address == "/sensors":
        v = _f(args, 9, 10)
        acc.gyro, acc.accel, acc.mag = _v3(v[0:3]), _v3(v[3:6]), _v3(v[6:9])
    elif address in ("/euler", "/matrix", "/linear", "/earth", "/altitude", "/battery",
                     "/temperature", "/humidity", "/magnitudes", "/analogue", "/rssi"):
        pass
    else:
        return
    acc.known += 1


def parse_ngimu(data: bytes, t_ns: int = 0, sender: str = "") -> Parsed:
    return _run(data, "ngimu", t_ns, sender, _handle_ngimu)
