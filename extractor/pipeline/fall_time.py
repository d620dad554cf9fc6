"""When a part the graph infers actually left: the fall of its own colour evidence.

A headlight or a taillight is too small to be judged by Eq. 1 (its footprint is under 25x25
pixels), so it is inferred removed when the larger part it blocks (the body shell) is seen
leaving. The graph says it went *before* the shell, not when: the grille detected in
between would otherwise be placed before both pairs of lights, while the video shows the
taillights go first, then the grille, then the headlights. A small part's Eq. 1 is too noisy
for a verdict, but the frame its median falls to half of its early level is a usable
clock; an inferred part with such a fall is placed at it among the detected removals (never
after the removal that forced the inference), one without (a screw never seen) stays with
the removal that inferred it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# (detected part, removal frame, inferred steps in disassembly order), in reading order
Event = tuple[str, int, list[list[str]]]


def fall_frame(series: Sequence[tuple[int, float]], early_n: int = 15, window: int = 9,
               share: float = 0.5, min_level: float = 0.3, stay_share: float = 0.8
               ) -> int | None:
    """The first frame (in reading order) from which the median of the next ``window``
    values of P(O_k) is under ``share`` of the part's early level (the median of its first
    ``early_n`` values, while it surely was there), and ``stay_share`` of all the values
    after it are too. None when there are too few values, the early level is under
    ``min_level`` (its colours never told it from its surroundings) or the evidence never
    fell. ``series``: (frame, P(O_k)) in the order the frames were read."""
    if len(series) < early_n + window:
        return None
    vals = np.array([v for _, v in series], np.float64)
    early = float(np.median(vals[:early_n]))
    if early < min_level:
        return None
    level = share * early
    windows = np.lib.stride_tricks.sliding_window_view(vals[early_n:], window)
    for j in np.flatnonzero(np.median(windows, axis=1) < level):
        # ... and stays down: a part that has left does not come back (frames are read
        # backwards through an assembly), a hand's shadow or a part carried past does
        if float(np.mean(vals[early_n + int(j):] < level)) >= stay_share:
            return int(series[early_n + int(j)][0])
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
