"""The pose held while a hand moves a large part is no evidence about the other parts."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import FrameState, PassState
from extractor.pipeline.sequence import SequenceSettings
from extractor.vision.removal import RemovalDetector, Verdict

IDS = ["axle", "motor"]


def _pass() -> BackwardPass:
    """A BackwardPass on a stand-in extractor: two parts, both with learned colours and a
    reference level of 0.9 (surely there until now), both free to leave."""
    s = SequenceSettings()
    ex = SimpleNamespace(index={p: i for i, p in enumerate(IDS)}, trace=None,
                         colours=SimpleNamespace(learned=np.ones(len(IDS), bool)))
    bp = BackwardPass.__new__(BackwardPass)
    bp.ex, bp.s, bp.rs = ex, s, s.removal  # type: ignore[assignment]
    st = PassState.start(IDS, np.eye(4), np.zeros((8, 8), bool), RemovalDetector(s.removal),
                         100, s.register_every)
    for p in IDS:
        st.reference[p] = [0.9] * s.reference_frames
        st.early[p] = [0.9] * s.reference_frames
    bp.st = st
    return bp


def _frame(held: bool) -> FrameState:
    """Both parts' colours gone from their footprints (P(O_k) -0.5), no hands anywhere."""
    f = FrameState(90, 10, np.zeros((80, 80, 3), np.uint8), np.zeros((80, 80), bool),
                   None, set(IDS))  # type: ignore[arg-type]
    f.small_hands = np.zeros((40, 40), bool)
    f.stats = {0: (120, True, True, 0.0, -0.5, (2, 8, 2, 30)),
               1: (400, True, True, 0.0, -0.5, (20, 39, 20, 39))}
    f.conf, f.held = 0.4, held
    return f


def test_under_a_held_pose_only_the_held_part_is_judged() -> None:
    bp = _pass()
    bp.st.held_parts = {"motor"}
    f = _frame(held=True)
    bp.judge_parts(f)
    # the part in the hand may be seen leaving ...
    assert f.observations["motor"].verdict is Verdict.BELOW
    assert bp.st.evidence["motor"][-1] == (90, -0.5)
    # ... the axle, measured at a pose the camera has moved away from, says nothing:
    # neither a verdict nor a value for its fall clock
    assert "axle" not in f.observations
    assert "axle" not in bp.st.evidence
    assert "axle" not in bp.st.history


def test_a_tracked_pose_judges_every_part() -> None:
    bp = _pass()
    bp.st.held_parts = {"motor"}  # left over from an earlier hold
    f = _frame(held=False)
    bp.judge_parts(f)
    assert f.observations["axle"].verdict is Verdict.BELOW
    assert f.observations["motor"].verdict is Verdict.BELOW
    assert bp.st.evidence["axle"][-1] == (90, -0.5)
