"""The part a hand is lifting off, and the parts a hand covers, on constructed series.

A body shell lifted off holds the camera pose (backward_pass.BackwardPass.hold) while the
hand carries it away: the "hand near" rule, which keeps a part's "gone" doubtful while a
hand could be carrying something across it, must not apply to the carried part itself
(PassState.carried), or the hold (kept while the part is thought present) and the doubt
(kept while a hand is within the shell's own size, i.e. anywhere) keep each other up for
the whole hold. And the outline evidence (the model without a part fitting clearly better,
PassState.count_beaten) says nothing while the part is mostly under a hand, as Eq. 1 does
not: a hand mask over a motor cuts its outline out of the frame.
"""

from __future__ import annotations

import numpy as np

from extractor.pipeline.pass_state import PassState
from extractor.vision.removal import RemovalDetector

FRAMES_BELOW = 5  # RemovalSettings.frames_below
MARGIN = 0.2  # SequenceSettings.hypothesis_evidence


def _state() -> PassState:
    return PassState.start(["shell", "motor", "chassis"], np.eye(4), np.zeros((4, 4), bool),
                           RemovalDetector(), 100, 60)


def test_only_the_part_whose_move_holds_the_pose_is_carried() -> None:
    st = _state()
    st.held_parts = {"shell"}
    assert not st.carried("shell")  # no hold now
    assert st.doubts_near("shell", lost=False)
    st.hold_run = 3
    assert st.carried("shell")
    assert not st.carried("motor")
    # a hand near the carried shell does not make its "gone" doubtful, unless the held
    # pose does not explain the frame (the footprint is off the object, not on its seat)
    assert not st.doubts_near("shell", lost=False)
    assert st.doubts_near("shell", lost=True)
    assert st.doubts_near("motor", lost=False)


def test_a_carried_part_that_was_the_object_is_gone_even_at_a_lost_pose() -> None:
    """The last large part carried away (a base lifted off the table): nothing is left to
    explain the frame, so the pose looks lost, yet its seat clearly shows something else
    (object_gone) and a hand near it is the hand carrying it."""
    st = _state()
    st.held_parts = {"shell"}
    st.hold_run = 12
    assert not st.doubts_near("shell", lost=True, object_gone=True)
    assert st.doubts_near("shell", lost=True, object_gone=False)
    # what is not carried stays doubtful: the hand may be carrying something across it
    assert st.doubts_near("motor", lost=True, object_gone=True)
    st.hold_run = 0  # no hold: nothing is carried
    assert st.doubts_near("shell", lost=True, object_gone=True)


def _beaten(covered_from: int | None) -> list[tuple[str, int]]:
    """Frames 100, 99, ...: the model without the motor fits 0.25 better than the whole
    one for 8 frames; from frame index ``covered_from`` on a hand covers the motor."""
    st = _state()
    rng = np.random.default_rng(1)
    gone: list[tuple[str, int]] = []
    for k in range(8):
        full = 0.55 + 0.02 * rng.standard_normal()
        covered = {"motor"} if covered_from is not None and k >= covered_from else set()
        st.count_beaten(100 - k, ["motor"], [full, full + 0.25], MARGIN, covered)
        gone += st.gone_by_outline(10, FRAMES_BELOW)
    return gone


def test_the_outline_counts_a_part_gone_when_no_hand_covers_it() -> None:
    assert _beaten(None) == [("motor", 100)]


def test_a_covered_part_is_not_beaten_and_its_count_waits() -> None:
    assert _beaten(0) == []  # under the hand all along: no evidence
    # covered after 3 frames of evidence: the count neither grows nor restarts
    st_gone = _beaten(3)
    assert st_gone == []
    st = _state()
    for k in range(3):
        st.count_beaten(100 - k, ["motor"], [0.5, 0.8], MARGIN)
    for k in range(3, 6):
        st.count_beaten(100 - k, ["motor"], [0.5, 0.8], MARGIN, {"motor"})
    assert st.beaten["motor"] == [100, 3]
    st.count_beaten(94, ["motor"], [0.5, 0.8], MARGIN)
    st.count_beaten(93, ["motor"], [0.5, 0.8], MARGIN)
    assert st.gone_by_outline(10, FRAMES_BELOW) == [("motor", 100)]
