"""uv_charts: xatlas in a child process, killed and replaced when a call hangs."""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from extractor.output import uv_charts


def test_the_child_gives_the_charts_xatlas_gives_here() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=1)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    here = uv_charts.charts_here(v, f)
    there = uv_charts.parametrize(v, f)
    for a, b in zip(here, there, strict=True):
        np.testing.assert_array_equal(a, b)
    again = uv_charts.parametrize(v, f)  # the same child answers the next call
    np.testing.assert_array_equal(again[2], here[2])


def test_a_child_that_never_answers_is_killed_and_the_error_says_so(monkeypatch) -> None:
    uv_charts._stop()
    monkeypatch.setattr(uv_charts, "CHILD", [sys.executable, "-c", "import time; time.sleep(60)"])
    box = trimesh.creation.box()
    with pytest.raises(uv_charts.ChartError, match="no answer in 1 s"):
        uv_charts.parametrize(box.vertices, box.faces, timeout_s=1.0, attempts=2)
    assert uv_charts._child is None  # the hung one is gone ...
    monkeypatch.undo()
    vmap, faces, uv = uv_charts.parametrize(box.vertices, box.faces)  # ... a new one works
    assert len(faces) == len(box.faces) and uv.shape == (len(vmap), 2)


def test_arrays_round_trip_through_the_framing() -> None:
    buf = io.BytesIO()
    a, b = np.arange(12, dtype=np.float32).reshape(4, 3), np.arange(5, dtype=np.uint32)
    uv_charts.send_array(buf, a)
    uv_charts.send_array(buf, b)
    buf.seek(0)
    np.testing.assert_array_equal(uv_charts.recv_array(buf), a)
    np.testing.assert_array_equal(uv_charts.recv_array(buf), b)
    with pytest.raises(EOFError):
        uv_charts.recv_array(buf)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_hostile_bytes_are_an_error_never_a_crash_or_a_huge_read(data: bytes) -> None:
    try:
        out = uv_charts.recv_array(io.BytesIO(data))
    except (EOFError, ValueError):
        return
    assert out.nbytes <= len(data)


def test_headers_asking_for_odd_types_or_sizes_are_refused() -> None:
    for head in (b'{"dtype": "|O", "shape": [1]}\n', b'{"dtype": "<f4", "shape": [-1]}\n',
                 b'{"dtype": "<f4", "shape": [1073741824]}\n', b'[1, 2]\n'):
        with pytest.raises(ValueError):
            uv_charts.recv_array(io.BytesIO(head + b"\0" * 64))


def test_ctrl_c_is_the_parents_to_handle_and_a_closed_pipe_ends_the_child() -> None:
    import signal
    import time

    box = trimesh.creation.box()
    uv_charts.parametrize(box.vertices, box.faces)
    child = uv_charts._child
    assert child is not None and child.stdin is not None
    child.send_signal(signal.SIGINT)  # what a terminal's Ctrl-C sends the whole group
    time.sleep(0.3)
    assert child.poll() is None
    assert len(uv_charts.parametrize(box.vertices, box.faces)[1]) == len(box.faces)
    child.stdin.close()  # the parent going away
    assert child.wait(10) == 0
    uv_charts._stop()
