"""When a part the graph infers actually left: the fall of its own colour evidence.

A headlight or a taillight is too small to be judged by Eq. 1 (its footprint is under 25x25
pixels), so it is inferred removed when the larger part it blocks (the body shell) is seen
leaving. The graph says it went *before* the shell, not when: the grille detected in
between would otherwise be placed before both pairs of lights, while the video shows the
taillights go first, then the grille, then the headlights. A small part's Eq. 1 is too noisy
for a verdict, but the frame its median falls to half of its early level is a usable
clock; an inferred part with such a fall is placed at it among the detected removals (never
after the removal that forced the inference), one without (a screw never seen) stays with
the removal that inferred it ... unless a step-mate inferred with it has a fall, or was
seen leaving before it (one of a pair of taillights whose seat shows colours half like its
own, so its evidence only halves when it goes): the parts of one step leave together, and
it takes its mate's fall where its own evidence does not say it was still there after it,
or the frame soon after from which its evidence stayed under three quarters of its early
level, where it followed its mate (mate_fall).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# (detected part, removal frame, inferred steps in disassembly order), in reading order
Event = tuple[str, int, list[list[str]]]


def fall_frame(series: Sequence[tuple[int, float]], early_n: int = 15, window: int = 9,
               share: float = 0.5, min_level: float = 0.3, stay_share: float = 0.8,
               touches: Sequence[int] | None = None, touch_frames: int = 30,
               hold_frames: int = 60) -> int | None:
    """The first frame (in reading order) from which the median of the next ``window``
    values of P(O_k) is under ``share`` of the part's early level (the median of its first
    ``early_n`` values, while it surely was there), and ``stay_share`` of all the values
    after it are too. None when there are too few values, the early level is under
    ``min_level`` (its colours never told it from its surroundings) or the evidence never
    fell. ``series``: (frame, P(O_k)) in the order the frames were read.

    With ``touches`` (the frames a hand was over the part), a part leaves in a hand: the
    fall must come within ``touch_frames`` of a touch, and it must hold for the next
    ``hold_frames`` values (or all there are, at least twice ``window``: a taillight is
    out of sight soon after it left) rather than for the rest of the video (a thin rod's
    seat that, from another side, shows colours like its own does not bring it back)."""
    if len(series) < early_n + window:
        return None
    vals = np.array([v for _, v in series], np.float64)
    early = float(np.median(vals[:early_n]))
    if early < min_level:
        return None
    level = share * early
    touched = np.sort(np.asarray(touches, np.int64)) if touches is not None else None
    windows = np.lib.stride_tricks.sliding_window_view(vals[early_n:], window)
    for j in np.flatnonzero(np.median(windows, axis=1) < level):
        at = early_n + int(j)
        frame = int(series[at][0])
        if touched is None:
            # ... and stays down: a part that has left does not come back (frames are read
            # backwards through an assembly), a hand's shadow or a part carried past does
            if float(np.mean(vals[at:] < level)) >= stay_share:
                return frame
            continue
        k = int(np.searchsorted(touched, frame))
        near = [touched[q] for q in (k - 1, k) if 0 <= q < touched.size]
        if near and min(abs(int(t) - frame) for t in near) <= touch_frames and \
                _holds_under(vals, at, level, window, hold_frames, stay_share):
            return frame
    return None


def _holds_under(vals: np.ndarray, at: int, level: float, window: int, hold_frames: int,
                 stay_share: float) -> bool:
    """Whether ``stay_share`` of the up to ``hold_frames`` values from index ``at`` on read
    under ``level``, with at least twice ``window`` of them to say so."""
    after = vals[at:at + hold_frames]
    return after.size >= 2 * window and float(np.mean(after < level)) >= stay_share


def judged_there_at(history: Sequence[tuple[int, float, float]], fall: int,
                    window: int = 9) -> bool:
    """Whether Eq. 1 judged the part there (P(O_k) at least its removal level) in one of
    the ``window`` frames read just before ``fall``. Then its evidence fell as it stopped
    being judgeable (a grille turning edge-on as the camera goes round: its last pixels
    mix with its surroundings' colours), not as it left: a part that leaves while it can
    be judged is seen leaving by Eq. 1. ``history``: (frame, P(O_k), level) of the frames
    it was judged."""
    return judged_there(history, fall, fall + window + 1) > 0


def judged_there(history: Sequence[tuple[int, float, float]], after: int, before: int) -> int:
    """How many of the judged frames in ``history`` ((frame, P(O_k), level)) strictly
    between video frames ``after`` and ``before`` found the part there (P(O_k) at or above
    its removal level): the one count both vetoes of a late retime ask (judged_there_at,
    and PassState.judged_present over the frames since the fall)."""
    return sum(1 for frame, p_o, level in history if after < frame < before and p_o >= level)


def fell_clearly(series: Sequence[tuple[int, float]], fall: int, below: float = 0.0,
                 n: int = 60, early_n: int = 15, window: int = 9,
                 back_share: float = 0.75) -> bool:
    """Whether the part's evidence (``series``: (frame, P(O_k)) in reading order) read under
    ``below`` in the median of the up to ``n`` values from ``fall`` on: its seat showed the
    colours of something else, not a mix that still reads more like the part (a dark
    steering column over a dark chassis: about +0.2 for hundreds of frames after it left,
    and after a change of light long before); and never came back: no ``window`` values in
    a row after it with a median of ``back_share`` of its early level (the median of its
    first ``early_n`` values) or more. Frames are read backwards through an assembly: a part
    that has left is not seen in its seat again; one whose colours return was hidden (a
    front bumper carried past a headlight: -0.6 for 30 frames, then +0.8 again)."""
    after = [v for f, v in series if f <= fall]
    if not after or float(np.median(after[:n])) >= below:
        return False
    if len(series) < early_n or len(after) < window:
        return True
    early = float(np.median([v for _, v in series[:early_n]]))
    if early <= 0:
        return True
    runs = np.median(np.lib.stride_tricks.sliding_window_view(np.asarray(after), window),
                     axis=1)
    return not bool((runs >= back_share * early).any())


def mate_fall(series: Sequence[tuple[int, float]], mate_falls: Sequence[int],
              early_n: int = 15, min_level: float = 0.3, present_share: float = 0.75,
              hold_frames: int = 60, follow_frames: int = 0, window: int = 9,
              stay_share: float = 0.8) -> int | None:
    """For an inferred part without a fall of its own: the first (in reading order) of its
    step-mates' falls ``mate_falls`` after which its own evidence does not clearly say it
    was still there, i.e. the median of its next ``hold_frames`` values is under
    ``present_share`` of its early level (the median of its first ``early_n`` values).
    Evidence that says nothing (no values after the fall, never seen, an early level under
    ``min_level``) does not hold it back.

    With ``follow_frames``: where it was still there after a mate's fall, the frame within
    ``follow_frames`` after it from which its evidence stays under that share (the median
    of the next ``window`` values, and ``stay_share`` of the next ``hold_frames``, at least
    twice ``window`` of them): it followed its mate (the second of a pair of taillights,
    taken 35 frames after the first, its seat half like its own colours: 0.95, then 0.6).
    None: no mate fell, or it was there after each, and for ``follow_frames`` after."""
    vals = np.array([v for _, v in series], np.float64)
    frames = np.array([f for f, _ in series], np.int64)
    early = float(np.median(vals[:early_n])) if vals.size >= early_n else 0.0
    level = present_share * early
    for fall in sorted(set(mate_falls), reverse=True):  # frames are read backwards
        after = vals[frames < fall][:hold_frames]
        if early < min_level or after.size == 0 or float(np.median(after)) < level:
            return fall
        if follow_frames <= 0:
            continue
        for k in np.flatnonzero((frames < fall) & (frames >= fall - follow_frames)):
            if _holds_under(vals, int(k), level, window, hold_frames, stay_share) and \
                    float(np.median(vals[k:k + window])) < level:
                return int(frames[k])
    return None


def place_by_fall(events: list[Event], fall_of: dict[str, int]
                  ) -> tuple[list[Event], set[str]]:
    """Events with each timed inferred part moved out of its group into an event of its own
    at its fall frame: among the events in reading order (frames decreasing), before the
    first event read after its fall, and never after the event that inferred it. Returns the
    events and the parts that now stand alone (still inferred, not seen leaving)."""
    base: list[Event] = []
    timed: list[tuple[int, int, str]] = []  # (fall frame, index of its own event, part)
    for pid, at, groups in events:
        kept: list[list[str]] = []
        for group in groups:
            rest = [q for q in group if q not in fall_of]
            if rest:
                kept.append(rest)
            timed += [(fall_of[q], len(base), q) for q in group if q in fall_of]
        base.append((pid, at, kept))
    inserts: dict[int, list[tuple[int, str]]] = {}  # index in base -> parts before it
    for fall, own, q in timed:
        k = next((j for j, (_, at, _) in enumerate(base) if at < fall), len(base))
        if k >= own:  # it fell after the removal that needed it gone: just before that one
            k, fall = own, max(fall, base[own][1] + 1)
        inserts.setdefault(k, []).append((fall, q))
    result: list[Event] = []
    for j, ev in enumerate(base):
        result += [(q, fall, []) for fall, q in sorted(inserts.get(j, []),
                                                        key=lambda t: (-t[0], t[1]))]
        result.append(ev)
    return result, {q for _, _, q in timed}


def free_from(part: str, events: Sequence[Event], blockers: dict[str, list[frozenset[str]]],
              hidden: set[str] | frozenset[str] = frozenset()) -> int | None:
    """The first frame (in reading order) from which ``part`` could have left: for some
    direction, every part blocking it had gone (detected or inferred in ``events``) or is
    one of the ``hidden`` parts that hold nothing back. None: no bound (free from the start,
    or no direction was cleared)."""
    gone_at: dict[str, int] = {}
    for pid, at, groups in events:
        gone_at.setdefault(pid, at)
        for group in groups:
            for q in group:
                gone_at.setdefault(q, at)
    best: int | None = None
    for blk in blockers.get(part, []):
        if not all(q in gone_at or q in hidden for q in blk):
            continue
        ats = [gone_at[q] for q in blk if q in gone_at]
        if not ats:
            return None
        # frames are read backwards: a blocker removed at frame a is gone before a
        best = max(best if best is not None else -1, min(ats) - 1)
    return best


def retime_late(events: list[Event], fall_of: dict[str, int]) -> list[Event]:
    """Detected removals whose part's own evidence fell long before it could be judged (a
    steering column too small to judge until the camera turned, detected hundreds of frames
    after it left) moved to their fall, keeping reading order (frames decreasing)."""
    if not fall_of:
        return events
    kept = [ev for ev in events if ev[0] not in fall_of]
    for pid, _, groups in (ev for ev in events if ev[0] in fall_of):
        fall = fall_of[pid]
        k = next((j for j, (_, at, _) in enumerate(kept) if at < fall), len(kept))
        kept.insert(k, (pid, fall, groups))
    return kept
