"""A part's first colour model is not learned while a hand moves a large part.

Car seed 16: the seats, unlearned when the body shell left, learned fully from the first
confident frame, with the shell still being lifted over them (what a hand carries is not in
the hand mask; the pose's hold says a large part is moving); a seat read -1 from then on and
was found gone 300 frames early.
"""

from __future__ import annotations

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import FrameState
from tests.pipeline.stand_in_pass import stand_in_pass

IDS = ["seat", "chassis"]
SEAT_BOX = (10, 16, 10, 16)  # y0, y1, x0, x1 at the stats resolution


def _frame(i: int, hand_at: tuple[int, int] | None, share: float = 0.0,
           p_seat: float = 0.9, big: bool = True) -> FrameState:
    f = FrameState(i, 100 - i, np.zeros((80, 80, 3), np.uint8), np.zeros((80, 80), bool),
                   None, set())  # type: ignore[arg-type]
    f.small_hands = np.zeros((40, 40), bool)
    if hand_at is not None:
        y, x = hand_at
        f.small_hands[y:y + 3, x:x + 3] = True
    f.stats = {0: (200 if big else 20, big, True, share, p_seat, SEAT_BOX),
               1: (400, True, True, 0.0, 0.9, (20, 39, 20, 39))}
    f.total_px = 600
    f.conf = 0.9
    f.free = {"seat"}
    f.bins = f.part_index = np.zeros((40, 40), np.int64)
    return f


def _learning_pass() -> tuple[BackwardPass, list[list[int]]]:
    bp = stand_in_pass(IDS, 0.9)
    taught: list[list[int]] = []
    bp.ex.colours.update = lambda bins, index, region, parts, hands: taught.append(  # type: ignore[attr-defined]
        sorted(int(p) for p in parts))
    bp.ex._region = lambda part_index: None  # type: ignore[attr-defined]
    return bp, taught


def test_an_unlearned_part_waits_for_the_hold_to_end() -> None:
    bp, taught = _learning_pass()
    bp.ex.colours.learned[0] = False  # the seat: unlearned when the shell left
    bp.st.hold_run = 12  # ... and the hand still moves the shell
    bp.learn_colours(_frame(90, hand_at=(36, 2)))
    assert taught == [[1]]  # the chassis learns, the seat waits
    bp.st.hold_run = 0  # the hold has ended: a hand next to the seat does not matter
    bp.learn_colours(_frame(89, hand_at=(18, 18)))
    assert taught[-1] == [0, 1]
    # a learned model learns on under a hold (it is only updated, at a low rate)
    bp.ex.colours.learned[0] = True
    bp.st.hold_run = 5
    bp.learn_colours(_frame(88, hand_at=(18, 18)))
    assert taught[-1] == [0, 1]
