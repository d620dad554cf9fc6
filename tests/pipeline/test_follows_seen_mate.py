"""An inferred part follows a step-mate seen leaving before it (BackwardPass._remove with
fall_time.mate_fall's follow_frames): car seed 16's left taillight, too small to judge, was
inferred when the body shell left 400 frames later and split from its mate, seen leaving 35
frames before it. The part whose removal inferred it is not such a mate: the shell's
screws, never seen, stay with the shell."""

from __future__ import annotations

from types import SimpleNamespace

from tests.pipeline.stand_in_pass import stand_in_pass


def _shell_removed(tail_evidence: list[tuple[int, float]]) -> dict[str, int]:
    """The shell (blocked by the left taillight and a screw) found gone at 1459, the right
    taillight seen leaving at 1863 before: the inferred parts' fall_of."""
    ids = ["shell", "screw", "tail_l", "tail_r"]
    bp = stand_in_pass(ids, 0.9, first_frame=2000)
    bp.ex.blockers = {"shell": [frozenset({"tail_l", "screw"})], "screw": [frozenset()],  # type: ignore[attr-defined]
                      "tail_l": [frozenset()], "tail_r": [frozenset()]}
    bp.ex.step_of = {"shell": frozenset({"shell", "screw"}),  # type: ignore[attr-defined]
                     "screw": frozenset({"shell", "screw"}),
                     "tail_l": frozenset({"tail_l", "tail_r"}),
                     "tail_r": frozenset({"tail_l", "tail_r"})}
    st = bp.st
    st.present.discard("tail_r")
    st.events.append(("tail_r", 1863, []))
    st.undetectable |= {"screw", "tail_l"}
    for f, v in tail_evidence:
        st.add_evidence("tail_l", f, v, 50, bp.s.reference_frames)
    st.touches["tail_l"] = list(range(1843, 1812, -1))
    bp._remove(SimpleNamespace(stats={}, total_px=0, i=1455), "shell", 1459)  # type: ignore[arg-type]
    assert [e[0] for e in st.events] == ["tail_r", "shell"]
    return st.fall_of


def test_the_second_taillight_goes_where_its_evidence_followed_its_mate() -> None:
    # 0.95 until the hand took it at 1830, then 0.6 on its seat until out of sight at 1775
    ev = [(f, 0.95 if f > 1830 else 0.6) for f in range(1984, 1775, -1)]
    fall_of = _shell_removed(ev)
    assert abs(fall_of["tail_l"] - 1830) <= 5  # within half a median window
    assert "screw" not in fall_of  # never seen: it stays with the shell that inferred it


def test_one_still_there_long_after_its_mate_stays_with_the_shell() -> None:
    # its seat showed it until 1700, far more than mates_frames after its mate: no follow
    ev = [(f, 0.95 if f > 1700 else 0.6) for f in range(1984, 1600, -1)]
    assert "tail_l" not in _shell_removed(ev)
