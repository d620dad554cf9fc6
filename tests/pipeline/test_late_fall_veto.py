"""A detected part is moved back to an earlier fall of its evidence (BackwardPass._remove,
``late``) only if it was not judged there in between (PassState.judged_present, counted by
fall_time.judged_there): car seed 4's rear axle, a few pixels under its wheels until they
had gone, had its noise fall beside the hand taking a tyre off, 840 frames before it was
judged in its seat and then leaving."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.pass_state import PassState
from extractor.pipeline.sequence import SequenceSettings
from extractor.vision.removal import RemovalDetector


def _state() -> PassState:
    return PassState.start(["axle", "chassis"], np.eye(4), np.zeros((4, 4), bool),
                           RemovalDetector(), first_frame=2000, register_every=30)


def test_judged_present_counts_only_present_frames_between() -> None:
    st = _state()
    # read backwards: judged present from 550 down to 246, then below its level
    st.history["axle"] = [(f, 0.8, 0.3) for f in range(550, 245, -10)] + \
        [(f, 0.05, 0.3) for f in range(245, 239, -1)]
    assert st.judged_present("axle", 240, 1081) == 31
    assert st.judged_present("axle", 240, 400) == 15  # 390 .. 250
    assert st.judged_present("axle", 240, 246) == 0  # the frames below its level
    assert st.judged_present("chassis", 0, 10_000) == 0  # never judged


def test_a_part_seen_in_its_seat_after_the_fall_keeps_its_removal() -> None:
    """The settings' threshold against the two cases: seen there for weeks of frames (the
    axle) vetoes the earlier fall; a part judged only in the few frames that showed its
    seat empty (a column too small to judge until the camera turned) does not."""
    s = SequenceSettings()
    st = _state()
    st.history["axle"] = [(f, 0.8, 0.3) for f in range(550, 245, -10)]
    assert st.judged_present("axle", 240, 1081) >= s.late_present_frames
    st.history["column"] = [(f, 0.4, 0.3) for f in (300, 299, 298)] + \
        [(f, 0.02, 0.3) for f in range(297, 290, -1)]
    assert st.judged_present("column", 290, 900) < s.late_present_frames
