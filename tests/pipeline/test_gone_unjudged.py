"""A part gone by its own clear fall, and not judged there since, learns nothing of its seat
(PassState.learns_nothing, used by BackwardPass.learn_colours) and keeps its colours over a
restart of the levels (PassState.restart_levels)."""

from __future__ import annotations

import numpy as np
import pytest

from extractor.pipeline.pass_state import PassState
from extractor.vision.removal import RemovalDetector

FRAMES = 12
MIN_PX = 31.25  # SequenceExtractor.judged_px at the default settings


def _state(series: list[tuple[int, float]], touches: list[int], px: int = 60) -> PassState:
    """The column's fall clock: ``series`` measured on ``px`` pixels each."""
    st = PassState.start(["column"], np.eye(4), np.zeros((8, 8), bool), RemovalDetector(),
                         999, 30)
    for frame, p_o in series:
        st.add_evidence("column", frame, p_o, px, FRAMES)
    st.touches["column"] = touches
    return st


# frames read backwards from 999: a steering column too small to judge, 0.9 until a hand
# takes it at 700, then its seat reads -0.5 (clear) or 0.2 (faint: a seat of its colour)
CLEAR = [(f, 0.9 if f > 700 else -0.5) for f in range(999, 500, -1)]
FAINT = [(f, 0.9 if f > 700 else 0.2) for f in range(999, 500, -1)]


def test_a_clear_fall_beside_a_hand_freezes_its_colours() -> None:
    assert _state(CLEAR, [702]).learns_nothing("column", -0.5, FRAMES, 0.8, MIN_PX)


def test_a_fall_on_a_few_pixels_is_noise() -> None:
    # an axle under its wheels: 5 pixels of it show; its clock "fell", the axle stayed
    st = _state(CLEAR, [702], px=5)
    assert not st.learns_nothing("column", -0.5, FRAMES, 0.8, MIN_PX)
    learned = np.ones(1, bool)
    st.restart_levels(learned, {"column": 0}, MIN_PX)
    assert not learned[0] and st.evidence["column"] == []


@pytest.mark.parametrize("series, touches, p_o", [
    (CLEAR, [702], 0.85),  # it reads like itself now: learning goes on
    (CLEAR, [950], -0.5),  # no hand near the fall: no part left there
    (FAINT, [702], 0.2),  # its seat never read like something else
])
def test_otherwise_it_learns(series: list[tuple[int, float]], touches: list[int],
                             p_o: float) -> None:
    assert not _state(series, touches).learns_nothing("column", p_o, FRAMES, 0.8, MIN_PX)


def test_judged_there_after_the_fall_it_learns_and_restarts() -> None:
    # a front bumper whose evidence "fell" beside the hand taking the rear bumper off, and
    # which Eq. 1 judged there afterwards: its fall was no departure
    st = _state(CLEAR, [702])
    st.history["column"] = [(650, 0.8, 0.15)]
    assert not st.learns_nothing("column", -0.5, FRAMES, 0.8, MIN_PX)
    learned = np.ones(1, bool)
    st.restart_levels(learned, {"column": 0}, MIN_PX)
    assert not learned[0] and st.evidence["column"] == []


def test_a_restart_keeps_the_colours_of_a_part_gone_by_its_fall() -> None:
    st = _state(CLEAR, [702])
    learned = np.ones(1, bool)
    st.restart_levels(learned, {"column": 0}, MIN_PX)
    assert learned[0] and st.evidence["column"] == CLEAR


def test_a_fall_before_a_gap_in_sight_is_judged_on_its_own_pixels() -> None:
    """An axle hidden by the seat lifted over it: its last pixels (10) read -1, it is out
    of sight for a while, and comes back on 80 pixels. The fall was seen on 10: noise."""
    for fall_px, expect in ((10, False), (60, True)):
        st = _state(CLEAR[:320], [702], px=fall_px)  # the clock down to frame 680
        for _ in range(40):
            st.note_sight("column", 0, 30)  # out of sight
        st.note_sight("column", 80, 30)  # back, on 80 pixels: the clock restarts
        assert st.fell_in_view["column"].frame <= 705 and st.evidence["column"] == []
        for f in range(640, 600, -1):
            st.add_evidence("column", f, -0.5, 80, FRAMES)
        assert st.gone_by_own_fall("column", MIN_PX) is expect


def test_a_fall_under_the_hand_that_takes_it_is_judged_on_what_follows() -> None:
    """Car seed 7: the hand covered the steering wheel as it fell (6 to 30 of its 100
    pixels showed for the first frames), then its empty seat showed on 90. The fall was
    seen on the pixels of the frames after it, not on the hand's few."""
    st = _state([], [702])
    for frame, p_o in CLEAR:
        st.add_evidence("column", frame, p_o, 8 if 690 < frame <= 700 else 90, FRAMES)
    assert st.learns_nothing("column", -0.5, FRAMES, 0.8, MIN_PX)


def test_a_fall_as_more_of_the_part_comes_into_view_is_noise() -> None:
    """Car seed 1: the front axle's end showed on 15 pixels beside the front right hub,
    and its model knew only those. Once the hub had gone, 75 pixels of the axle showed and
    read unlike that model (-0.6): a "fall" on 75 pixels, of a part seen on 15."""
    st = _state([], [702])
    for frame, p_o in CLEAR:
        st.add_evidence("column", frame, p_o, 15 if frame > 700 else 75, FRAMES)
    assert not st.learns_nothing("column", -0.5, FRAMES, 0.8, MIN_PX)
