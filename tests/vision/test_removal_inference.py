"""Eq. 1, occlusion skipping, removal runs and graph-based inference on constructed data."""

from __future__ import annotations

import numpy as np
import pytest

from extractor.vision.inference import infer_hidden_removals, is_free, required_before
from extractor.vision.removal import (
    RemovalDetector,
    RemovalSettings,
    Verdict,
    footprint_is_solid,
    may_update_histogram,
    observe_part,
)

H, W = 120, 160


def _rect(y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def test_eq1_is_the_mean_over_footprint_minus_hands() -> None:
    rng = np.random.default_rng(0)
    diff = rng.uniform(-1, 1, (H, W))
    fp = _rect(20, 80, 30, 100)
    hands = _rect(20, 40, 30, 100)  # a third of the footprint
    obs = observe_part(diff, fp, hands)
    want = diff[fp & ~hands].mean()
    assert obs.confidence == pytest.approx(want)
    assert obs.hand_share == pytest.approx(1 / 3)


def test_present_part_and_removed_part() -> None:
    fp = _rect(20, 80, 30, 100)
    present = np.where(fp, 0.8, -0.5)  # part colours match the part's histogram
    gone = np.where(fp, -0.4, -0.5)  # footprint now looks like background
    assert observe_part(present, fp, None).verdict is Verdict.PRESENT
    assert observe_part(gone, fp, None).verdict is Verdict.BELOW
    s = RemovalSettings(t_removed=-0.5)  # thresholds are settings
    assert observe_part(gone, fp, None, s).verdict is Verdict.PRESENT


def test_frames_mostly_under_hands_are_skipped() -> None:
    fp = _rect(20, 80, 30, 100)
    gone = np.full((H, W), -0.5)
    hands = _rect(20, 55, 30, 100)  # 35/60 of the rows: 58 % hidden
    obs = observe_part(gone, fp, hands)
    assert obs.verdict is Verdict.OCCLUDED and obs.confidence is None
    assert observe_part(gone, fp, _rect(20, 45, 30, 100)).verdict is Verdict.BELOW  # 42 %


def test_small_footprints_are_undetectable() -> None:
    diff = np.zeros((H, W))
    assert observe_part(diff, _rect(10, 34, 10, 60), None).verdict is Verdict.UNDETECTABLE
    assert observe_part(diff, _rect(10, 35, 10, 35), None).verdict is Verdict.BELOW
    assert observe_part(diff, np.zeros((H, W), bool), None).verdict is Verdict.OFFSCREEN


def test_a_rim_of_few_pixels_in_a_large_box_is_undetectable() -> None:
    """A hub's rim around its tyre: a 40x40 box, but only its outline's pixels. Under
    min_judged_fill of 25x25 (125 pixels) it is not judged; a thicker ring is (a sliver)."""
    diff = np.full((H, W), -0.5)
    box = _rect(10, 50, 10, 50)
    rim = box & ~_rect(11, 49, 11, 49)  # 156 pixels
    thin = rim & (np.add.outer(np.arange(H), np.arange(W)) % 2 == 0)  # every other: 78
    assert observe_part(diff, thin, None).verdict is Verdict.UNDETECTABLE
    assert observe_part(diff, rim, None).verdict is Verdict.BELOW


def test_histograms_update_only_above_t_track() -> None:
    fp = _rect(20, 80, 30, 100)
    s = RemovalSettings()
    assert may_update_histogram(observe_part(np.full((H, W), 0.9), fp, None), s)
    assert not may_update_histogram(observe_part(np.full((H, W), 0.5), fp, None), s)


def test_detector_needs_a_run_and_ignores_skipped_frames() -> None:
    s = RemovalSettings(frames_below=3)
    det = RemovalDetector(s)
    fp = _rect(20, 80, 30, 100)
    below = observe_part(np.full((H, W), -0.2), fp, None)
    above = observe_part(np.full((H, W), 0.6), fp, None)
    hidden = observe_part(np.full((H, W), -0.2), fp, _rect(0, 120, 0, 160))
    events = []
    seq = [above, below, below, above, below, hidden, below, hidden, below]
    for i, obs in enumerate(seq):
        events += det.update(i, {"wheel": obs})
    # The first run (frames 1-2) is broken by frame 3; the second run starts at frame 4 and
    # survives the two occluded frames to reach three informative frames at frame 8.
    assert events == [("wheel", 4)]


# -- inference on the assembly graph ------------------------------------------------------------

# A plate held by two screws from above, a cover over the screws, a knob on the cover.
#   direction 0 = up, 1 = down, 2 = sideways
BLOCKERS = {
    "plate": [frozenset({"screw1", "screw2", "cover"}), frozenset({"base"}),
              frozenset({"screw1", "screw2"})],
    "screw1": [frozenset({"cover"}), frozenset({"plate", "base"}), frozenset({"plate"})],
    "screw2": [frozenset({"cover"}), frozenset({"plate", "base"}), frozenset({"plate"})],
    "cover": [frozenset({"knob"}), frozenset({"plate"}), frozenset({"plate", "knob"})],
    "knob": [frozenset(), frozenset({"cover"}), frozenset({"cover"})],
    "base": [frozenset({"plate"}), frozenset(), frozenset({"plate"})],
}
ALL = set(BLOCKERS)
BIG = frozenset({"cover", "knob", "base", "plate"})  # footprints large enough to be seen leaving


def test_is_free() -> None:
    assert is_free("knob", ALL, BLOCKERS)
    assert not is_free("plate", ALL, BLOCKERS)
    assert is_free("plate", ALL - {"screw1", "screw2", "cover"}, BLOCKERS)


def test_required_before_is_the_transitive_blocking_set() -> None:
    needed, waits = required_before("plate", ALL, BLOCKERS, detectable=BIG)
    # sideways (screws only) is cheaper than up (screws + cover) and both screws wait for the
    # cover, which waits for the knob.
    assert needed == {"screw1", "screw2", "cover", "knob"}
    assert waits["screw1"] == {"cover"} and waits["cover"] == {"knob"}


def test_inferred_steps_follow_hands_and_group_ties() -> None:
    present = ALL - {"knob", "cover"}  # knob and cover already seen leaving
    steps = infer_hidden_removals("plate", present, BLOCKERS, {"screw1": 0.3, "screw2": 0.3},
                                  detectable=BIG)
    assert steps == [["screw1", "screw2"]]
    steps = infer_hidden_removals("plate", present, BLOCKERS, {"screw1": 0.1, "screw2": 0.4},
                                  detectable=BIG)
    assert steps == [["screw2"], ["screw1"]]


def test_inferred_order_respects_blocking_before_hands() -> None:
    steps = infer_hidden_removals("plate", ALL, BLOCKERS,
                                  {"screw1": 0.9, "screw2": 0.9, "cover": 0.1, "knob": 0.0},
                                  detectable=BIG)
    assert steps == [["knob"], ["cover"], ["screw1", "screw2"]]


def test_inference_never_loops_on_interlocked_parts() -> None:
    lock = {"a": [frozenset({"b"})], "b": [frozenset({"a"})], "c": [frozenset({"a"})]}
    steps = infer_hidden_removals("c", {"a", "b", "c"}, lock, {})
    assert sorted(p for s in steps for p in s) == ["a", "b"]


def test_inferred_steps_follow_when_the_hands_were_there() -> None:
    present = ALL - {"knob", "cover"}
    # the hands were on screw2 early in the disassembly and on screw1 later: screw2 left
    # first although the hands spent longer over screw1
    steps = infer_hidden_removals("plate", present, BLOCKERS, {"screw1": 0.9, "screw2": 0.2},
                                  detectable=BIG, hand_time={"screw1": 40.0, "screw2": 10.0})
    assert steps == [["screw2"], ["screw1"]]
    # a part the hands never reached comes after those they did; unreached parts form a step
    steps = infer_hidden_removals("plate", ALL, BLOCKERS, {"knob": 0.5, "cover": 0.5},
                                  detectable=BIG, hand_time={"knob": 3.0, "cover": 8.0})
    assert steps == [["knob"], ["cover"], ["screw1", "screw2"]]


def test_inferred_time_order_still_respects_blocking() -> None:
    # the hands over the screws first cannot put them before the cover that holds them in
    steps = infer_hidden_removals("plate", ALL, BLOCKERS,
                                  {"screw1": 0.9, "screw2": 0.9, "cover": 0.1, "knob": 0.1},
                                  detectable=BIG,
                                  hand_time={"screw1": 1.0, "screw2": 2.0, "cover": 5.0,
                                             "knob": 9.0})
    assert steps == [["knob"], ["cover"], ["screw1"], ["screw2"]]


def test_thin_footprints_are_judged_but_not_solid() -> None:
    diff = np.zeros((H, W))
    s = RemovalSettings(min_footprint_fill=0.5)
    # a 2 px wide frame around a 30x30 box: 30x30 bounds but only 224 pixels (< 0.5 * 625)
    ring = _rect(10, 40, 10, 40) & ~_rect(12, 38, 12, 38)
    assert observe_part(diff, ring, None, s).verdict is Verdict.BELOW  # judged all the same
    assert not footprint_is_solid(ring, s.min_footprint_px, s.min_footprint_fill)
    assert footprint_is_solid(ring, s.min_footprint_px, 0.3)
    assert footprint_is_solid(_rect(10, 40, 10, 40), s.min_footprint_px, s.min_footprint_fill)
    assert not footprint_is_solid(_rect(10, 20, 10, 60), s.min_footprint_px, 0.0)  # 10 px high
