"""fall_time: the fall of a small part's own evidence places it among the detected removals."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.fall_time import (
    fall_frame,
    fell_clearly,
    free_from,
    judged_there_at,
    mate_fall,
    place_by_fall,
    retime_late,
)


def _series(levels: list[tuple[int, float]], start: int = 1000, noise: float = 0.08,
            seed: int = 0) -> list[tuple[int, float]]:
    """(frame, P) read backwards from ``start``: ``levels`` = [(frames, mean P), ...]."""
    rng = np.random.default_rng(seed)
    out, f = [], start
    for n, mean in levels:
        for _ in range(n):
            out.append((f, float(mean + rng.normal(0.0, noise))))
            f -= 1
    return out


def test_the_fall_is_the_first_frame_of_the_drop_despite_noise_and_blips() -> None:
    s = _series([(40, 0.8), (30, 0.1)])
    s[20] = (s[20][0], -0.5)  # a one-frame blip (a hand's shadow) is not a fall
    s[21] = (s[21][0], -0.4)
    fell = fall_frame(s)
    assert fell is not None and abs(fell - (1000 - 40)) <= 4


def test_no_fall_without_a_drop_a_clear_early_level_or_enough_frames() -> None:
    assert fall_frame(_series([(80, 0.8)])) is None  # still there
    assert fall_frame(_series([(40, 0.2), (40, -0.5)])) is None  # colours never told it apart
    assert fall_frame(_series([(10, 0.8), (5, 0.0)])) is None  # too few frames to say


def test_timed_inferred_parts_are_placed_at_their_fall_among_the_detected_removals() -> None:
    # reading order (backwards): the taillights fell before the grille was seen leaving,
    # the headlight after it; all three were inferred when the shell left (they block it)
    events = [("rear_bumper", 2255, []), ("spoiler", 1909, [["s1", "s2"]]),
              ("grille", 1721, []),
              ("shell", 1458, [["screw"], ["tail_l", "tail_r"], ["head"]])]
    out, alone = place_by_fall(events, {"tail_l": 1850, "tail_r": 1860, "head": 1700})
    assert [e[0] for e in out] == ["rear_bumper", "spoiler", "tail_r", "tail_l", "grille",
                                   "head", "shell"]
    assert alone == {"tail_l", "tail_r", "head"}
    assert dict((e[0], e[2]) for e in out)["shell"] == [["screw"]]  # untimed: stays inferred
    assert dict((e[0], e[2]) for e in out)["spoiler"] == [["s1", "s2"]]


def test_a_part_that_fell_after_the_removal_needing_it_gone_stays_just_before_it() -> None:
    events = [("a", 900, []), ("b", 500, [["x"]])]
    out, alone = place_by_fall(events, {"x": 300})  # impossible by the graph: clamp
    assert [e[0] for e in out] == ["a", "x", "b"]
    assert out[1][1] == 501 and alone == {"x"}


def test_parts_placed_alone_are_still_reported_as_inferred() -> None:
    from extractor.pipeline.recovered import assemble_steps

    out, alone = place_by_fall([("grille", 1721, []), ("shell", 1458, [["head"]])],
                               {"head": 1800})
    steps = assemble_steps(out, [], 3000, alone)  # assembly order: shell, grille, head
    assert [(s.parts, s.inferred) for s in steps] == [
        (("shell",), ()), (("grille",), ()), (("head",), ("head",))]


def test_a_dip_that_comes_back_is_no_fall_the_later_one_that_stays_is() -> None:
    # a hand's shadow (or a part carried past) for 20 frames, then the real removal
    s = _series([(40, 0.8), (20, 0.1), (40, 0.8), (30, 0.05)])
    fell = fall_frame(s)
    assert fell is not None and abs(fell - (1000 - 100)) <= 4


def test_a_late_detection_moves_to_its_fall_in_reading_order() -> None:
    # the steering column fell at 1332, right after the wheel left (1401), but was judged
    # only at 414 when the camera showed it large enough; the seats went in between
    events = [("wheel", 1401, []), ("seat_r", 1192, []), ("seat_l", 1137, [["pin"]]),
              ("column", 414, [["clip"]]), ("motor", 400, [])]
    out = retime_late(events, {"column": 1332})
    assert [e[0] for e in out] == ["wheel", "column", "seat_r", "seat_l", "motor"]
    assert out[1] == ("column", 1332, [["clip"]])  # its inferred parts go with it
    assert retime_late(events, {}) == events


def test_a_part_is_free_only_once_its_blockers_have_gone() -> None:
    events = [("wheel", 1401, []), ("shell", 1458, [["screw"]]), ("seat", 1192, [])]
    # the column leaves upwards once the wheel is off, or sideways once the seat is
    blockers = {"column": [frozenset({"wheel"}), frozenset({"seat", "screw"})]}
    assert free_from("column", events, blockers) == 1400
    # a direction held only by parts still there is not cleared ...
    assert free_from("column", events[1:], blockers) == 1191
    # ... unless those hold nothing back (too small to judge)
    assert free_from("column", events[1:], {"column": [frozenset({"wheel", "nut"})]},
                     hidden={"wheel", "nut"}) is None
    assert free_from("column", events, {"column": [frozenset()]}) is None  # never held
    assert free_from("column", [], blockers) is None


def test_with_touches_a_fall_counts_only_next_to_a_hand_and_needs_to_hold_not_last() -> None:
    # 40 frames there, 70 gone, then 60 frames whose colours look like it again (its seat
    # seen from another side): without touches that is no fall (it did not stay down)
    s = _series([(40, 0.8), (70, -0.5), (60, 0.6)])
    assert fall_frame(s) is None
    fell = fall_frame(s, touches=list(range(975, 955, -1)))  # a hand over it up to 956
    assert fell is not None and abs(fell - (1000 - 40)) <= 4
    # the same fall with no hand anywhere near it is not the part leaving
    assert fall_frame(s, touches=[]) is None
    assert fall_frame(s, touches=[800, 700]) is None
    # a hand that comes by while the colours dip for 20 frames only: not a fall
    dip = _series([(40, 0.8), (20, -0.5), (80, 0.8)])
    assert fall_frame(dip, touches=list(range(975, 955, -1))) is None


def test_with_touches_a_fall_near_the_end_of_the_evidence_holds_for_what_is_left() -> None:
    # the taillight is out of view 30 frames after it went: its last values are all down
    s = _series([(40, 0.9), (30, -0.8)])
    touch = list(range(965, 955, -1))
    fell = fall_frame(s, touches=touch)
    assert fell is not None and abs(fell - 960) <= 4
    assert fall_frame(_series([(40, 0.9), (12, -0.8)]), touches=touch) is None  # too few


def test_a_part_without_a_fall_takes_its_mates_unless_its_evidence_says_it_was_there() -> None:
    # a taillight whose seat shows colours half like its own: its evidence halves when it
    # goes (at 960), never below half its early level, so it has no fall of its own
    half = _series([(40, 0.9), (60, 0.5)], noise=0.05)
    assert fall_frame(half, touches=list(range(965, 950, -1))) is None
    assert mate_fall(half, [955]) == 955  # its mate fell just after: it goes with it
    # the first of the mates' falls after which it does not look there
    assert mate_fall(half, [995, 955, 945]) == 955
    # still clearly there after the mate's fall (it left later): no shared clock
    assert mate_fall(half, [995]) is None
    assert mate_fall(_series([(100, 0.9)], noise=0.05), [955]) is None
    assert mate_fall(half, []) is None
    # evidence that says nothing does not hold it back: never seen, seen only before the
    # fall, colours never told it apart
    assert mate_fall([], [955]) == 955
    assert mate_fall(_series([(30, 0.9)]), [955]) == 955
    assert mate_fall(_series([(100, 0.1)]), [955]) == 955


def test_a_part_that_followed_its_mate_takes_the_frame_it_followed() -> None:
    # car seed 16's left taillight: 0.95 until a hand took it 35 frames after its mate
    # (seen leaving at 965), then 0.6 on a seat half like its colours until out of sight
    s = _series([(70, 0.95), (55, 0.6)], noise=0.05)
    assert fall_frame(s, touches=list(range(935, 925, -1))) is None  # no fall of its own
    assert mate_fall(s, [965]) is None  # still there after its mate's
    fell = mate_fall(s, [965], follow_frames=90)
    assert fell is not None and abs(fell - 930) <= 4
    # ... only within follow_frames of the mate, and only where it stays down
    assert mate_fall(s, [965], follow_frames=20) is None
    back = _series([(70, 0.95), (15, 0.6), (40, 0.95)], noise=0.05)  # a hand's shadow
    assert mate_fall(back, [965], follow_frames=90) is None
    assert mate_fall(_series([(125, 0.95)], noise=0.05), [965], follow_frames=90) is None


def test_a_pair_timed_by_one_fall_is_placed_together_and_stays_one_step() -> None:
    from extractor.pipeline.recovered import assemble_steps, merge_by_plan

    events = [("spoiler", 1891, [["s1"]]), ("grille", 1702, []),
              ("shell", 1447, [["tail_r"], ["tail_l"], ["head_l", "head_r"], ["screw"]])]
    fall_of = {"tail_l": 1818, "head_l": 1637, "head_r": 1672}
    out, alone = place_by_fall(events, fall_of)  # tail_r untimed: stays with the shell
    assert [e[0] for e in out] == ["spoiler", "tail_l", "grille", "head_r", "head_l",
                                   "shell"]
    fall_of["tail_r"] = 1818  # its mate's fall (mate_fall)
    out, alone = place_by_fall(events, fall_of)
    assert [e[0] for e in out] == ["spoiler", "tail_l", "tail_r", "grille", "head_r",
                                   "head_l", "shell"]
    plan = [("shell", "screw"), ("head_l", "head_r"), ("grille",), ("tail_l", "tail_r"),
            ("spoiler", "s1")]
    steps = merge_by_plan(assemble_steps(out, [], 2334, alone), plan)
    assert [set(s.parts) for s in steps] == [
        {"shell", "screw"}, {"head_l", "head_r"}, {"grille"}, {"tail_l", "tail_r"},
        {"spoiler", "s1"}]


def test_a_fall_as_the_part_stops_being_judgeable_is_not_a_late_removal() -> None:
    # a grille judged there (0.8 over its level 0.45) down to frame 2004, then too small to
    # judge as the camera goes round; its evidence falls from 2003 on
    hist = [(f, 0.8, 0.45) for f in range(2100, 2003, -1)]
    assert judged_there_at(hist, 2003)
    # ... but a steering column never judged near its fall did leave there
    assert not judged_there_at(hist, 1500)
    # ... and one judged just before, but already below its level, was leaving
    assert not judged_there_at([(f, 0.2, 0.45) for f in range(2100, 2003, -1)], 2003)


def test_a_fall_is_clear_only_where_the_seat_reads_like_something_else() -> None:
    """fell_clearly: after a part left, its seat shows the colours of something else
    (P(O_k) under 0); a dark steering column over a dark chassis reads about +0.2 for
    hundreds of frames after its evidence "fell" from +0.6, which places nothing."""
    gone = _series([(40, 0.8), (80, -0.6)])
    faint = _series([(40, 0.6), (80, 0.2)])
    for s in (gone, faint):
        fell = fall_frame(s)
        assert fell is not None and abs(fell - (1000 - 40)) <= 4
    assert fell_clearly(gone, fall_frame(gone) or 0)
    assert not fell_clearly(faint, fall_frame(faint) or 0)
    # only the values from the fall on count, up to n of them: a part seen clearly gone
    # right after its fall but reading like itself again much later (another light)
    later = _series([(40, 0.8), (60, -0.6), (200, 0.4)])
    assert fell_clearly(later, 960, n=60)
    assert not fell_clearly(later, 960, n=300)
    assert not fell_clearly(gone, 0)  # nothing after that frame: no evidence of a fall


def test_a_fall_whose_colours_come_back_was_a_part_hidden_not_gone() -> None:
    """A front bumper carried past a headlight: its evidence reads -0.6 for 30 frames, then
    rises again through +0.3 to its early +0.85. Read backwards through an assembly, a part
    that has left is never in its seat again: that dip places nothing. Its real fall later,
    which stays down, does."""
    s = _series([(40, 0.85), (30, -0.6), (15, 0.3), (40, 0.85), (60, -0.9)])
    dip, real = 1000 - 40, 1000 - 125
    assert not fell_clearly(s, dip)
    assert fell_clearly(s, real)
    # coming back only part of the way (a seat whose other side reads like the part) is
    # no return: the dark column's seat at +0.4 of an early 0.8
    assert fell_clearly(_series([(40, 0.8), (60, -0.6), (200, 0.4)]), 960)
