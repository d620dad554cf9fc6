"""The per-datagram shortcuts keep the behaviour of the plain code they replace.

Each shortcut (the lock-free raw ring, calibration published without a per-sample lock, rate
meters that read counts, ZIG SIM's minute cache and float fast path, OSC's message and float
fast paths) is checked here against the slow path or the documented rule it stands for.
"""

from __future__ import annotations

import calendar
import json
import math
import re
import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from devices import quat as Q
from devices.config import OneEuroParams, TrackerConfig
from devices.examples import osc_bundle, osc_message
from devices.parsers import jsonfmt, osc
from devices.processing import Processor
from devices.samples import DeviceSample
from devices.sources import RateMeter
from devices.tracker import Tracker


def _sample(k: int, q=(1.0, 0.0, 0.0, 0.0)) -> DeviceSample:
    return DeviceSample(t_ns=k * 1_000_000, sender="s", protocol="json", device_t_ns=k + 1,
                        quat_wxyz=q)


def test_raw_ring_loses_no_sample_while_a_reader_thread_appends_during_drains():
    """The ring has no lock: the reader appends, drain_samples pops. Every sample produced is
    either drained exactly once, in order, or counted as dropped by a full ring."""
    t = Tracker("none", config=TrackerConfig())
    n = 60_000
    start = threading.Event()

    def produce() -> None:
        start.wait()
        for k in range(n):
            t._on_sample(_sample(k, q=(math.nan, 0.0, 0.0, 0.0)))  # rejected: ring only

    th = threading.Thread(target=produce)
    th.start()
    got: list[DeviceSample] = []
    drains = 0
    start.set()
    while th.is_alive():
        got += t.drain_samples()
        drains += 1
    th.join()
    got += t.drain_samples()
    stamps = [s.t_ns for s in got]
    assert stamps == sorted(set(stamps))  # once each, in order
    # nothing lost uncounted; a drain racing a full ring's append may count one drop too many
    assert n <= len(got) + t.ring_dropped <= n + drains + 1
    assert t.drain_samples() == []


def test_calibrating_from_another_thread_while_samples_flow():
    """calibrate() publishes a new reference without a lock on the sample path: with samples
    of one constant orientation flowing, every output is the identity (first sample = auto
    reference, then each calibration re-takes the same pose), and the filter never smooths
    across a calibration into anything else."""
    q = Q.normalize((0.3, 0.5, -0.2, 0.7))
    p = Processor(TrackerConfig(one_euro=OneEuroParams(min_cutoff_hz=0.5, beta=1.0)))
    stop = threading.Event()
    calibrations = 0

    def calibrate() -> None:
        nonlocal calibrations
        while not stop.is_set():
            calibrations += p.calibrate()

    th = threading.Thread(target=calibrate)
    outs = []
    th.start()
    try:
        for k in range(20_000):
            outs.append(p.process(_sample(k, q)))
    finally:
        stop.set()
        th.join()
    assert calibrations > 0 and p.calibrations == calibrations
    for o in outs:
        assert not isinstance(o, str)
        assert math.degrees(Q.angle_rad(o.quat_wxyz, Q.IDENTITY)) < 1e-6


def test_calibration_resets_the_filter_before_the_next_sample():
    """A calibration is a jump: the next output is the new pose exactly, not a blend."""
    p = Processor(TrackerConfig(one_euro=OneEuroParams(min_cutoff_hz=0.1, beta=0.0)))
    a, b = Q.IDENTITY, Q.from_axis_angle((0.0, 0.0, 1.0), math.radians(90))
    p.process(_sample(0, a))  # the reference
    p.process(_sample(1, b))  # heavily smoothed: far from 90 degrees
    assert p.calibrate()  # b is the reference now
    out = p.process(_sample(2, b))
    assert not isinstance(out, str)
    assert out.quat_wxyz == (1.0, 0.0, 0.0, 0.0) or math.degrees(
        Q.angle_rad(out.quat_wxyz, Q.IDENTITY)) < 1e-9


