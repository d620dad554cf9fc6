"""A pose that does not explain the frame is no evidence that a part has gone."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import FrameState, looks_lost
from extractor.pipeline.sequence import SequenceSettings
from extractor.vision.removal import Verdict
from tests.pipeline.stand_in_pass import stand_in_pass

IDS = ["axle", "motor"]


def _pass() -> BackwardPass:
    """Both parts with learned colours and a reference level of 0.9, free to leave."""
    return stand_in_pass(IDS, 0.9)


def _frame(i: int, conf: float, good: float) -> FrameState:
    """The axle's colours gone from its footprint (P(O_k) -0.5), the motor's there (0.9), no
    hands anywhere; the pose's confidence ``conf`` against the running ``good``."""
    s = SequenceSettings()
    f = FrameState(i, 100 - i, np.zeros((80, 80, 3), np.uint8), np.zeros((80, 80), bool),
                   None, set(IDS))  # type: ignore[arg-type]
    f.small_hands = np.zeros((40, 40), bool)
    f.stats = {0: (120, True, True, 0.0, -0.5, (2, 8, 2, 30)),
               1: (400, True, True, 0.0, 0.9, (20, 39, 20, 39))}
    f.total_px = 520
    f.conf = conf
    f.lost = looks_lost(conf, good, s.lost_confidence, s.lost_share)
    return f


def test_a_pose_is_lost_under_a_share_of_the_running_good_confidence() -> None:
    assert looks_lost(0.45, 0.85, 0.15, 0.6)  # 0.45 < 0.6 * 0.85
    assert not looks_lost(0.55, 0.85, 0.15, 0.6)
    assert looks_lost(0.1, 0.0, 0.15, 0.6)  # under the absolute floor


def test_at_a_lost_pose_a_part_that_looks_gone_is_not_counted_gone() -> None:
    bp = _pass()
    for i in range(90, 80, -1):  # ten frames in a row at a pose drifted off the object
        f = _frame(i, conf=0.3, good=0.85)
        bp.judge_parts(f)
        # no verdict, but still a suspect (the hypotheses), and its history is kept for the
        # onset of a removal seen once the pose is good again ...
        assert "axle" not in f.observations and "axle" in f.below_uncounted
        assert f.observations["motor"].verdict is Verdict.PRESENT
        assert bp.st.detector.update(i, f.observations) == []
    assert [h[0] for h in bp.st.history["axle"]] == list(range(90, 80, -1))
    # ... and nothing of it goes into the fall clock
    assert "axle" not in bp.st.evidence


def test_at_a_tracked_pose_the_same_evidence_removes_the_part() -> None:
    bp = _pass()
    gone = []
    for i in range(90, 80, -1):
        f = _frame(i, conf=0.8, good=0.85)
        bp.judge_parts(f)
        assert f.observations["axle"].verdict is Verdict.BELOW
        gone += bp.st.detector.update(i, f.observations)
    assert gone[0] == ("axle", 90)  # after frames_below frames, from the first
    assert bp.st.evidence["axle"][0] == (90, -0.5)


def test_where_nothing_of_the_object_is_found_the_part_that_is_most_of_it_has_gone() -> None:
    # the pose is the part's own (what is left besides it is too small to judge), and its
    # footprint shows clearly something else: the object has gone
    bp = _pass()
    gone = []
    for i in range(90, 80, -1):
        f = _frame(i, conf=0.05, good=0.85)
        f.stats[0] = (1200, True, True, 0.0, -0.9, (2, 38, 2, 38))
        f.total_px = 1600
        bp.judge_parts(f)
        assert f.observations["axle"].verdict is Verdict.BELOW
        gone += bp.st.detector.update(i, f.observations)
    assert gone[0] == ("axle", 90)
    # ... but a pose that half misses it (a mix of its colours and others') says nothing
    bp = _pass()
    f = _frame(80, conf=0.05, good=0.85)
    f.stats[0] = (1200, True, True, 0.0, -0.05, (2, 38, 2, 38))
    f.total_px = 1600
    bp.judge_parts(f)
    assert "axle" not in f.observations
