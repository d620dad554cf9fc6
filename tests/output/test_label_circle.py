"""The label circle equations on constructed masks with known answers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from extractor.output.labels import (
    Circle,
    crop_circle,
    enclosing_circle,
    label_circle,
    stabilise,
)


def _disc(shape: tuple[int, int], cx: int, cy: int, r: int) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.circle(m, (cx, cy), r, 1, -1)
    return m.astype(bool)


def test_enclosing_circle_of_a_disc() -> None:
    c = enclosing_circle(_disc((200, 300), 120, 80, 30))
    assert c is not None
    assert (c.cx, c.cy) == pytest.approx((120, 80), abs=1.0)
    assert c.r == pytest.approx(30.5, abs=1.5)
    assert enclosing_circle(np.zeros((10, 10), bool)) is None


def test_enclosing_circle_same_for_every_mask_layout() -> None:
    """A contiguous boolean mask is read in place (no copy); strided, transposed and 0/1
    integer masks are converted: all give the same circle."""
    m = _disc((200, 300), 120, 80, 30) | _disc((200, 300), 200, 150, 12)
    want = enclosing_circle(m.astype(np.uint8))
    assert want is not None
    wide = np.zeros((200, 600), bool)
    wide[:, ::2] = m  # a strided view of the same pixels
    for mask in (m, m.copy(order="F"), wide[:, ::2], m.astype(np.int32)):
        assert enclosing_circle(mask) == want
    t = enclosing_circle(m.T)  # transposed view: the mirrored circle
    assert t is not None and (t.cx, t.cy, t.r) == pytest.approx((want.cy, want.cx, want.r))


def test_two_hands_merge_into_one_circle() -> None:
    both = _disc((200, 400), 100, 100, 20) | _disc((200, 400), 300, 100, 20)
    c = enclosing_circle(both)
    assert c is not None
    assert c.cx == pytest.approx(200, abs=1.5) and c.r == pytest.approx(120.5, abs=2)


def test_label_circle_formula() -> None:
    part, hand = Circle(100, 100, 30), Circle(200, 100, 20)
    lab = label_circle(part, hand)
    # r_l = (100 + 20 + 30) / 2 = 75;  c_l = 100 + (75 - 30) * 1 = 145
    assert (lab.cx, lab.cy, lab.r) == pytest.approx((145, 100, 75))
    assert lab.contains(part) and lab.contains(hand)
    # it is tangent to both: the smallest circle holding them
    assert np.hypot(lab.cx - part.cx, lab.cy - part.cy) + part.r == pytest.approx(lab.r)


def test_label_circle_random_pairs_hold_both() -> None:
    rng = np.random.default_rng(3)
    for _ in range(500):
        px, py, hx, hy = (float(x) for x in rng.uniform(0, 640, 4))
        p = Circle(px, py, float(rng.uniform(3, 80)))
        h = Circle(hx, hy, float(rng.uniform(3, 120)))
        lab = label_circle(p, h)
        assert lab.contains(p, 1e-6) and lab.contains(h, 1e-6)
        assert lab.r <= max(p.r, h.r) + np.hypot(p.cx - h.cx, p.cy - h.cy) / 2 + p.r + 1e-9


def test_contained_circles_and_no_hands() -> None:
    big, small = Circle(50, 50, 40), Circle(60, 50, 5)
    assert label_circle(big, small) == big
    assert label_circle(small, big) == big
    assert label_circle(small, None) == small


def test_stabilise_smooths_centres_and_takes_median_radius() -> None:
    rng = np.random.default_rng(1)
    raw = [Circle(100 + rng.normal(0, 5), 80 + rng.normal(0, 5), r) for r in
           rng.uniform(40, 60, 60)]
    out = stabilise(raw, window=15)
    assert {c.r for c in out} == {float(np.median([c.r for c in raw]))}
    jitter_raw = np.std(np.diff([c.cx for c in raw]))
    jitter_out = np.std(np.diff([c.cx for c in out]))
    assert jitter_out < jitter_raw / 3


def test_crop_circle_centres_the_circle() -> None:
    frame = np.zeros((360, 640, 3), np.uint8)
    cv2.circle(frame, (600, 40), 30, (255, 255, 255), -1)  # near a corner
    crop = crop_circle(frame, Circle(600, 40, 30), 64)
    assert crop.shape == (64, 64, 3)
    assert crop[32, 32].min() == 255 and crop[2, 2].max() == 0
