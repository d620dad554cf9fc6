"""A part still there after the pass whose own evidence fell goes at its fall."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import PassState
from extractor.pipeline.sequence import SequenceSettings
from extractor.vision.removal import RemovalDetector


def _pass(evidence: dict[str, list[tuple[int, float]]],
          touches: dict[str, list[int]]) -> BackwardPass:
    s = SequenceSettings()
    ids = sorted(evidence)
    bp = BackwardPass.__new__(BackwardPass)
    bp.s = s
    bp.ex = SimpleNamespace(blockers={p: [frozenset()] for p in ids})  # type: ignore[assignment]
    st = PassState.start(ids, np.eye(4), np.zeros((8, 8), bool), RemovalDetector(s.removal),
                         999, s.register_every)
    st.events = [("chassis", 30, [])]
    st.evidence, st.touches = evidence, touches
    bp.st = st
    return bp


def test_a_leftover_whose_evidence_fell_next_to_a_hand_goes_at_the_fall() -> None:
    # frames read backwards from 999: 0.9 until frame 700, then -0.5 for good; a hand at 702
    fell = [(f, 0.9 if f > 700 else -0.5) for f in range(999, 400, -1)]
    flat = [(f, 0.9) for f in range(999, 400, -1)]
    bp = _pass({"column": fell, "wheel": flat}, {"column": [702], "wheel": [702]})
    bp.finish()
    assert bp.st.events[1] == ("column", 0, [])
    assert abs(bp.st.late["column"] - 700) <= 5  # the 9-frame median window
    # the other's evidence never fell: it was there before the video began
    assert bp.st.present == {"wheel"} and "wheel" not in bp.st.late


def test_a_fall_with_no_hand_near_it_is_no_removal() -> None:
    fell = [(f, 0.9 if f > 700 else -0.5) for f in range(999, 400, -1)]
    bp = _pass({"column": fell}, {"column": [900]})
    bp.finish()
    assert bp.st.present == {"column"} and len(bp.st.events) == 1


def test_a_restart_keeps_a_clear_fall_and_places_the_leftover_at_it() -> None:
    # the column's evidence fell clearly at ~700; then a large part's removal restarted
    # every level: the column's colours and evidence are kept (started again, its model
    # would learn its empty seat and read "there"), and its fall places it
    fell = [(f, 0.9 if f > 700 else -0.5) for f in range(999, 400, -1)]
    bp = _pass({"column": fell}, {"column": [702]})
    bp.st.evidence_px["column"] = [60] * len(fell)  # measured on 60 pixels each
    learned = np.ones(1, bool)
    bp.st.restart_levels(learned, {"column": 0}, 31.25)
    assert learned[0] and bp.st.evidence["column"] == fell
    bp.finish()
    assert abs(bp.st.late["column"] - 700) <= 5 and not bp.st.present


def test_a_faint_fall_places_nothing_before_or_after_the_levels_restart() -> None:
    """A dark column over a dark chassis: its evidence goes from 0.6 to 0.2 beside a hand
    and stays there; its seat never reads like something else, so it is not placed at that
    "fall" (it goes where the author's steps put it), before or after a restart, and a
    restart starts its colours again."""
    faint = [(f, 0.6 if f > 700 else 0.2) for f in range(999, 400, -1)]
    bp = _pass({"column": faint}, {"column": [702]})
    assert bp.st.fall_of_part("column") is not None  # the drop is there ...
    bp.finish()
    assert bp.st.present == {"column"} and "column" not in bp.st.late  # ... but not clear
    bp = _pass({"column": faint}, {"column": [702]})
    learned = np.ones(1, bool)
    bp.st.restart_levels(learned, {"column": 0})
    assert not learned[0] and bp.st.evidence["column"] == []
    bp.finish()
    assert bp.st.present == {"column"}
