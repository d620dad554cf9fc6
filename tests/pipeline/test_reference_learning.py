"""A part's low reference level makes it colourless only where its colours were learned in
some of its frames, and its fall clock reads the colours it knew while a restart of the
levels waits to learn them afresh.

Car seed 16: a rear axle seen whole for the first time in unsure frames (confidence 0.4 to
0.6) read -0.8 on the model of its end; its reference made it colourless, it was never
judged, and the chassis could not leave without it. Car seed 9: the steering wheel, taken
in the unsure frames after the body shell had gone, read 0.7 and then -0.7 on its old
model, but nothing recorded that until it learned afresh, from its empty seat.
"""

from __future__ import annotations

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import FrameState
from tests.pipeline.stand_in_pass import stand_in_pass

IDS = ["axle", "chassis"]


def _pass() -> BackwardPass:
    bp = stand_in_pass(IDS, 0.9)
    bp.st.reference["axle"] = []  # judged for the first time now
    return bp


def _frame(i: int, conf: float, p_axle: float) -> FrameState:
    # the axle is not free to leave (the chassis's frame set is empty): it is known
    # present, so its own P(O_k) sets its level
    f = FrameState(i, 100 - i, np.zeros((80, 80, 3), np.uint8), np.zeros((80, 80), bool),
                   None, set())  # type: ignore[arg-type]
    f.small_hands = np.zeros((40, 40), bool)
    f.stats = {0: (200, True, True, 0.0, p_axle, (2, 8, 2, 30)),
               1: (400, True, True, 0.0, 0.9, (20, 39, 20, 39))}
    f.total_px = 600
    f.conf = conf
    return f


def _judge_and_learn(bp: BackwardPass, f: FrameState) -> None:
    bp.ex.colours.update = lambda *a, **k: None  # type: ignore[attr-defined]
    bp.ex._region = lambda part_index: None  # type: ignore[attr-defined]
    f.bins = f.part_index = np.zeros((40, 40), np.int64)
    bp.judge_parts(f)
    bp.learn_colours(f)


def test_a_low_reference_no_frame_of_which_taught_the_colours_starts_again() -> None:
    bp = _pass()
    n = bp.s.reference_frames
    for i in range(90, 90 - n, -1):  # unsure frames: nothing learns
        _judge_and_learn(bp, _frame(i, 0.5, -0.8))
    assert bp.st.reference["axle"] == [] and "axle" not in bp.st.colourless
    # ... where its model learned from one of them (a confident frame), its colours cannot
    # tell it from its surroundings
    for k, i in enumerate(range(70, 70 - n, -1)):
        _judge_and_learn(bp, _frame(i, 0.9 if k == 3 else 0.5, -0.8))
    assert len(bp.st.reference["axle"]) == n and "axle" in bp.st.colourless


def test_the_clock_reads_the_old_colours_of_a_model_to_be_learned_afresh() -> None:
    bp = _pass()
    bp.st.evidence["axle"], bp.st.early["axle"] = [], []
    bp.ex.colours.learned[0] = False  # a restart of the levels: to be learned afresh
    bp.judge_parts(_frame(90, 0.5, 0.7))
    assert bp.st.evidence["axle"] == [(90, 0.7)]
    bp.ex.colours.trained[0] = False  # never learned: P(O_k) says nothing
    bp.judge_parts(_frame(89, 0.5, 0.0))
    assert bp.st.evidence["axle"] == [(90, 0.7)]
