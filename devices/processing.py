"""From a decoded device sample to the orientation the player shows.

Per sample, in the reader thread: reject non-finite or non-unit quaternions, drop samples that
are out of order by their own clock, map device world -> model frame, apply the calibration,
smooth with a One Euro filter on the rotation.

Calibration. With R the device's orientation (device -> its Z-up world) and R0 the one at
calibration, the object's turn since then, in world axes, is R R0^T: it does not depend on how
the phone is mounted on the object, which is why any mounting works. The world's heading is
arbitrary (magnetic north, or wherever the device booted), so the turn is expressed in the
world rotated by R0's heading H (its twist about the up axis): H^T R R0^T H, then mapped to the
model frame by the per-format matrix A: q_model = a h* q q0* h a*. Until the first calibration
the reference is the first sample when ``auto_calibrate`` is on (the model starts in its
authored pose), else the mapped absolute orientation is used.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from devices import quat as Q
from devices.config import Matrix3, OneEuroParams, TrackerConfig
from devices.samples import DeviceSample, Quat

# A device clock that jumps back by more than this has restarted: start over rather than
# drop everything until it catches up.
CLOCK_RESET_NS = 2_000_000_000


_object_setattr = object.__setattr__


@dataclass(frozen=True, init=False)
class Orientation:
    t_ns: int
    quat_wxyz: Quat

    def __init__(self, t_ns: int, quat_wxyz: Quat) -> None:
        # one call per sample instead of the generated frozen __init__'s two (see
        # DeviceSample); still frozen
        _object_setattr(self, "__dict__", {"t_ns": t_ns, "quat_wxyz": quat_wxyz})


def _alpha(cutoff_hz: float, dt_s: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt_s)


_TWO_PI = 2.0 * math.pi  # (2 pi) c, as in _alpha: the same float
_sqrt = math.sqrt
_atan2 = math.atan2
_acos = math.acos
_sin = math.sin
_isfinite = math.isfinite
_UNIT_TOLERANCE = Q.UNIT_TOLERANCE


class OneEuroRotation:
    """One Euro filter on unit quaternions: slerp towards the input with an adaptive cutoff.

    Per step: speed = angle(previous input, input) / dt, smoothed with alpha(d_cutoff); then
    output = normalize(slerp(previous output, input, alpha(min_cutoff + beta |speed|))), with
    alpha(c) = 1 / (1 + tau / dt), tau = 1 / (2 pi c). ``__call__`` runs once per sample at
    1 kHz, so ``quat.angle_rad``, ``quat.slerp`` and ``quat.normalize`` are written out inline
    on scalars, in the same operation order (the results are the same floats; a test checks).
    """

    def __init__(self, params: OneEuroParams) -> None:
        self.p = params
        # the parameters as plain attributes, and tau(d_cutoff) once (the same float as
        # computing it per step)
        self._enabled = params.enabled
        self._min_cutoff = params.min_cutoff_hz
        self._beta = params.beta
        self._tau_d = 1.0 / (_TWO_PI * params.d_cutoff_hz)
        self.reset()

    def reset(self) -> None:
        self._q: Quat | None = None
        self._raw: Quat | None = None
        self._speed = 0.0
        self._t_ns = 0

    def __call__(self, q: Quat, t_ns: int) -> Quat:
        if not self._enabled:
            return q
        a = self._q
        raw = self._raw
        if a is None or raw is None:
            self._q, self._raw, self._t_ns = q, q, t_ns
            return q
        dt = (t_ns - self._t_ns) * 1e-9
        if dt < 1e-4:
            dt = 1e-4  # equal stamps: treat as 0.1 ms apart
        self._t_ns = t_ns
        bw, bx, by, bz = q
        # speed = quat.angle_rad(raw, q) / dt: the relative rotation raw* q, exact near zero
        aw, ax, ay, az = raw
        rw = aw * bw + ax * bx + ay * by + az * bz
        rx = aw * bx - ax * bw - ay * bz + az * by
        ry = aw * by + ax * bz - ay * bw - az * bx
        rz = aw * bz - ax * by + ay * bx - az * bw
        speed = 2.0 * _atan2(_sqrt(rx * rx + ry * ry + rz * rz), abs(rw)) / dt  # rad/s
        self._raw = q
        sp = self._speed
        sp = sp + 1.0 / (1.0 + self._tau_d / dt) * (speed - sp)
        self._speed = sp
        cutoff = self._min_cutoff + self._beta * abs(sp)
        t = 1.0 / (1.0 + (1.0 / (_TWO_PI * cutoff)) / dt)
        # quat.slerp(a, q, t), then quat.normalize
        aw, ax, ay, az = a
        d = aw * bw + ax * bx + ay * by + az * bz
        if d < 0.0:  # take the short way round
            bw, bx, by, bz = -bw, -bx, -by, -bz
            d = -d
        if d > 0.9995:  # nearly equal: linear interpolation (normalised) avoids 0/0
            ow = aw + t * (bw - aw)
            ox = ax + t * (bx - ax)
            oy = ay + t * (by - ay)
            oz = az + t * (bz - az)
            n = _sqrt(ow * ow + ox * ox + oy * oy + oz * oz)
            if not n or not _isfinite(n):
                raise ValueError("cannot normalise a zero or non-finite quaternion")
            ow, ox, oy, oz = ow / n, ox / n, oy / n, oz / n
        else:
            theta = _acos(d)
            s = _sin(theta)
            wa = _sin((1.0 - t) * theta) / s
            wb = _sin(t * theta) / s
            ow = wa * aw + wb * bw
            ox = wa * ax + wb * bx
            oy = wa * ay + wb * by
            oz = wa * az + wb * bz
        n = _sqrt(ow * ow + ox * ox + oy * oy + oz * oz)
        if not n or not _isfinite(n):
            raise ValueError("cannot normalise a zero or non-finite quaternion")
        out = (ow / n, ox / n, oy / n, oz / n)
        self._q = out
        return out


def _twist(q: Quat, axis: tuple[float, float, float]) -> Quat:
    """The part of rotation q about ``axis`` (swing-twist decomposition)."""
    d = q[1] * axis[0] + q[2] * axis[1] + q[3] * axis[2]
    t = (q[0], d * axis[0], d * axis[1], d * axis[2])
    n = Q.norm(t)
    return Q.IDENTITY if n < 1e-9 else (t[0] / n, t[1] / n, t[2] / n, t[3] / n)


class _Reference:
    """One calibration: the reference q0, its heading h, and per protocol the constant sides
    of the mapping (a h*, q0* h a*). Published by swapping ``Processor._cal`` (one attribute
    store, atomic), so the reader thread needs no lock per sample; ``sides`` is filled in by
    the reader as protocols appear."""

    __slots__ = ("heading", "ref", "sides")

    def __init__(self, ref: Quat | None, heading: Quat) -> None:
        self.ref = ref
        self.heading = heading
        self.sides: dict[str, tuple[Quat, Quat]] = {}


class Processor:
    """Stateful per tracker; ``process`` runs in the reader thread, ``calibrate`` anywhere.

    ``process`` takes no lock: ``calibrate`` publishes a new ``_Reference`` in one attribute
    store and the reader notices it on its next sample (and only then resets the filter,
    so the filter's state is only ever touched by the reader thread)."""

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        self._auto = config.auto_calibrate
        self._lock = threading.Lock()  # serialises calibrations (never taken per sample)
        self._filter = OneEuroRotation(config.one_euro)
        self._cal = _Reference(None, Q.IDENTITY)
        self._filter_cal = self._cal  # the calibration the filter's state belongs to
        self._last: DeviceSample | None = None  # the newest accepted sample
        self._last_dev_t: dict[str, int] = {}
        self._maps: dict[str, tuple[Quat, tuple[float, float, float]]] = {}
        self.calibrations = 0

    @property
    def _ref(self) -> Quat | None:
        return self._cal.ref

    def _map(self, protocol: str) -> tuple[Quat, tuple[float, float, float]]:
        m = self._maps.get(protocol)
        if m is None:
            a: Matrix3 = self.config.axis_matrix(protocol)
            # the device-world axis that becomes model up: A^T (0, 1, 0) = A's second row
            m = (Q.from_matrix(a), (a[1][0], a[1][1], a[1][2]))
            self._maps[protocol] = m
        return m

    def check(self, s: DeviceSample) -> str | None:
        """None when the sample is usable, else the reason it is rejected."""
        q = s.quat_wxyz
        if q is None:
            return "no_orientation"
        if not Q.is_finite(q):
            return "non_finite"
        if not Q.near_unit(q):
            return "non_unit"
        dev_t = s.device_t_ns
        if dev_t is None:
            return None  # no clock of its own: arrival order is the only order there is
        key = s.sender
        last = self._last_dev_t.get(key)
        if last is not None and dev_t <= last and last - dev_t < CLOCK_RESET_NS:
            return "out_of_order"
        if len(self._last_dev_t) > 256:
            self._last_dev_t.clear()  # bounded: senders come and go
        self._last_dev_t[key] = dev_t
        return None

    def process(self, s: DeviceSample) -> Orientation | str:
        """The processed orientation, or the reason the sample was rejected.

        Runs once per sample at up to 1 kHz, so ``check``, ``quat.normalize``, ``quat.mul``
        and ``quat.canonical`` are written out on scalars here (same operations, same order,
        same floats; ``check`` stays the readable statement, and a test compares this with
        it bit for bit). The smoothing is ``OneEuroRotation`` itself."""
        q = s.quat_wxyz
        if q is None:
            return "no_orientation"
        if len(q) != 4:
            return "non_unit"
        w, x, y, z = q
        # one isfinite for the common case: a finite sum means four finite terms
        if not _isfinite(w + x + y + z) and not (
                _isfinite(w) and _isfinite(x) and _isfinite(y) and _isfinite(z)):
            return "non_finite"
        n = _sqrt(w * w + x * x + y * y + z * z)
        if not abs(n - 1.0) <= _UNIT_TOLERANCE:
            return "non_unit"
        dev_t = s.device_t_ns
        if dev_t is not None:  # no clock of its own: arrival order is the only order there is
            key = s.sender
            last_t = self._last_dev_t
            last = last_t.get(key)
            if last is not None and dev_t <= last and last - dev_t < CLOCK_RESET_NS:
                return "out_of_order"
            if len(last_t) > 256:
                last_t.clear()  # bounded: senders come and go
            last_t[key] = dev_t
        q = (w / n, x / n, y / n, z / n)  # |q| is within the tolerance of 1 here
        protocol = s.protocol
        self._last = s  # one store (calibrate() normalises it again: the same floats)
        cal = self._cal
        if cal.ref is None and self._auto:
            with self._lock:  # once: the first sample becomes the reference
                if self._cal.ref is None:
                    self._set_reference(q, protocol)
                cal = self._cal
        if cal is not self._filter_cal:
            self._filter.reset()  # a calibration is a deliberate jump: do not smooth across it
            self._filter_cal = cal
        # q_model = (a h*) q (q0* h a*): the two constant sides are cached per protocol and
        # reference, so a sample costs two products instead of five.
        sides = cal.sides.get(protocol)
        if sides is None:
            sides = self._sides_of(cal, protocol)
        (aw, ax, ay, az), (bw, bx, by, bz) = sides
        w, x, y, z = q
        # m = left * q
        mw = aw * w - ax * x - ay * y - az * z
        mx = aw * x + ax * w + ay * z - az * y
        my = aw * y - ax * z + ay * w + az * x
        mz = aw * z + ax * y - ay * x + az * w
        # mapped = canonical(m * right)
        w = mw * bw - mx * bx - my * by - mz * bz
        x = mw * bx + mx * bw + my * bz - mz * by
        y = mw * by - mx * bz + my * bw + mz * bx
        z = mw * bz + mx * by - my * bx + mz * bw
        if w < 0:  # canonical
            w, x, y, z = -w, -x, -y, -z
        out = self._filter((w, x, y, z), s.t_ns)
        if out[0] < 0:
            out = (-out[0], -out[1], -out[2], -out[3])
        return Orientation(s.t_ns, out)

    def _sides(self, protocol: str) -> tuple[Quat, Quat]:
        return self._sides_of(self._cal, protocol)

    def _sides_of(self, cal: _Reference, protocol: str) -> tuple[Quat, Quat]:
        sides = cal.sides.get(protocol)
        if sides is None:
            a, _ = self._map(protocol)
            if cal.ref is not None:
                left = Q.mul(a, Q.conj(cal.heading))
                right = Q.mul(Q.mul(Q.conj(cal.ref), cal.heading), Q.conj(a))
            else:
                left, right = a, Q.conj(a)
            sides = (left, right)
            cal.sides[protocol] = sides
        return sides

    def _set_reference(self, q: Quat, protocol: str) -> None:
        """Publish q as the new reference (callers hold ``_lock``); the reader resets the
        filter when it sees it."""
        _, up = self._map(protocol)
        self._cal = _Reference(q, _twist(q, up))

    def calibrate(self) -> bool:
        """The newest orientation becomes the reference. False when there is none yet."""
        with self._lock:
            last = self._last
            if last is None:
                return False
            w, x, y, z = last.quat_wxyz or Q.IDENTITY  # (never None: process accepted it)
            n = _sqrt(w * w + x * x + y * y + z * z)
            self._set_reference((w / n, x / n, y / n, z / n), last.protocol)
            self.calibrations += 1
            return True
