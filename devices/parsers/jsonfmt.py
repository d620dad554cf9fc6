"""JSON formats: ZIG SIM, SensaGram, and plain JSON quaternions.

ZIG SIM (1→10 inc., iOS/Android), JSON mode: one object per datagram,
``{"device": {"uuid": ...}, "timestamp": "YYYY_MM_DD_HH:MM:SS.mmm",
"sensordata": {"quaternion": {"x","y","z","w"}, "accel": {...} (G), "gyro": {...} (rad/s)}}``.
Named fields, so no order question.

SensaGram (Android): one JSON object per sensor event, ``{"type": "android.sensor.*",
"timestamp": ns, "values": [...]}``; a rotation vector is Android's ``[x, y, z, w, accuracy]``
with w (cos(theta/2)) last and optional, so it is rebuilt when missing.

Plain JSON: ``{"w","x","y","z"}`` or ``{"quat": [4 numbers]}`` / ``{"quat_wxyz": [...]}``, with
optional ``t_ns`` (device time, ns) or ``t`` (seconds) and ``id``. The ``quat`` list is taken
as w, x, y, z (our own convention and Foxglove's field order is x, y, z, w, so this one is
genuinely ambiguous: the ``order`` option, per protocol in config, overrides it).
"""

from __future__ import annotations

import calendar
import json
import math
import re
from typing import Any

from devices import quat as Q
from devices.parsers.base import (
    G_MPS2,
    MAX_JSON_BYTES,
    RAD_TO_DEG,
    Parsed,
    Reject,
    clip_id,
    num,
    reorder,
)
from devices.samples import MAX_ID_CHARS, DeviceSample, Quat

_isfinite = math.isfinite
_ZIG_TS = re.compile(
    r"(\d{4})\D(\d{1,2})\D(\d{1,2})\D(\d{1,2})\D(\d{1,2})\D(\d{1,2})(?:\.(\d{1,9}))?")


# json.loads(bytes) = detect the encoding, decode, JSONDecoder.decode -> raw_decode -> the C
# scanner, then a trailing-data check: four Python frames. We call the decoder's scanner
# (``scan_once``, what the documented ``raw_decode`` calls, which only turns its StopIteration
# into "Expecting value") on the text ourselves; it ran once per datagram at 1 kHz. A test
# checks ``_load`` accepts, rejects and decodes exactly as json.loads does.
_scan_once = json.JSONDecoder().scan_once  # type: ignore[attr-defined]  # (not in typeshed)


def _load(data: bytes) -> Any:
    if len(data) > MAX_JSON_BYTES:
        raise Reject("oversized")
    s = data.strip()  # returns data itself when there is nothing to strip
    if not s.startswith((b"{", b"[")):
        raise Reject("not_json")
    try:
        if len(s) > 1 and not s[1]:
            return json.loads(s)  # a NUL second byte: json.loads reads it as UTF-16/32
        text = s.decode("utf-8", "surrogatepass")  # what json.loads does for UTF-8 bytes
        obj, end = _scan_once(text, 0)
    except (StopIteration, ValueError, RecursionError):  # + JSONDecodeError, UnicodeDecodeError
        raise Reject("bad_json") from None
    if end != len(text):  # json.loads' "Extra data" (no trailing whitespace: stripped)
        raise Reject("bad_json")
    return obj


def _xyz(obj: Any, scale: float = 1.0) -> tuple[float, float, float]:
    if not isinstance(obj, dict):
        raise Reject("bad_field")
    try:
        return (num(obj["x"]) * scale, num(obj["y"]) * scale, num(obj["z"]) * scale)
    except KeyError:
        raise Reject("missing_field") from None


# Unix seconds at the start of each "YYYY MM DD HH MM" seen: a packet then costs one regex
# match and an int, not a calendar.timegm (a stream's packets share the minute). Bounded.
_zig_minutes: dict[tuple[str, ...], int | None] = {}