def test_rate_meter_reads_counts_without_per_sample_calls():
    m = RateMeter()
    t0 = m._start
    assert m.read(0, None, t0 + 0.1) == 0.0  # nothing yet: the window starts at this read
    # 1 kHz from t0 + 0.1, read now and then: the rate over each closed window (>= 0.5 s)
    assert m.read(100, t0 + 0.2, t0 + 0.2) == 0.0  # window still open (0.1 s)
    assert m.read(600, t0 + 0.7, t0 + 0.7) == pytest.approx(1000.0)  # 600 in 0.6 s
    assert m.read(650, t0 + 0.75, t0 + 0.8) == pytest.approx(1000.0)  # open: last rate
    assert m.read(1300, t0 + 1.4, t0 + 1.4) == pytest.approx(1000.0)  # 700 in 0.7 s
    # silence: 0 after two seconds without a sample, then a fresh window from that read
    assert m.read(1300, t0 + 1.4, t0 + 3.5) == 0.0
    assert m.read(1600, t0 + 4.1, t0 + 4.1) == pytest.approx(500.0)  # 300 in 0.6 s


def _zig_time_reference(ts):
    """The documented rule, spelt out: calendar.timegm of the six fields + the fraction."""
    if not isinstance(ts, str) or len(ts) > 64:
        return None
    m = re.search(r"(\d{4})\D(\d{1,2})\D(\d{1,2})\D(\d{1,2})\D(\d{1,2})\D(\d{1,2})"
                  r"(?:\.(\d{1,9}))?", ts)
    if not m:
        return None
    y, mo, d, h, mi, s = (int(g) for g in m.groups()[:6])
    try:
        secs = calendar.timegm((y, mo, d, h, mi, s, 0, 0, 0))
    except (ValueError, OverflowError):
        return None
    return secs * 1_000_000_000 + int((m.group(7) or "0").ljust(9, "0")[:9])


_ZIG_TS = st.builds(
    "{:04d}_{:02d}_{:02d}_{:02d}:{:02d}:{:02d}.{}".format,
    st.integers(0, 9999), st.integers(0, 14), st.integers(0, 33), st.integers(0, 25),
    st.integers(0, 61), st.integers(0, 61), st.text("0123456789", min_size=1, max_size=9))


@settings(max_examples=400, deadline=None)
@given(st.lists(st.one_of(_ZIG_TS, st.text(max_size=30)), min_size=1, max_size=8))
def test_zigsim_minute_cache_gives_the_timegm_result(stamps):
    for ts in stamps:
        assert jsonfmt._zig_time_ns(ts) == _zig_time_reference(ts), ts


def _zig_packet(quat) -> bytes:
    return json.dumps({"device": {"uuid": "U"}, "timestamp": "2024_05_01_12:00:01.5",
                       "sensordata": {"quaternion": quat}}).encode()


def test_zigsim_quaternion_fast_path_agrees_with_the_checked_path():
    def result(quat):
        p = jsonfmt.parse_zigsim_json(_zig_packet(quat), 7, "a")
        return (p.rejects, [s.quat_wxyz for s in p.samples])

    assert result({"x": 0.1, "y": 0.2, "z": 0.3, "w": 0.9}) == ([], [(0.9, 0.1, 0.2, 0.3)])
    ints = result({"x": 0, "y": 0, "z": 0, "w": 1})
    assert ints == ([], [(1.0, 0.0, 0.0, 0.0)]) and type(ints[1][0][0]) is float
    assert result({"x": 0.1, "y": True, "z": 0.3, "w": 0.9})[0] == ["not_a_number"]
    assert result({"x": 0.1, "y": 0.2, "z": 0.3})[0] == ["missing_field"]
    assert result({"x": 0.1, "y": 0.2, "w": 0.3})[0] == ["missing_field"]
    assert result(None)[0] == ["bad_field"]
    assert result([0.1, 0.2, 0.3, 0.9])[0] == ["bad_field"]
    nan = jsonfmt.parse_zigsim_json(_zig_packet({"x": 0.1, "y": 0.2, "z": 0.3, "w": 0.9})
                                    .replace(b"0.9", b"NaN"), 7, "a")
    assert nan.rejects == ["non_finite"]
    inf = jsonfmt.parse_zigsim_json(_zig_packet({"x": 1e308, "y": 1e308, "z": 0.3, "w": 0.9}),
                                    7, "a")
    assert inf.samples and inf.samples[0].quat_wxyz == (0.9, 1e308, 1e308, 0.3)  # finite


