"""A part seen gone while hands work next to it: its removal is found only once they are
clear, hundreds of frames later, and placed at its onset, in the order the frames were read."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.pass_state import PassState, in_reading_order
from extractor.pipeline.recovered import below_since, removal_onset
from extractor.vision.removal import RemovalDetector, RemovalSettings
from tests.pipeline.test_lost_pose import _frame, _pass


def test_the_onset_reaches_back_over_a_long_wait_for_the_hands_to_clear() -> None:
    bp = _pass()
    gone: list[tuple[str, int]] = []
    for i in range(900, 560, -1):  # read backwards: the axle looks gone from frame 900 on
        f = _frame(i, conf=0.8, good=0.85)
        if i > 580:  # for 320 frames a hand works beside it (on another part)
            f.small_hands[10, 34] = True
        bp.judge_parts(f)
        if i > 580:
            assert "axle" not in f.observations and "axle" in f.below_uncounted
        gone += bp.st.detector.update(i, f.observations)
    assert gone and gone[0][0] == "axle" and gone[0][1] <= 580  # found once the hands clear
    # ... and its removal began when it first looked gone, not a few dozen frames earlier
    onset = removal_onset(bp.st.history["axle"], gone[0][1], 0.9)
    assert onset == 900
    assert below_since(bp.st.history["axle"], gone[0][1]) == 900  # its place among the rest


def test_its_place_is_not_walked_back_over_frames_it_was_judged_there() -> None:
    # a thin column whose P(O_k) drifts just over its level (0.19; halfway to its reference
    # 0.38 is 0.285) for 60 frames before it is counted gone at 752: its onset walks back
    # over them (removal_onset's slow lift), its place in the order does not
    hist = [(f, 0.35, 0.19) for f in range(900, 820, -1)]
    hist += [(f, 0.22, 0.19) for f in range(820, 756, -1)]
    hist += [(f, 0.12, 0.19) for f in range(756, 740, -1)]
    assert removal_onset(hist, 752, 0.38) == 820
    assert below_since(hist, 752) == 756


def test_the_events_are_placed_in_the_order_their_frames_were_read() -> None:
    ids = ["seat", "tyre", "hub"]
    st = PassState.start(ids, np.eye(4), np.zeros((4, 4), bool),
                         RemovalDetector(RemovalSettings()), 1300, 60)
    # found: the tyre at 1100, the hub at 1000, then the seat, whose onset is 1215
    st.events = [("tyre", 1100, []), ("hub", 1000, []), ("seat", 1215, [])]
    st.gone_since = {"seat": 1212}
    st.present = set()
    st.seen_big = set(ids)
    seq = st.recovered(1301, [("seat",), ("hub", "tyre")], ids, 0.0)
    # forwards: the hub, the tyre, then the seat (it was put on last)
    assert [s.parts for s in seq.steps] == [("hub",), ("tyre",), ("seat",)]
    assert seq.steps[-1].frames == (1101, 1216)


def test_step_mates_stay_together_around_a_removal_found_late() -> None:
    # read backwards: the rear hub goes at 1000, its tyre at 960; a front hub seen gone
    # only from 980 (its removal found 300 frames late) falls between them
    events = [("hub_rl", 1000, []), ("hub_fl", 980, []), ("tyre_rl", 960, [])]
    step_of = {"hub_rl": 0, "tyre_rl": 0, "hub_fl": 1}
    got = in_reading_order(events, {}, step_of, 90)
    assert [e[0] for e in got] == ["hub_rl", "tyre_rl", "hub_fl"]
    # ... without the step's grouping, or with mates read far apart, the frames decide
    assert [e[0] for e in in_reading_order(events, {}, step_of, 30)] == \
        ["hub_rl", "hub_fl", "tyre_rl"]
    assert [e[0] for e in in_reading_order(events, {})] == ["hub_rl", "hub_fl", "tyre_rl"]
    # the block sits at its first mate's place: a part read between the mates' frames
    # but before the first of them stays before the block
    events = [("seat", 1010, []), ("tyre_rl", 960, []), ("hub_rl", 1000, [])]
    assert [e[0] for e in in_reading_order(events, {}, step_of, 90)] == \
        ["seat", "hub_rl", "tyre_rl"]
    # and the onset frames (gone_since) are what counts, not the frames found
    assert [e[0] for e in in_reading_order([("tyre_rl", 700, []), ("hub_fl", 980, []),
                                            ("hub_rl", 1000, [])],
                                           {"tyre_rl": 960}, step_of, 90)] == \
        ["hub_rl", "tyre_rl", "hub_fl"]
