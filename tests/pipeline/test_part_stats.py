"""Which footprints the pass may judge (SequenceExtractor._part_stats): a box of 25x25
pixels at the working size, and enough pixels in it for Eq. 1's mean to mean anything."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.part_colours import PartColourModels
from extractor.pipeline.pass_state import PartStats
from extractor.pipeline.sequence import SequenceExtractor, SequenceSettings


def _stats(part_index: np.ndarray) -> dict[int, PartStats]:
    ex = SequenceExtractor.__new__(SequenceExtractor)
    ex.settings = SequenceSettings()  # stats at half the working size: a 12.5-pixel box
    ex.ids = ["solid", "rim", "sparse"]
    ex.colours = PartColourModels(3)
    bins = np.zeros(part_index.shape, np.int64)
    return ex._part_stats(part_index, bins, np.zeros(part_index.shape, bool))


def _ring(idx: np.ndarray, part: int, x0: int, every: int = 1) -> None:
    """A 20x20 ring's outline (76 pixels), or every ``every``-th of its pixels."""
    ring = np.zeros(idx.shape, bool)
    ring[5:25, x0:x0 + 20] = True
    ring[6:24, x0 + 1:x0 + 19] = False
    ys, xs = np.nonzero(ring)
    idx[ys[::every], xs[::every]] = part


def test_solid_sliver_and_rim_of_too_few_pixels() -> None:
    idx = np.full((60, 120), -1, np.int32)
    idx[5:25, 5:25] = 0  # 400 px: solid
    _ring(idx, 1, 40)  # 76 px in its 20x20 box: a sliver, judged
    _ring(idx, 2, 80, every=3)  # 26 px in the same box: too few to judge at all
    out = _stats(idx)
    assert out[0][1] and out[0][2]  # big, solid
    assert out[1][1] and not out[1][2]  # big, a sliver
    assert out[2][0] == 26 and not out[2][1]
