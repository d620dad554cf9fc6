"""PartColourModels.update learns all parts in one pass: the same bits as one histogram per
part and side (the loop it replaced, kept here as the reference)."""

from __future__ import annotations

import numpy as np
import pytest

from extractor.pipeline.part_colours import PartColourModels, colour_bins

_EPS = 1e-6


def _reference_update(m: PartColourModels, bins: np.ndarray, part_index: np.ndarray,
                      region: np.ndarray, parts: np.ndarray, exclude: np.ndarray | None,
                      rate: float | None) -> None:
    """The per-part loop update was before it was vectorised."""
    def hist(b: np.ndarray) -> np.ndarray:
        h = np.bincount(b, minlength=m.n_bins).astype(np.float64)
        return h / max(h.sum(), 1.0)

    ok = region if exclude is None else region & ~exclude
    idx = part_index[ok]
    b = bins[ok]
    for p in parts:
        mine = idx == p
        n_fg = int(mine.sum())
        if n_fg < 20 or mine.all():
            continue
        r = 1.0 if not m.learned[p] else (m.rate if rate is None else rate)
        m.fg[p] = (1 - r) * m.fg[p] + r * hist(b[mine])
        m.bg[p] = (1 - r) * m.bg[p] + r * hist(b[~mine])
        f, g = m.fg[p] + _EPS, m.bg[p] + _EPS
        m._p_fg[p] = (f / (f + g)).astype(np.float32)
        m.learned[p] = True


def _frame(rng: np.random.Generator, n_parts: int, h: int = 90, w: int = 160
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Blocky part footprints (one part tiny: under the 20-pixel floor) on noisy colours."""
    part_index = np.full((h, w), -1, np.int16)
    for p in range(n_parts):
        y, x = rng.integers(0, h - 20), rng.integers(0, w - 30)
        dy, dx = (3, 3) if p == 1 else (rng.integers(5, 20), rng.integers(5, 30))
        part_index[y:y + dy, x:x + dx] = p
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    img[part_index >= 0] //= 2  # the parts' colours differ from the rest's
    region = np.zeros((h, w), bool)
    region[5:-5, 8:-8] = True
    hands = rng.random((h, w)) < 0.1
    return colour_bins(img, 4), part_index, region, hands


def test_update_has_the_bits_of_the_per_part_loop() -> None:
    rng = np.random.default_rng(3)
    n_parts = 7
    fast, ref = PartColourModels(n_parts), PartColourModels(n_parts)
    for step in range(12):
        bins, part_index, region, hands = _frame(rng, n_parts)
        parts = rng.permutation(n_parts)[: rng.integers(1, n_parts + 1)]
        exclude = hands if step % 2 else None
        rate = 0.3 if step % 3 == 0 else None
        fast.update(bins, part_index, region, parts, exclude, rate)
        _reference_update(ref, bins, part_index, region, parts, exclude, rate)
        assert np.array_equal(fast.fg, ref.fg) and np.array_equal(fast.bg, ref.bg)
        assert np.array_equal(fast._p_fg, ref._p_fg)
        assert np.array_equal(fast.learned, ref.learned)
    assert fast.learned.sum() >= n_parts - 1 and not fast.learned[1]  # the tiny one never


def test_update_edge_cases_match_the_loop() -> None:
    rng = np.random.default_rng(4)
    bins, part_index, region, _ = _frame(rng, 3)
    for parts in (np.array([], int), np.array([0, 0, 2]), np.array([2, 0, 2, 2])):
        fast, ref = PartColourModels(3), PartColourModels(3)
        fast.update(bins, part_index, region, parts)
        _reference_update(ref, bins, part_index, region, parts, None, None)
        assert np.array_equal(fast.fg, ref.fg) and np.array_equal(fast._p_fg, ref._p_fg)
    # a region that is all one part: nothing to tell it from, nothing learned
    only = np.zeros_like(part_index)
    m = PartColourModels(3)
    m.update(bins, only, region, np.array([0]))
    assert not m.learned.any()
    with pytest.raises(ValueError):
        m.update(bins, part_index, region, np.array([3]))
