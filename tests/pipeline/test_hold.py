"""The backward pass's camera-pose hold (pose_hold.holds_pose) on constructed frame series,
and its choice of Newton schedule (pose_hold.newton_schedule) on constructed poses.

A hold keeps the previous camera pose while a hand moves a large part. Per frame: the largest
share of the object's silhouette a hand touches among removable parts, the confidence of the
previous pose in the frame ("held"), the tracker update's confidence, whether the part the
hold began for is still thought present, and the hands' share of the object's neighbourhood.
Series shaped like the car's (seeds 1-3): the numbers are the pass's own traces there.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from extractor.pipeline.pose_hold import holds_pose, newton_schedule, outline_winner_held
from extractor.pipeline.sequence import SequenceSettings
from extractor.vision.tracker import TrackerSettings

S = SequenceSettings()


@dataclass(frozen=True)
class Frame:
    handled: float  # largest touched removable part's share of the silhouette
    held: float  # confidence of the previous pose in this frame
    update: float  # confidence of the tracker's update (under S.confident: not sure)
    in_hand: bool = True  # the part the hold began for is still thought present
    near: float = 0.0  # hands' share of the object's neighbourhood


def holds(frames: list[Frame]) -> list[bool]:
    """The decision frame after frame, the hold's length kept as the pass keeps it."""
    run, out = 0, []
    for f in frames:
        h = holds_pose(run, f.handled, f.held, f.update, f.in_hand, partial(float, f.near), S)
        run = run + 1 if h else 0
        out.append(h)
    return out


def test_a_camera_turn_under_a_false_hand_is_not_held() -> None:
    # the camera turns ~2.3 deg a frame over the bare chassis (76 % of the silhouette); a few
    # pixels of an orange motor taken for a hand touch the chassis. The update follows the
    # turn (0.78-0.80); the previous pose, a frame behind, explains the frame clearly worse
    # (0.60). Held, the pose fell a turn's step further behind each frame until the tracker
    # could not catch up (seed 3: lost for 700 frames)
    turn = [Frame(handled=0.76, held=0.60, update=u, near=0.03)
            for u in (0.80, 0.79, 0.78, 0.79, 0.79, 0.78, 0.80, 0.79)]
    assert not any(holds(turn))


def test_a_hand_lifting_a_large_part_holds_until_it_has_carried_it_across() -> None:
    # the hand takes the body shell: at the onset the previous pose explains the frame as
    # well as the update (the rest of the outline is in place), then nothing explains it
    # well and the update, dragged by the moving shell, scores higher than the held pose
    lift = [Frame(0.45, 0.76, 0.77), Frame(0.45, 0.70, 0.72)] + \
        [Frame(0.45, 0.40, 0.60) for _ in range(8)]
    across = [Frame(0.0, 0.35, 0.55, near=0.10) for _ in range(6)]  # carried over the object
    decided = holds(lift + across)
    assert all(decided), decided


def test_a_hold_ends_when_the_hand_has_gone_and_the_camera_turns() -> None:
    # a hand reaches across the chassis for the motor (a hold on the chassis, fine: the pose
    # is right), leaves; the chassis stays, and the camera turns: the update is clearly the
    # better explanation, so the pose follows it (seed 2: such holds lasted their 90 frames
    # and reached 40 and 70 degrees of error)
    reach = [Frame(0.76, 0.70, 0.71) for _ in range(10)]
    gone_turning = [Frame(0.0, 0.55, 0.78) for _ in range(10)]
    decided = holds(reach + gone_turning)
    assert all(decided[:10]) and not any(decided[10:]), decided


def test_a_part_still_in_the_hand_keeps_the_hold_while_nothing_explains_better() -> None:
    # the hand has carried the part out of view, its removal not yet seen: the held pose
    # explains the frame as well as the update, so the hold goes on -- bounded by
    # hold_max_frames
    start = [Frame(0.5, 0.70, 0.70) for _ in range(3)]
    waiting = [Frame(0.0, 0.66, 0.67) for _ in range(S.hold_max_frames + 5)]
    decided = holds(start + waiting)
    assert all(decided[:S.hold_max_frames])
    assert not decided[S.hold_max_frames]  # a hold is never longer than hold_max_frames


def _turned(deg: float) -> np.ndarray:
    T = np.eye(4)
    a = np.radians(deg)
    T[:3, :3] = [[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]]
    T[:3, 3] = (0.01, 0.0, 0.3)
    return T


def test_a_turning_camera_gets_more_newton_steps() -> None:
    # the follow camera turns 1.5-2.4 deg a frame between steps: three Newton steps a frame
    # fell behind there; a camera drifting a tenth of a degree a frame does not need more
    short, turning, full = (TrackerSettings(scales_px=S.confident_scales_px),
                            TrackerSettings(scales_px=S.turning_scales_px), TrackerSettings())
    still, start = _turned(30.1), _turned(30.0)
    # off by default (SequenceSettings.confident_turn_deg): the short schedule, as on main
    assert newton_schedule(0.9, start, _turned(32.0), S, short, turning, full) is short
    s = replace(S, confident_turn_deg=0.5)
    assert newton_schedule(0.9, start, still, s, short, turning, full) is short
    assert newton_schedule(0.9, start, _turned(32.0), s, short, turning, full) is turning
    assert newton_schedule(0.9, start, _turned(28.0), s, short, turning, full) is turning
    assert newton_schedule(S.confident - 0.01, start, still, s, short, turning, full) is full
    assert len(S.turning_scales_px) > len(S.confident_scales_px)


def test_a_hold_counts_the_outline_of_a_part_whose_colours_say_it_has_gone() -> None:
    # the shell has been lifted off; a hand works at the steering wheel next to where it was
    # (the shell's footprint covers the car: touched and near all along, so the hold goes
    # on and its colours cannot count). The model without the shell explains the frame
    # better than the held pose: the win counts towards its removal (seed 3, frames
    # 1463-1455, the hold had frozen the pose through a camera turn)
    assert outline_winner_held("body_shell", True, 0.12, 0.27, {"body_shell"}, S) == \
        "body_shell"
    # ... not while its colours still say it is there (being lifted, in its seat) ...
    assert outline_winner_held("body_shell", True, 0.12, 0.27, set(), S) is None
    # ... nor when the held pose explains the frame as well (nothing moved the outline) ...
    assert outline_winner_held("body_shell", True, 0.27, 0.28, {"body_shell"}, S) is None
    # ... nor when the pose was kept only because it explains the frame better than the
    # update, no hold: the hypothesis was not the best explanation
    assert outline_winner_held("body_shell", False, 0.40, 0.27, {"body_shell"}, S) is None
    assert outline_winner_held(None, True, 0.12, 0.27, {"body_shell"}, S) is None


def test_the_last_part_lifted_is_held_though_the_update_follows_it() -> None:
    # the base is all that is left: a hand lifts it and the update follows it (0.67 against
    # 0.02 for the previous pose); nothing else shows whether the camera moved, so the pose
    # is held and the base is seen gone from its place (synthetic scene, frames 19-7)
    lift = [Frame(1.0, 0.02, 0.67), Frame(1.0, 0.02, 0.42), Frame(1.0, 0.01, 0.51)]
    assert not any(holds(lift))  # with other parts in view: a turning camera
    run, out = 0, []
    for f in lift:
        h = holds_pose(run, f.handled, f.held, f.update, f.in_hand, partial(float, f.near), S,
                       alone=True)
        run = run + 1 if h else 0
        out.append(h)
    assert all(out), out
