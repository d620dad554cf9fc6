"""A part back in sight after the camera went round it: its fall clock starts again."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.fall_time import fall_frame
from extractor.pipeline.pass_state import PassState
from extractor.vision.removal import RemovalDetector, RemovalSettings

GAP = 30


def _state() -> PassState:
    return PassState.start(["head"], np.eye(4), np.zeros((4, 4), bool),
                           RemovalDetector(RemovalSettings()), 3000, 60)


def _see(st: PassState, frames: range, p_o: float, n_px: int = 30, seed: int = 0) -> None:
    """``frames`` read backwards with the part's footprint ``n_px`` (0: out of sight) and,
    where it is in sight, its P(O_k) about ``p_o``; a hand always near."""
    rng = np.random.default_rng(seed)
    for i in frames:
        st.note_sight("head", n_px, GAP)
        st.touches.setdefault("head", []).append(i)
        if n_px >= 4:
            st.evidence.setdefault("head", []).append((i, p_o + float(rng.normal(0, 0.1))))


def test_the_values_in_another_light_are_no_fall() -> None:
    st = _state()
    _see(st, range(2100, 2000, -1), 0.9)  # seen from the front: 0.9
    _see(st, range(2000, 1800, -1), 0.0, n_px=2)  # the camera goes round: out of sight
    _see(st, range(1800, 1700, -1), 0.05, seed=1)  # back, in another light: about 0
    _see(st, range(1700, 1600, -1), -0.9, seed=2)  # it has left
    # the clock started again at 1800, from a level that tells nothing: no fall (the graph
    # places it) ... where one clock over the whole series fell at the gap
    assert st.fall_of_part("head") is None
    whole = [(i, 0.9) for i in range(2100, 2000, -1)]
    whole += [(i, 0.05) for i in range(1800, 1700, -1)] + [(i, -0.9) for i in range(1700, 1600, -1)]
    fell = fall_frame(whole, touches=list(range(2100, 1600, -1)))
    assert fell is not None and abs(fell - 2000) <= 5


def test_a_fall_seen_before_the_part_went_out_of_sight_is_kept() -> None:
    st = _state()
    _see(st, range(2100, 2000, -1), 0.9)
    _see(st, range(2000, 1940, -1), -0.8, seed=1)  # it left at 2000 ...
    _see(st, range(1940, 1800, -1), 0.0, n_px=0)  # ... out of sight ...
    _see(st, range(1800, 1700, -1), 0.9, seed=2)  # ... its seat, from behind, like it
    assert st.fall_of_part("head") is not None
    assert abs(st.fall_of_part("head") - 2000) <= 5
    assert not st.evidence["head"][0][0] > 1800  # the clock restarted


def test_a_hand_over_it_is_not_out_of_sight() -> None:
    st = _state()
    _see(st, range(2100, 2000, -1), 0.9)
    for _ in range(60):  # the hand covers it: its footprint is still there
        st.note_sight("head", 30, GAP)
    _see(st, range(1940, 1800, -1), -0.8, seed=1)
    assert st.evidence["head"][0][0] == 2100  # one clock: its fall is found
    fell = st.fall_of_part("head")
    assert fell is not None and abs(fell - 2000) <= 5
