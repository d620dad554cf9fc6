"""Small and hidden parts (step 5 of the extraction): infer what must have gone before.

Screws, pins and parts hidden inside others cannot be seen leaving. When a larger part's
removal is detected, every part still present that blocks it in all of its free directions
must have been removed before it. This module finds that set from the assembly graph and
orders it by where the hands were: the overlap of the hand-and-tool masks with each inferred
part's projected footprint, accumulated over the frames since the previous removal. Parts
with the same overlap form one step (typically a row of identical screws undone together).

The graph is given as *blocker sets*: for each part, one set per candidate direction of the
parts that block its translation along that direction. A part is free given the parts present
when one of its sets has no present member.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

BlockerSets = Mapping[str, Sequence[frozenset[str]]]


def is_free(part: str, present: set[str] | frozenset[str], blockers: BlockerSets) -> bool:
    return any(not (blk & present) for blk in blockers[part])


def _cheapest_direction(part: str, others: set[str], blockers: BlockerSets,
                        forbidden: set[str], detectable: frozenset[str]) -> frozenset[str] | None:
    """The blocking parts to take away for ``part`` to leave: fewest detectable ones first
    (a detectable part's removal would have been seen), then fewest parts."""
    best: tuple[int, int] | None = None
    chosen: frozenset[str] | None = None
    for blk in blockers[part]:
        need = blk & others
        if need & forbidden:
            continue
        key = (len(need & detectable), len(need))
        if best is None or key < best:
            best, chosen = key, frozenset(need)
    return chosen


def required_before(
    part: str, present: set[str], blockers: BlockerSets, detectable: frozenset[str] = frozenset()
) -> tuple[set[str], dict[str, frozenset[str]]]:
    """The parts of ``present`` that must have been removed before ``part`` could leave.

    Returns the set and, for each member, the parts of the set it waits for (its own chosen
    blockers), so the caller can order them. Terminates: each round adds at least one part of
    the finite ``present`` set or stops.
    """
    present = set(present)
    needed: set[str] = set()
    waits: dict[str, frozenset[str]] = {}
    frontier = [part]
    while frontier:
        nxt = []
        for p in frontier:
            # ``part`` stays until the end, so no inferred part may need it gone.
            forbidden = {part} if p != part else set()
            chosen = _cheapest_direction(p, present - {p}, blockers, forbidden, detectable)
            if chosen is None:
                chosen = frozenset()  # interlocked with the detected part: nothing better known
            if p != part:
                waits[p] = chosen
            for b in chosen:
                if b not in needed:
                    needed.add(b)
                    nxt.append(b)
        frontier = nxt
    return needed, waits


def order_inferred(parts: set[str], waits: Mapping[str, frozenset[str]],
                   hand_overlap: Mapping[str, float], tol: float = 1e-6,
                   hand_time: Mapping[str, float] | None = None) -> list[list[str]]:
    """Steps in disassembly order, never a part before the parts it waits for.

    Without ``hand_time``: most hand overlap first, ties grouped into one step. With it (for
    each part, when the hands were on its footprint: the overlap-weighted mean time, in
    frames of the disassembly): the part the hands worked on first comes first, parts the
    hands never reached (no overlap) are grouped into one step after the others, and parts
    with the same time (within ``tol``) form one step."""
    remaining = set(parts)
    steps: list[list[str]] = []
    while remaining:
        ready = [p for p in remaining if not (waits.get(p, frozenset()) & remaining)]
        if not ready:  # a cycle cannot come from required_before, but never loop forever
            ready = list(remaining)
        if hand_time is None:
            top = max(hand_overlap.get(p, 0.0) for p in ready)
            step = sorted(p for p in ready if abs(hand_overlap.get(p, 0.0) - top) <= tol)
        else:
            def when(p: str) -> float:
                t = hand_time.get(p)
                return float("inf") if t is None or hand_overlap.get(p, 0.0) <= 0.0 else t
            first = min(when(p) for p in ready)
            step = sorted(p for p in ready if when(p) == first or abs(when(p) - first) <= tol)
        steps.append(step)
        remaining -= set(step)
    return steps


def infer_hidden_removals(detected: str, present: set[str], blockers: BlockerSets,
                          hand_overlap: Mapping[str, float],
                          detectable: frozenset[str] = frozenset(),
                          hand_time: Mapping[str, float] | None = None) -> list[list[str]]:
    """Steps (disassembly order) of parts inferred removed before ``detected``."""
    needed, waits = required_before(detected, present, blockers, detectable)
    return order_inferred(needed, waits, hand_overlap, hand_time=hand_time)