def test_osc_message_fast_paths_agree_with_python_osc_packets():
    """A lone message is decoded with OscMessage and all-float arguments skip the per-value
    checks: same samples and rejects as the same message inside a bundle (OscPacket)."""
    from pythonosc.osc_message_builder import OscMessageBuilder

    def msg(*args):
        b = OscMessageBuilder("/gyrosc/quat")
        for a in args:
            b.add_arg(a)
        return bytes(b.build().dgram)

    cases = [msg(0.5, 0.5, 0.5, 0.5), msg(1, 0, 0, 0), msg(0.5, True, 0.5, 0.5),
             msg(0.5, 0.5, 0.5), msg(float("nan"), 0.0, 0.0, 1.0), msg("a", 0.0, 0.0, 1.0),
             osc_message("/gyrosc/quat", 1e38, 1e38, 1e38, 1e38)]
    for data in cases:
        alone = osc.parse_gyrosc(data, 5, "a")
        bundled = osc.parse_gyrosc(osc_bundle([data]), 5, "a")
        assert alone.rejects == bundled.rejects, data
        assert [s.quat_wxyz for s in alone.samples] == [s.quat_wxyz for s in bundled.samples]
    assert osc.parse_gyrosc(cases[1], 5, "a").samples[0].quat_wxyz == (1.0, 0.0, 0.0, 0.0)
    assert osc.parse_gyrosc(cases[2], 5, "a").rejects == ["not_a_number"]
    assert osc.parse_gyrosc(cases[4], 5, "a").rejects == ["non_finite"]
    assert osc.parse_gyrosc(b"/gyrosc/quat\x00\x00\x00\x00,ffff\x00\x00\x00", 5,
                            "a").rejects == ["bad_osc"]  # arguments missing


def test_device_sample_stays_a_frozen_dataclass_record_with_its_one_call_init():
    """DeviceSample sets its instance dict in one call instead of one setattr per field: its
    __init__ must take exactly the dataclass fields, with their defaults, and stay frozen."""
    import dataclasses
    import inspect

    fields = dataclasses.fields(DeviceSample)
    params = list(inspect.signature(DeviceSample.__init__).parameters.values())[1:]
    assert [p.name for p in params] == [f.name for f in fields]
    assert [p.default for p in params] == [
        inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default
        for f in fields]
    values = dict(t_ns=1, sender="a", protocol="p", device_t_ns=2, device_id="d",
                  quat_wxyz=(1.0, 0.0, 0.0, 0.0), accel_g=(0.0, 0.0, 1.0),
                  gyro_dps=(1.0, 2.0, 3.0), mag_ut=(4.0, 5.0, 6.0), fused=True)
    s = DeviceSample(**values)
    assert dataclasses.asdict(s) == values and vars(s) == values
    assert s == DeviceSample(*values.values()) and hash(s) == hash(DeviceSample(**values))
    assert dataclasses.replace(s, fused=False).fused is False and s.fused is True
    try:
        s.t_ns = 5  # type: ignore[misc]
    except dataclasses.FrozenInstanceError:
        pass
    else:
        raise AssertionError("DeviceSample must stay frozen")
    assert s.t_ns == 1


_JSON_VALUE = st.one_of(st.floats(allow_nan=True), st.integers(-10**20, 10**20), st.booleans(),
                        st.none(), st.text(max_size=140), st.lists(st.floats(), max_size=4))


@settings(max_examples=400, deadline=None)
@given(st.dictionaries(st.sampled_from(["w", "x", "y", "z", "t_ns", "t", "id", "quat", "seq",
                                        "é"]), _JSON_VALUE, max_size=8),
       st.sampled_from(["", " ", "\n", "x"]), st.sampled_from(["", " ", "\n", "}"]),
       st.booleans())
def test_plain_json_fast_path_agrees_with_the_checked_path(obj, before, after, ascii_only):
    """parse_plain_json decodes the common datagram in one frame and sends everything else to
    the checked path: on any object, padding or trailing bytes both give the same result."""
    for k in ("w", "x", "y", "z"):  # mostly the common shape, so the fast path is exercised
        obj.setdefault(k, 0.5)
    text = json.dumps(obj, ensure_ascii=ascii_only)
    for data in ((before + text + after).encode(), text.encode()):
        fast = jsonfmt.parse_plain_json(data, 3, "a")
        checked = jsonfmt._parse_plain_json_checked(data, 3, "a", "wxyz")
        assert fast.rejects == checked.rejects
        assert fast.samples == checked.samples