def _zig_time_ns(ts: Any) -> int | None:
    if not isinstance(ts, str) or len(ts) > 64:
        return None
    m = _ZIG_TS.search(ts)
    if not m:
        return None
    g = m.groups()
    minute = g[:5]
    base = _zig_minutes.get(minute, -1)
    if base == -1:
        y, mo, d, h, mi = (int(v) for v in minute)
        try:  # timegm is linear in the seconds, which never make a date invalid
            base = calendar.timegm((y, mo, d, h, mi, 0, 0, 0, 0))
        except (ValueError, OverflowError):
            base = None
        if len(_zig_minutes) >= 64:
            _zig_minutes.clear()
        _zig_minutes[minute] = base
    if base is None:
        return None
    frac = g[6] or "0"
    return (base + int(g[5])) * 1_000_000_000 + int(frac.ljust(9, "0")[:9])


def parse_zigsim_json(data: bytes, t_ns: int = 0, sender: str = "") -> Parsed:
    out = Parsed()
    if data.lstrip()[:1] not in (b"{", b"["):
        out.rejects.append("not_json")
        return out
    try:
        obj = _load(data)
        if not isinstance(obj, dict) or not isinstance(obj.get("sensordata"), dict):
            raise Reject("not_zigsim")
        sd = obj["sensordata"]
        dev = obj.get("device")
        dev_id = None
        if isinstance(dev, dict) and isinstance(dev.get("uuid"), str):
            dev_id = clip_id(dev["uuid"])
        quat: Quat | None = None
        if "quaternion" in sd:
            qd = sd["quaternion"]
            fast = False
            if type(qd) is dict:
                # the common packet: four JSON floats; a finite sum means four finite values
                w, x, y, z = qd.get("w"), qd.get("x"), qd.get("y"), qd.get("z")
                fast = (type(w) is float and type(x) is float and type(y) is float
                        and type(z) is float and _isfinite(w + x + y + z))
            if fast:
                quat = (w, x, y, z)  # type: ignore[assignment]  # (floats: checked above)
            else:
                x, y, z = _xyz(qd)
                w = qd.get("w")
                if w is None:
                    raise Reject("missing_field")
                quat = (num(w), x, y, z)
        accel = _xyz(sd["accel"]) if "accel" in sd else None  # already in G
        gyro = _xyz(sd["gyro"], RAD_TO_DEG) if "gyro" in sd else None
        if quat is None and gyro is None and accel is None:
            out.ignored += 1  # other ZIG SIM sensors (touch, battery, ...)
            return out
        # positional: t_ns, sender, protocol, device_t_ns, device_id, quat_wxyz, accel_g, gyro
        out.samples.append(DeviceSample(t_ns, sender, "zigsim-json",
                                        _zig_time_ns(obj.get("timestamp")), dev_id, quat,
                                        accel, gyro))
    except Reject as r:
        out.rejects.append(r.reason)
    return out


_SENSAGRAM_RV = ("android.sensor.rotation_vector", "android.sensor.game_rotation_vector")


def _sensagram_event(ev: Any, t_ns: int, sender: str) -> DeviceSample | None:
    if not isinstance(ev, dict) or not isinstance(ev.get("type"), str):
        raise Reject("not_sensagram")
    vals = ev.get("values")
    if not isinstance(vals, list) or not 1 <= len(vals) <= 16:
        raise Reject("bad_field")
    v = [num(x) for x in vals]
    ts = ev.get("timestamp")
    dev_t = ts if isinstance(ts, int) and not isinstance(ts, bool) else None
    kind = ev["type"]
    common: dict[str, Any] = {"t_ns": t_ns, "sender": sender, "protocol": "sensagram",
                              "device_t_ns": dev_t}
    if kind in _SENSAGRAM_RV:
        if len(v) < 3:
            raise Reject("field_count")
        return DeviceSample(**common, quat_wxyz=Q.from_vector_part(v[0], v[1], v[2],
                                                                   v[3] if len(v) >= 4 else None))
    if len(v) < 3:
        return None
    if kind == "android.sensor.accelerometer":
        return DeviceSample(**common, accel_g=(v[0] / G_MPS2, v[1] / G_MPS2, v[2] / G_MPS2))
    if kind == "android.sensor.gyroscope":
        return DeviceSample(**common, gyro_dps=(v[0] * RAD_TO_DEG, v[1] * RAD_TO_DEG,
                                                v[2] * RAD_TO_DEG))
    if kind == "android.sensor.magnetic_field":
        return DeviceSample(**common, mag_ut=(v[0], v[1], v[2]))
    if kind.startswith("android.sensor."):
        return None  # a sensor we do not use
    raise Reject("not_sensagram")


