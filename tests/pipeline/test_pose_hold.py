"""The camera pose's hold while a hand moves a large part (PassState.hold_lasts): when it
starts, what keeps it, and that it ends once no hand has been at the part or the object for
a few frames, or never starts while the camera turns."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.pass_state import PassState
from extractor.vision.removal import RemovalDetector

SHARE, MAX, GAP = 0.25, 90, 5


def _state() -> PassState:
    st = PassState.start(["shell", "chassis"], np.eye(4), np.zeros((4, 4), bool),
                         RemovalDetector(), first_frame=100, register_every=30)
    st.held_parts = {"shell"}
    return st


def _never() -> float:
    raise AssertionError("evaluated when the answer was already known")


def _still() -> bool:
    return False


def _turning() -> bool:
    return True


def _lasts(st: PassState, held: float, update: float, near=_never, moves=_still) -> bool:
    return st.hold_lasts(held, update, near, SHARE, MAX, GAP, moves)


def test_a_hand_on_a_large_part_starts_the_hold() -> None:
    st = _state()
    st.handled = 0.6
    assert _lasts(st, 0.1, 0.5)
    st.handled = 0.1  # a hand on a small part: the pose follows the tracker
    assert not _lasts(st, 0.1, 0.5, near=lambda: 0.5)


def test_no_hold_starts_while_the_camera_turns() -> None:
    """Car seed 4, frame 1757: mid-turn (the background moving ~5 px a frame), a few
    hand-coloured pixels on the shell started a hold; the camera turned away from the held
    pose, more and more of the shell outside its footprint looked like hand, and the hold
    lasted 90 frames (74 degrees off). The turn must be followed instead; a hold already
    running when the camera starts to move goes on (a hand lifting a shell while the camera
    moves: the update would follow the shell)."""
    st = _state()
    st.handled = 0.77
    assert not _lasts(st, 0.3, 0.7, moves=_turning)
    st.hold_run = 10
    assert _lasts(st, 0.3, 0.7, moves=_never)


def test_the_hold_lasts_while_a_hand_holds_the_part() -> None:
    st = _state()
    st.hold_run, st.touched = 10, {"shell"}
    assert _lasts(st, 0.1, 0.7)
    st.hold_run = MAX  # ... but never longer than max_frames
    assert not _lasts(st, 0.1, 0.7)


def test_the_hold_ends_a_few_frames_after_the_last_hand() -> None:
    """A camera turn after the hand has left: the held part is still present (its seat is
    where it was), but nothing moves it; the update explains the frame better than the held
    pose and no hand is near: the hold ends ``GAP`` frames later (it used to last while the
    part was merely thought present, 90 frames through the turn, until the track was lost:
    car seed 5)."""
    st = _state()
    st.hold_run, st.touched = 20, set()
    for _ in range(GAP):  # a hand's mask has gaps: a few frames without one are bridged
        assert _lasts(st, 0.3, 0.75, near=lambda: 0.0)
        st.hold_run += 1
    assert not _lasts(st, 0.3, 0.75, near=lambda: 0.0)
    # ... a held pose that explains the frame at least as well keeps it
    assert _lasts(st, 0.75, 0.70, near=lambda: 0.0)
    # a hand carrying the part across the object keeps it, and the gap starts again
    assert _lasts(st, 0.3, 0.75, near=lambda: 0.10)
    assert st.hand_gap == 0
    # once the part has been seen gone, a hand on another part does not keep it
    st.present.discard("shell")
    st.touched = {"chassis"}
    st.hand_gap = GAP
    assert not _lasts(st, 0.3, 0.75, near=lambda: 0.0)


def test_a_turn_is_the_median_of_the_last_three_shifts() -> None:
    """BackwardPass.camera_moves: one frame's jump (a flash, a blurred frame) is no turn;
    unknown shifts (a plain table) count as still."""
    from types import SimpleNamespace

    from extractor.pipeline.backward_pass import BackwardPass

    def moves(shifts: list[float | None]) -> bool:
        bp = BackwardPass.__new__(BackwardPass)
        bp.shifts = list(shifts)
        bp.s = SimpleNamespace(camera_moving_px=2.0)  # type: ignore[assignment]
        return bp.camera_moves()

    assert moves([4.7, 5.6, 5.9])
    assert not moves([0.3, 38.0, 0.4])
    assert not moves([None, None, 5.0])
    assert moves([None, 5.0, 4.0])
    assert not moves([0.2, 0.3, 0.5])


def test_once_the_held_part_is_gone_the_better_update_is_taken() -> None:
    """Car seed 7: the hold started as a hand lifted the body shell and lasted its 90
    frames, the hand going on to the steering wheel. The shell was found gone 17 frames in,
    and from then the update explained the frame far better (0.75) than the pose of before
    the lift (0.23); no colours were learned under the held pose, and the wheel was found
    gone 550 frames late. While the held part is still there the hold keeps its pose."""
    st = _state()
    st.hold_run = 17
    assert st.takes_held_pose(0.23, 0.75, holding=True, margin=0.05)
    st.present.discard("shell")
    assert not st.takes_held_pose(0.23, 0.75, holding=True, margin=0.05)
    # ... where the held pose still explains the frame as well, it is kept
    assert st.takes_held_pose(0.75, 0.70, holding=True, margin=0.05)
    # ... and without a hold, only a clearly better held pose is
    assert not st.takes_held_pose(0.72, 0.70, holding=False, margin=0.05)
    assert st.takes_held_pose(0.80, 0.70, holding=False, margin=0.05)
