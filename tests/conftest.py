"""Shared fixtures: the one place that creates GL contexts, reference images, shared data.

GL: a single EGL standalone context per test session (Mesa llvmpipe works headless). The
``gl`` fixture hands it to a test and fails the test if it leaves a GL error behind, in the
spirit of moderngl's own test-suite.

Reference images (pygfx style): ``assert_matches_reference(name, rgb)`` compares against
``tests/reference/NAME.png`` with a tolerance; ``pytest --regen-refs`` rewrites the
references; on failure the actual image and a diff go to ``tests/render/failures/``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
REFERENCE_DIR = ROOT / "tests" / "reference"
FAILURE_DIR = ROOT / "tests" / "render" / "failures"
SHARED_DIR = ROOT.parent / "shared"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--regen-refs", action="store_true",
                     help="rewrite reference images in tests/reference instead of comparing")


@pytest.fixture(scope="session")
def gl_context():  # type: ignore[no-untyped-def]
    moderngl = pytest.importorskip("moderngl")
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # pragma: no cover - depends on the machine
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no EGL context here: {exc}")
    _EGL_SHARED["handle"] = _egl_current_context()  # current once created
    yield ctx
    ctx.release()


_EGL_SHARED: dict[str, int | None] = {}


@functools.cache
def _egl_get_current_context() -> Callable[[], int | None] | None:
    """libEGL's eglGetCurrentContext (looked up once), or None without libEGL."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("EGL")
    if name is None:
        return None
    fn = ctypes.CDLL(name).eglGetCurrentContext
    fn.restype = ctypes.c_void_p
    return fn  # type: ignore[no-any-return]


def _egl_current_context() -> int | None:
    """EGL's current context on this thread (0: none), or None when EGL cannot be asked."""
    fn = _egl_get_current_context()
    return None if fn is None else int(fn() or 0)


def _make_current(ctx) -> None:  # type: ignore[no-untyped-def]
    """Make the shared context current again if code under test left another one current.

    Code under test creates and releases its own standalone contexts (headless screenshots,
    the assembly graph's blocker); a released context stays current (EGL defers its deletion
    until it is not) and would take the GL calls -- and the objects -- meant for the shared
    one. Without EGL to ask, the error read raising (no context current) is the cue.
    """
    import moderngl

    current = _egl_current_context()
    if current is None:
        try:
            _ = ctx.error
            return
        except moderngl.Error:
            pass
    elif current == _EGL_SHARED.get("handle"):
        return
    ctx.__enter__()


@pytest.fixture(scope="session")
def gl_make_current(gl_context):  # type: ignore[no-untyped-def]
    """For session fixtures that create GL objects: call before creating them."""
    return lambda: _make_current(gl_context)


@pytest.fixture
def gl(gl_context):  # type: ignore[no-untyped-def]
    """The session GL context; the test fails if it leaves a GL error."""
    _make_current(gl_context)
    # Reading the error clears it: a test that left one has failed at its own teardown, so
    # the next test starts clean instead of inheriting the blame.
    _ = gl_context.error
    yield gl_context
    err = gl_context.error
    assert err == "GL_NO_ERROR", f"test left a GL error: {err}"


@pytest.fixture
def shared_dir() -> Path:
    """../shared (real data). Skips when absent, as on a user's clone; CI always has it."""
    if not SHARED_DIR.is_dir():
        pytest.skip("../shared is absent (real-data tests run where it exists, as in CI)")
    return SHARED_DIR


def _write_png(path: Path, rgb: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


@pytest.fixture
def assert_matches_reference(request: pytest.FixtureRequest) -> Callable[..., None]:
    import cv2

    regen = bool(request.config.getoption("--regen-refs"))

    def check(name: str, rgb: np.ndarray, *, max_mean_abs: float = 2.0,
              max_bad_share: float = 0.01, bad_level: int = 48) -> None:
        """Mean absolute difference and the share of pixels off by more than ``bad_level``."""
        assert rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3
        ref_path = REFERENCE_DIR / f"{name}.png"
        if regen or not ref_path.exists():
            if not regen and os.environ.get("CI"):
                pytest.fail(f"reference image {ref_path.name} missing (run pytest --regen-refs)")
            _write_png(ref_path, rgb)
            if regen:
                return
        ref_bgr = cv2.imread(str(ref_path), cv2.IMREAD_COLOR)
        assert ref_bgr is not None, f"unreadable reference {ref_path}"
        ref = cv2.cvtColor(ref_bgr, cv2.COLOR_BGR2RGB)
        if ref.shape != rgb.shape:
            _write_png(FAILURE_DIR / f"{name}.actual.png", rgb)
            pytest.fail(f"{name}: size {rgb.shape[:2]} differs from reference {ref.shape[:2]}")
        diff = np.abs(ref.astype(np.int16) - rgb.astype(np.int16)).max(axis=2)
        mean_abs = float(diff.mean())
        bad_share = float((diff > bad_level).mean())
        if mean_abs > max_mean_abs or bad_share > max_bad_share:
            _write_png(FAILURE_DIR / f"{name}.actual.png", rgb)
            vis = np.clip(diff.astype(np.float32) * 4, 0, 255).astype(np.uint8)
            _write_png(FAILURE_DIR / f"{name}.diff.png", np.dstack([vis, vis, vis]))
            pytest.fail(f"{name}: mean |diff| {mean_abs:.2f} (max {max_mean_abs}), "
                        f"{bad_share:.2%} pixels off by > {bad_level} (max {max_bad_share:.2%}); "
                        f"see {FAILURE_DIR}")

    return check
