"""A part under its removal level that still reads more like itself than its surroundings
(faint: P(O_k) >= clear_below) is not counted gone, nor is its count reset.

A dark steering column over a dark chassis hovers about its level for hundreds of frames
after it left (and, after a change of light, long before): five such frames in a row, with
frames too small to judge in between that reset nothing, made a removal out of noise.
"""

from __future__ import annotations

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import FrameState
from extractor.vision.removal import Verdict
from tests.pipeline.stand_in_pass import stand_in_pass

IDS = ["column", "chassis"]


def _pass() -> BackwardPass:
    """Both parts with learned colours and a reference level of 0.6, free to leave."""
    return stand_in_pass(IDS, 0.6)


def _frame(i: int, p_column: float) -> FrameState:
    f = FrameState(i, 100 - i, np.zeros((80, 80, 3), np.uint8), np.zeros((80, 80), bool),
                   None, {"column"})  # type: ignore[arg-type]
    f.small_hands = np.zeros((40, 40), bool)
    f.stats = {0: (120, True, True, 0.0, p_column, (2, 8, 2, 30)),
               1: (400, True, True, 0.0, 0.9, (20, 39, 20, 39))}
    f.total_px = 520
    f.conf = 0.9
    return f


def test_faint_frames_neither_count_nor_reset_and_clear_ones_count() -> None:
    bp = _pass()
    s = bp.s
    level = min(s.removal.t_removed, s.removal_share * 0.6)
    faint = (level + s.clear_below) / 2  # under the level, over clear_below
    assert s.clear_below < faint < level
    gone = []
    for i in range(90, 80, -1):
        f = _frame(i, faint)
        bp.judge_parts(f)
        assert "column" not in f.observations and "column" in f.below_uncounted
        gone += bp.st.detector.update(f.i, f.observations)
    assert gone == []
    assert len(bp.st.history["column"]) == 10  # kept for the onset of a later removal
    # clearly gone: five frames in a row count as usual
    for i in range(80, 75, -1):
        f = _frame(i, s.clear_below - 0.3)
        bp.judge_parts(f)
        assert f.observations["column"].verdict is Verdict.BELOW
        gone += bp.st.detector.update(f.i, f.observations)
    assert gone == [("column", 80)]
