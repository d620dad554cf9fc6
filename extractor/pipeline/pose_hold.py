"""The backward pass's camera pose between frames (backward_pass.py): whether the previous
pose is held through a frame (holds_pose), what the outline's evidence counts while it is
(outline_winner_held), and the Newton schedule the next frame starts with
(newton_schedule)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from extractor.vision.tracker import TrackerSettings

if TYPE_CHECKING:
    from extractor.pipeline.sequence import SequenceSettings


def newton_schedule(conf: float, prev: np.ndarray, pose: np.ndarray, s: SequenceSettings,
                    short: TrackerSettings, turning: TrackerSettings, full: TrackerSettings
                    ) -> TrackerSettings:
    """The tracker settings for the next frame: after a confident pose (``pose``, found from
    ``prev``) the next one starts close, so the short schedule -- with more fine steps if the
    pose turned more than ``confident_turn_deg`` (the camera turns on); else the full one."""
    if conf <= s.confident:
        return full
    c = (float(np.trace(pose[:3, :3] @ prev[:3, :3].T)) - 1.0) / 2.0
    turned_deg = float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return short if turned_deg < s.confident_turn_deg else turning


def outline_winner_held(winner: str | None, holding: bool, held: float, update: float,
                        suspects: set[str], s: SequenceSettings) -> str | None:
    """The part whose removal the frame's best hypothesis counts for (``winner``: the
    model without it explained the frame best, by ``hypothesis_margin``) when the previous
    camera pose is kept instead of the update.

    Held because the previous pose explains the frame better: the hypothesis was not the
    best explanation after all, nothing counts. Held because a hand moves a large part
    (``holding``): the camera pose is frozen, not the evidence -- the model without the part,
    refined from the held pose, explained the frame better than the whole assembly and better
    than the held pose (by ``hold_margin``), and the part's own colours already say it has
    left its seat (a ``suspect``: below its removal level, not counted because a hand is
    near). Both kinds of evidence agreeing, the win counts towards the removal
    (``hypothesis_wins`` in a row). Without this, a hold kept by a hand working next to a
    removed shell (its footprint covers the car, so any hand touches it and any hand is near
    it) waited out its 90 frames while the camera turned, the shell never counted as gone
    (the model without it scored only ~0.1 above the whole assembly, under
    ``hypothesis_evidence``; 0.2-0.45 in runs whose colour histograms had learnt otherwise),
    and the track was lost (seed 3, frames 1477-1300).
    """
    if winner is None or not holding or winner not in suspects:
        return None
    return winner if update >= held + s.hold_margin else None


def holds_pose(hold_run: int, handled: float, held: float, update: float, in_hand: bool,
               hands_near_share: Callable[[], float], s: SequenceSettings,
               alone: bool = False) -> bool:
    """Whether the backward pass holds the previous camera pose through a frame its tracker
    update is not confident of.

    While a hand moves a large part nothing explains the frame well (the part is neither in
    its seat nor gone): the camera pose is held until the part has left or is back, instead
    of following the part's contour. A hold begins when a hand touches a removable part
    covering ``handled_share_hold`` of the object's silhouette (``handled``: the largest
    such share), but only where the previous pose (``held``: its confidence in this frame)
    still explains the frame about as well as the ``update`` (by ``hold_margin``): a part
    that starts to move leaves the rest of the outline in place, while a clearly better
    update means the whole outline moved -- the camera turned, and a few pixels the hand
    model takes for a hand on the part do not make it a moved part (on the car, seed 3, such
    a hold froze the pose through a 70-degree turn of the camera and the track was lost).
    The hold lasts (at most ``hold_max_frames``) while a hand still touches a large part,
    while the hands are near the object (``hands_near_share``, asked only when needed: the
    part carried across it), while the held pose explains the frame at least as well as the
    update, or while the handled part is still thought present (``in_hand``: in the hand it
    moves with the hand, not with the camera) and the held pose explains the frame about as
    well as the update -- with no hand there any more, a part that never leaves (a chassis a
    hand reached across) would otherwise hold the pose through the next camera turn.

    ``alone``: the handled part is all that is left of the object (the base, last to go).
    Then nothing stays in place to tell the camera's motion from the part's, and a better
    update is the part moving in the hand: the hold begins without the previous pose having
    to explain the frame (with that condition the synthetic scene's base was tracked off
    the table in the hand and seen leaving 15 frames late).
    """
    if hold_run >= s.hold_max_frames:
        return False
    same = alone or held + s.hold_margin >= update
    if handled >= s.handled_share_hold and (same or hold_run > 0):
        return True
    return hold_run > 0 and ((in_hand and same) or held >= update or hands_near_share() > 0.02)


__all__ = ["holds_pose", "newton_schedule", "outline_winner_held"]