def parse_sensagram(data: bytes, t_ns: int = 0, sender: str = "") -> Parsed:
    out = Parsed()
    if data.lstrip()[:1] not in (b"{", b"["):
        out.rejects.append("not_json")
        return out
    try:
        obj = _load(data)
        events = obj if isinstance(obj, list) else [obj]
        if len(events) > 64:
            raise Reject("oversized")
        for ev in events:
            s = _sensagram_event(ev, t_ns, sender)
            if s is None:
                out.ignored += 1
            else:
                out.samples.append(s)
    except Reject as r:
        out.rejects.append(r.reason)
    return out


def parse_plain_json(data: bytes, t_ns: int = 0, sender: str = "", order: str = "wxyz"
                     ) -> Parsed:
    # The common datagram, one object with four float fields and an integer t_ns, is decoded
    # in this one frame: at 1 kHz the reader sleeps between datagrams, each one starts cold
    # and every extra frame it touches costs. Anything else (or anything the fast path
    # doubts) goes the checked way, which gives the same result for these.
    s = data.strip()  # data itself when there is nothing to strip
    if (s[:1] == b"{" and s[-1:] == b"}" and len(data) <= MAX_JSON_BYTES
            and s[1:2] != b"\x00"):
        try:
            obj, end = _scan_once(s.decode(), 0)
        except Exception:  # bad JSON or UTF-8: the checked path says which reject it is
            end = -1
        if end == len(s) and type(obj) is dict:  # (a non-ASCII text is shorter: checked)
            w, x, y, z = obj.get("w"), obj.get("x"), obj.get("y"), obj.get("z")
            dev_t = obj.get("t_ns")
            if (type(w) is float and type(x) is float and type(y) is float
                    and type(z) is float and _isfinite(w + x + y + z) and type(dev_t) is int):
                dev_id = obj.get("id")
                dev_id = dev_id[:MAX_ID_CHARS] if type(dev_id) is str else None  # = clip_id
                return Parsed([DeviceSample(t_ns, sender, "json", dev_t, dev_id, (w, x, y, z))],
                              [])
    return _parse_plain_json_checked(data, t_ns, sender, order)


def _parse_plain_json_checked(data: bytes, t_ns: int, sender: str, order: str) -> Parsed:
    try:
        obj = _load(data)
        if not isinstance(obj, dict):
            raise Reject("not_plain_json")
        w, x, y, z = obj.get("w"), obj.get("x"), obj.get("y"), obj.get("z")
        # the common packet: four JSON floats; a finite sum means four finite values
        if (type(w) is float and type(x) is float and type(y) is float and type(z) is float
                and _isfinite(w + x + y + z)):
            q = (w, x, y, z)
        elif all(k in obj for k in ("w", "x", "y", "z")):
            q = (num(w), num(x), num(y), num(z))
        else:
            lst = obj.get("quat_wxyz", obj.get("quat", obj.get("q")))
            if not isinstance(lst, list) or len(lst) != 4:
                raise Reject("not_plain_json")
            vals = (num(lst[0]), num(lst[1]), num(lst[2]), num(lst[3]))
            q = vals if "quat_wxyz" in obj else reorder(vals, order)
        dev_t = obj.get("t_ns")
        if type(dev_t) is not int:  # JSON gives exact ints (a bool is not one)
            dev_t = int(num(obj["t"]) * 1e9) if "t" in obj else None
        dev_id = obj.get("id")
        dev_id = clip_id(dev_id) if type(dev_id) is str else None
        # positional: t_ns, sender, protocol, device_t_ns, device_id, quat_wxyz
        return Parsed([DeviceSample(t_ns, sender, "json", dev_t, dev_id, q)], [])
    except Reject as r:
        return Parsed(rejects=[r.reason])
    except (OverflowError, ValueError):
        return Parsed(rejects=["not_a_number"])
