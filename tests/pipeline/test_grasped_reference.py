"""A part's reference level stops being "surely there" once a hand has been on it.

Constructed frames with known truth: a black part on a dark grey chassis has its colours
learned, a hand touches it in the third frame of its reference, and it leaves in the fifth
(the hand took it; the footprint shows the chassis' grey from then on). Its reference and
its colour model's gate (part_colours.may_learn) follow PassState.level_known and
add_reference as the backward pass does (backward_pass.BackwardPass._judge, learn_colours).
Without the touch, the reference would take in the frames after the part left and the
model, learning with the gate open, the grey behind it: the part would look there forever.
"""

from __future__ import annotations

import numpy as np

from extractor.pipeline.part_colours import PartColourModels, colour_bins, may_learn
from extractor.pipeline.pass_state import PassState
from extractor.vision.removal import RemovalDetector
from tests.pipeline.test_part_colour_learning import CHASSIS, PART, H, W, _frame, _index

FRAMES, GRASP = 12, 3  # SequenceSettings.reference_frames, grasp_reference_frames


def _state() -> PassState:
    pose = np.eye(4)
    return PassState.start(["part", "chassis"], pose, np.zeros((H, W), bool),
                           RemovalDetector(), 0, 60)


def _watch(touch: bool, leaves: int = 5, n: int = 40) -> tuple[list[float], list[bool]]:
    """P(O_k) per frame and whether the frame judged the part below its level."""
    rng = np.random.default_rng(0)
    st = _state()
    models = PartColourModels(2, bits=4)
    idx = _index()
    region = np.ones((H, W), bool)
    # its colours are learned in one frame with it in its seat
    models.update(colour_bins(_frame(rng, 25), 4), idx, region, np.array([PART, CHASSIS]))
    p_os, below = [], []
    for f in range(n):
        bins = colour_bins(_frame(rng, 25 if f < leaves else 55), 4)
        p_o = float(models.pf_minus_pb(PART, bins[idx == PART]).mean())
        if touch and f == 2:
            st.grasped.add("part")  # a hand on it (backward_pass._size_up)
        ref = st.reference["part"]
        judged = st.level_known("part", FRAMES, GRASP)
        if not judged:
            st.add_reference("part", p_o, FRAMES, 0.25)
        is_below = judged and p_o < min(0.15, 0.5 * float(np.median(ref)))
        if judged and not is_below:
            st.add_reference("part", p_o, FRAMES, 0.25)
        p_os.append(p_o)
        below.append(is_below)
        learn = [CHASSIS]
        frames = GRASP if "part" in st.grasped else FRAMES
        if not is_below and may_learn(p_o, ref, t_track=0.7, share=0.8, frames=frames):
            learn.append(PART)
        models.update(bins, idx, region, np.array(learn))
    return p_os, below


def test_touched_part_is_judged_against_the_values_before_the_touch() -> None:
    p_os, below = _watch(touch=True)
    assert min(p_os[:5]) > 0.7
    assert not any(below[:5])
    assert all(below[5:])  # gone, frame after frame: Eq. 1 sees the removal


def test_untouched_reference_takes_in_what_was_behind_the_part() -> None:
    # the behaviour the rule prevents: the reference is open for 12 frames whatever
    # happens, the model learns the grey, and the part never looks gone
    p_os, below = _watch(touch=False)
    assert not any(below)
    assert np.median(p_os[20:]) > 0.5


def test_level_known_needs_the_values_from_before_the_touch() -> None:
    st = _state()
    st.reference["part"] = [0.9, 0.9]
    assert not st.level_known("part", FRAMES, GRASP)
    st.grasped.add("part")
    assert not st.level_known("part", FRAMES, GRASP)  # two values are too few
    st.reference["part"].append(0.9)
    assert st.level_known("part", FRAMES, GRASP)
    st.grasped.clear()
    assert not st.level_known("part", FRAMES, GRASP)
    st.reference["part"] = [0.9] * FRAMES
    assert st.level_known("part", FRAMES, GRASP)


def test_restart_and_removal_forget_the_touch() -> None:
    st = _state()
    st.grasped.update({"part", "chassis"})
    st.restart_levels(np.ones(2, bool), {"part": 0, "chassis": 1})
    assert not st.grasped
    st.grasped.add("part")
    st.forget_removed("part", set())
    assert not st.grasped


def test_a_low_completed_reference_is_colourless() -> None:
    st = _state()
    st.learned_for_reference.add("part")  # its colours were learned in those frames
    for _ in range(FRAMES):
        st.add_reference("part", 0.1, FRAMES, 0.25)
    assert "part" in st.colourless
    st.add_reference("part", 0.9, FRAMES, 0.25)  # complete: no more values
    assert len(st.reference["part"]) == FRAMES
