"""Round trips of session logs through BytesIO and real files, schema checks, truncation."""

from __future__ import annotations

import io
import json
import math

import jsonschema
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from player.session import SessionLog, read_session, read_session_file
from player.session import schemas as s
from player.session.format import SessionWriter, scan
from player.session.records import (
    Calibration,
    DeviceSampleRecord,
    FrameTiming,
    KeyPress,
    LogEntry,
    Orientation,
    Pairing,
    PreviewToggle,
    SessionMetadata,
    SpeedChange,
    StepChange,
    TrackerStateChange,
)

from .helpers import T0, S, meta, validate_all

# The JSON form of devices.samples.DeviceSample (what the devices package logs).
SAMPLE = {"t_ns": T0 + 9 * S, "protocol": "zigsim", "sender": "192.168.1.20:50000",
          "quat_wxyz": [0.5, 0.5, 0.5, 0.5], "accel_g": [0.0, 1.0, 0.0]}


def full_session(log: SessionLog) -> None:
    """One call of every API entry, with known values."""
    log.step_changed(T0, None, 0, "auto")
    log.key(T0 + 1 * S, "Right")
    log.step_changed(T0 + 1 * S, 0, 1, "key")
    log.step_changed(T0 + 2 * S, 1, 0, "remote")
    log.speed(T0 + 3 * S, 0.5)
    log.preview(T0 + 4 * S, True)
    log.calibrated(T0 + 5 * S, (0.0, 1.0, 0.0, 0.0))
    log.paired(T0 + 6 * S, "192.168.1.20:50000")
    log.tracker_state(T0 + 7 * S, "live")
    log.orientation(T0 + 8 * S, [0.5, -0.5, 0.5, -0.5])
    log.device_sample(T0 + 9 * S, SAMPLE)
    log.warning(T0 + 10 * S, "clip 3 failed to decode")
    log.error(T0 + 10 * S + 1, "renderer lost its context")
    for i in range(4):  # two frame windows: 3 frames, then 1 at close
        log.frame(T0 + 11 * S + i * S // 2, 0.010 * (i + 1), waited=i == 1)


def expected_records() -> dict[str, list[object]]:
    return {
        s.TOPIC_STEP: [StepChange(T0, None, 0, "auto"), StepChange(T0 + S, 0, 1, "key"),
                       StepChange(T0 + 2 * S, 1, 0, "remote")],
        s.TOPIC_KEY: [KeyPress(T0 + S, "Right")],
        s.TOPIC_SPEED: [SpeedChange(T0 + 3 * S, 0.5)],
        s.TOPIC_PREVIEW: [PreviewToggle(T0 + 4 * S, True)],
        s.TOPIC_CALIBRATION: [Calibration(T0 + 5 * S, (0.0, 1.0, 0.0, 0.0))],
        s.TOPIC_PAIRING: [Pairing(T0 + 6 * S, "192.168.1.20:50000")],
        s.TOPIC_TRACKER_STATE: [TrackerStateChange(T0 + 7 * S, "live")],
        s.TOPIC_ORIENTATION: [Orientation(T0 + 8 * S, (0.5, -0.5, 0.5, -0.5))],
        s.TOPIC_POSE: [Orientation(T0 + 8 * S, (0.5, -0.5, 0.5, -0.5))],
        s.TOPIC_SAMPLES: [DeviceSampleRecord(T0 + 9 * S, SAMPLE)],
        s.TOPIC_LOG: [LogEntry(T0 + 10 * S, s.LOG_WARNING, "clip 3 failed to decode",
                               "stepmirror"),
                      LogEntry(T0 + 10 * S + 1, s.LOG_ERROR, "renderer lost its context",
                               "stepmirror")],
    }


def check_session(data: bytes) -> None:
    session = read_session(io.BytesIO(data))
    assert session.complete and not session.truncated
    assert session.metadata == meta()
    assert session.end_metadata is not None and session.end_metadata["dropped"] == "0"
    for topic, want in expected_records().items():
        assert session.records(topic) == want, topic
    frames = session.records(s.TOPIC_FRAMES)
    assert [f.frames for f in frames if isinstance(f, FrameTiming)] == [3, 1]
    first = frames[0]
    assert isinstance(first, FrameTiming)
    assert first.window_start_ns == T0 + 11 * S and first.t_ns == T0 + 12 * S
    assert math.isclose(first.median_frame_time_ms, 20.0)
    assert math.isclose(first.max_frame_time_ms, 30.0) and first.waited_frames == 1
    counts = validate_all(data)
    assert counts[s.TOPIC_ORIENTATION] == counts[s.TOPIC_POSE] == 1
    assert sum(counts.values()) == len(session.messages)


def test_round_trip_bytesio() -> None:
    buf = io.BytesIO()
    log = SessionLog(buf, meta())
    full_session(log)
    log.close()
    assert log.failure is None and log.invalid == 0 and log.dropped == 0
    check_session(buf.getvalue())


def test_round_trip_real_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "sub" / "session.mcap"
    with SessionLog(path, meta()) as log:
        full_session(log)
    check_session(path.read_bytes())
    assert read_session_file(str(path)).metadata.package_id == "toy-car"


def test_indexed_and_zstd_chunks() -> None:
    buf = io.BytesIO()
    log = SessionLog(buf, meta())
    full_session(log)
    log.close()
    summary = make_reader(io.BytesIO(buf.getvalue())).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert {sch.name for sch in summary.schemas.values()} >= {
        "foxglove.FrameTransform", "foxglove.PoseInFrame", "foxglove.Log",
        "stepmirror.StepChange", "stepmirror.DeviceSample", "stepmirror.FrameTiming"}
    names = [m.name for m in make_reader(io.BytesIO(buf.getvalue())).iter_metadata()]
    assert names == [s.METADATA_SESSION, s.METADATA_END]


def test_devices_sample_objects_are_logged_in_their_json_form() -> None:
    samples = pytest.importorskip("devices.samples")
    sample = samples.DeviceSample(t_ns=T0, sender="/dev/ttyUSB0", protocol="wt901",
                                  quat_wxyz=(1.0, 0.0, 0.0, 0.0), gyro_dps=(1.0, 2.0, 3.0))
    buf = io.BytesIO()
    log = SessionLog(buf, meta())
    log.device_sample(T0, sample)
    log.device_sample(T0 + 1, {"not": "a device sample"})  # accepted as any JSON object
    log.close()
    data = buf.getvalue()
    got = read_session(io.BytesIO(data)).records(s.TOPIC_SAMPLES)
    assert isinstance(got[0], DeviceSampleRecord)
    assert samples.DeviceSample.from_json_dict(dict(got[0].data)) == sample
    assert len(got) == 2
    names = {sch.name for sch in (make_reader(io.BytesIO(data)).get_summary()
                                  or pytest.fail("no summary")).schemas.values()}
    assert samples.DEVICE_SAMPLE_SCHEMA_NAME in names
    assert s.TOPIC_SAMPLES == samples.DEVICE_SAMPLE_TOPIC


def test_every_schema_is_valid_json_schema() -> None:
    for spec in s.TOPICS.values():
        doc = json.loads(spec.schema_bytes())
        jsonschema.validators.validator_for(doc).check_schema(doc)


def test_schemas_reject_wrong_messages() -> None:
    step = jsonschema.Draft202012Validator(s.STEP_CHANGE)
    assert step.is_valid({"t_ns": 1, "from_step": None, "to_step": 0, "cause": "auto"})
    assert not step.is_valid({"t_ns": 1, "from_step": 0, "to_step": 1, "cause": "mouse"})
    assert not step.is_valid({"t_ns": -1, "from_step": 0, "to_step": 1, "cause": "key"})
    log = jsonschema.Draft202012Validator(s.LOG)
    assert not log.is_valid({"level": 7})


def test_metadata_round_trip_keeps_unknown_keys() -> None:
    m = SessionMetadata(package_id="x", screen_width_px=800, extra={"build": "dev"})
    assert SessionMetadata.from_mcap(m.to_mcap()) == m
    odd = SessionMetadata.from_mcap({"screen_width_px": "wide"})
    assert odd.screen_width_px == 0 and odd.extra == {"screen_width_px": "wide"}


def test_nan_is_refused_and_counted_not_written() -> None:
    buf = io.BytesIO()
    log = SessionLog(buf, meta())
    log.orientation(T0, (math.nan, 0.0, 0.0, 0.0))
    log.speed(T0, math.inf)
    log.key(T0, "Q")
    log.close()
    assert log.invalid == 3 and log.failure is None  # FrameTransform, PoseInFrame, speed
    assert [m.topic for m in read_session(io.BytesIO(buf.getvalue())).messages] == [s.TOPIC_KEY]


def _chunked_log(messages: int) -> bytes:
    buf = io.BytesIO()
    w = SessionWriter(buf, meta())
    for i in range(messages):
        w.write(s.TOPIC_KEY, T0 + i, {"t_ns": T0 + i, "key": str(i)})
        if i % 10 == 9:
            w.flush()  # a chunk every 10 messages, like the log's timed flushes
    w.finish()
    return buf.getvalue()


def test_truncated_file_yields_every_complete_chunk() -> None:
    data = _chunked_log(50)
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None
    ends = sorted(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
    for k, end in enumerate(ends):
        for cut in (end, end + 1, end + 40):  # just after a chunk, and inside what follows
            session = read_session(io.BytesIO(data[:cut]))
            assert session.truncated and not session.complete
            assert session.metadata == meta()
            keys = [m.data["key"] for m in session.messages]
            assert keys == [str(i) for i in range(10 * (k + 1))]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cut=st.integers(min_value=0, max_value=10_000), flip=st.integers(min_value=0))
@example(cut=944, flip=6157)  # a chunk length flipped past what read() takes: OverflowError
def test_damaged_files_never_raise(cut: int, flip: int) -> None:
    data = bytearray(_chunked_log(30))
    cut = min(cut, len(data))
    damaged = bytearray(data[:cut])
    if damaged:
        damaged[flip % len(damaged)] ^= 0xFF
    result = scan(io.BytesIO(bytes(damaged)))
    assert len(result.messages) <= 30
    read_session(io.BytesIO(bytes(damaged)))  # decoding what was read must not raise either


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise(blob: bytes) -> None:
    session = read_session(io.BytesIO(blob))
    assert not session.complete or blob.startswith(b"\x89MCAP")


def test_oversized_chunk_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    from player.session import format as fmt

    data = _chunked_log(20)
    monkeypatch.setattr(fmt, "MAX_CHUNK_UNCOMPRESSED_BYTES", 100)
    result = fmt.scan(io.BytesIO(data))
    assert result.truncated and not result.messages and "bound" in result.error


_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
                     | st.text(max_size=8),
                     lambda kids: st.lists(kids, max_size=3)
                     | st.dictionaries(st.text(max_size=8), kids, max_size=4), max_leaves=6)


@settings(max_examples=50, deadline=None)
@given(topic=st.sampled_from(sorted(s.TOPICS)),
       data=st.dictionaries(st.sampled_from(["t_ns", "from_step", "to_step", "cause", "key",
                                             "rotation", "pose", "timestamp", "level",
                                             "reference_wxyz", "frames", "state", "x"]),
                            _json, max_size=8),
       meta_map=st.dictionaries(st.text(max_size=12), st.text(max_size=12), max_size=6))
def test_hostile_message_fields_never_raise(topic: str, data: dict, meta_map: dict) -> None:  # type: ignore[type-arg]
    from player.session.records import decode

    decode(topic, T0, data)
    SessionMetadata.from_mcap(meta_map)
