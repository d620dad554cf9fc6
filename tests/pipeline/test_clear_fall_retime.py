"""A detected part judged there just before its evidence fell is still moved back to that
fall when the fall is clear, beside a hand (BackwardPass._remove): car seed 16's steering
wheel, judged there a few frames before a hand took it, then too small to judge while its
seat read -0.5 to -0.9, and found gone only 270 frames later, once the hands working on
the seats beside it were clear. A fall that is not clear keeps the veto (a grille turned
edge-on by the camera: its last pixels mix with what is around it)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from tests.pipeline.stand_in_pass import stand_in_pass


@pytest.mark.parametrize("after, px, retimed", [
    (-0.7, 120, True),
    (0.05, 120, False),
    # ... nor a fall seen on a few pixels: noise (car seed 2's front axle, 4 pixels of it
    # beside a seat, "fell" 1100 frames before it left)
    (-0.7, 4, False),
])
def test_judged_just_before_a_clear_fall(after: float, px: int, retimed: bool) -> None:
    bp = stand_in_pass(["wheel"], 0.7, first_frame=1500)
    bp.ex.blockers = {"wheel": [frozenset()]}  # type: ignore[attr-defined]
    bp.ex.step_of = {}  # type: ignore[attr-defined]
    st = bp.st
    # read backwards: 0.7 until a hand takes it at 1405, then its seat reads ``after``
    for f in range(1500, 1130, -1):
        st.add_evidence("wheel", f, 0.7 if f > 1405 else after, px, bp.s.reference_frames)
    st.touches["wheel"] = [1407]
    # Eq. 1 judged it there at 1410 (just before the fall), then below its level at 1136
    st.history["wheel"] = [(1410, 0.6, 0.15)] + [(f, -0.7, 0.15) for f in range(1136, 1130, -1)]
    bp._remove(SimpleNamespace(stats={}, total_px=0, i=1131), "wheel", 1136)  # type: ignore[arg-type]
    assert ("wheel" in st.late) is retimed
    if retimed:
        assert abs(st.late["wheel"] - 1405) <= 5
