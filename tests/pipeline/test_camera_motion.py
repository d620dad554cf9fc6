"""The background's image motion between frames (camera_motion.py), on a textured scene
moved by known amounts, with an object and a hand that move on their own."""

from __future__ import annotations

import itertools

import cv2
import numpy as np

from extractor.pipeline.camera_motion import background_shift_px, grey_small


def _scene(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = cv2.GaussianBlur(rng.normal(0, 1, (480, 800)).astype(np.float32), (0, 0), 2.5)
    return np.clip(128 + 50 * t / t.std(), 0, 255).astype(np.uint8)


def _frame(scene: np.ndarray, dx: int, dy: int, obj_dx: int = 0) -> np.ndarray:
    img = scene[60 + dy:60 + dy + 360, 80 + dx:80 + dx + 640].copy()
    img[120:240, 240 + obj_dx:400 + obj_dx] = 200  # the object, moving on its own
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def test_shift_follows_the_background_not_the_object() -> None:
    scene = _scene()
    keep_out = np.zeros((360, 640), bool)
    keep_out[100:260, 200:460] = True  # the object's footprint, grown
    prev = grey_small(_frame(scene, 0, 0))
    # the camera still, the object (a part in a hand) moving: no shift
    still = background_shift_px(prev, grey_small(_frame(scene, 0, 0, obj_dx=30)), keep_out)
    assert still is not None and still < 0.5
    # a camera turn: the background moves by 12 px right and 5 down at full size
    moved = background_shift_px(prev, grey_small(_frame(scene, -12, -5)), keep_out)
    assert moved is not None and abs(moved - np.hypot(12, 5) / 2) < 0.7


def test_no_answer_on_a_plain_background_or_across_a_cut() -> None:
    plain = np.full((360, 640, 3), 90, np.uint8)
    keep_out = np.zeros((360, 640), bool)
    assert background_shift_px(grey_small(plain), grey_small(plain), keep_out) is None
    scene = _scene()
    a = grey_small(_frame(scene, 0, 0))
    assert background_shift_px(a, a[:, :-2], keep_out) is None  # sizes differ
    everything = np.ones((360, 640), bool)  # nothing outside the object and hands
    assert background_shift_px(a, a, everything) is None


def test_the_pass_measures_shifts_only_when_asked_and_gets_the_same(monkeypatch) -> None:
    """BackwardPass.background_shift keeps what the shift needs; camera_moves measures the
    last three then (a hold about to start), with the values measuring at once gives."""
    from types import SimpleNamespace

    from extractor.pipeline import backward_pass
    from extractor.pipeline.backward_pass import BackwardPass
    from extractor.pipeline.pass_state import FrameState

    calls: list[int] = []
    real = backward_pass.background_shift_px

    def counted(*a: np.ndarray) -> float | None:
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(backward_pass, "background_shift_px", counted)
    scene = _scene(3)
    footprint = np.zeros((360, 640), bool)
    footprint[120:240, 240:400] = True
    bp = BackwardPass.__new__(BackwardPass)
    bp.s = SimpleNamespace(object_band_px=25, camera_moving_px=2.0)  # type: ignore[assignment]
    bp.st = SimpleNamespace(footprint=footprint)  # type: ignore[assignment]
    bp.ex = SimpleNamespace(trace=None)  # type: ignore[assignment]
    bp.prev_grey, bp.shifts = None, []
    frames = [_frame(scene, -6 * k, -2 * k) for k in range(6)]  # the camera turning
    box = np.zeros_like(footprint)
    box[120 - 25:240 + 25, 240 - 25:400 + 25] = True  # the footprint's box, grown by the band
    eager = [real(grey_small(a), grey_small(b), box) for a, b in itertools.pairwise(frames)]
    for k, img in enumerate(frames):
        bp.background_shift(FrameState(100 - k, k, img, np.zeros((360, 640), bool),
                                       None, set()))  # type: ignore[arg-type]
    assert calls == []  # nothing measured yet
    assert bp.camera_moves()
    assert len(calls) == 3  # the last three, once
    assert bp.shifts == eager[-3:]
    assert bp.camera_moves() and len(calls) == 3  # measured values are kept
