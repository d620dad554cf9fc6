"""Removal detection (step 4 of the extraction): is a part still there in this frame?

For a removable part k with projected footprint F_k (pixels the part covers when rendered at
the tracked pose) and per-pixel foreground/background probabilities P_f, P_b from the part's
and the background's colour histograms, the confidence that the part is present is

    P(O_k) = mean over F_k \\ H of (P_f - P_b)                                  (Eq. 1)

where H is the hand-and-tool mask. Hands hide parts while removing them, so a frame in which
more than half of F_k is covered by H says nothing about k and is skipped. A part is declared
removed when P(O_k) stays below ``t_removed`` for ``frames_below`` consecutive informative
frames. The part's colour histogram may be updated only from frames where P(O_k) exceeds
``t_track``: learning colours while the part is half gone would teach the model the background.

Parts whose footprint is under ``min_footprint_px`` x ``min_footprint_px`` (bounding box) are
undetectable: nothing is decided for them here; the graph-based inference (inference.py) does.
A footprint inside such a box that fills less than ``min_footprint_fill`` of the square is a
sliver (an axle seen side-on, a taillight): it is judged, but the backward pass does not let
it hold other parts back (in and out of its box from frame to frame, it would block a large
part's removal in every other frame); ``footprint_is_solid`` tells. One under
``min_judged_fill`` of it (a hub's rim around its tyre) is too few pixels for Eq. 1's mean
to say anything: undetectable, whatever its box.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


@dataclass(frozen=True)
class RemovalSettings:
    t_removed: float = 0.15
    t_track: float = 0.70
    max_hand_share: float = 0.5
    min_footprint_px: int = 25
    min_footprint_fill: float = 0.5  # of min_footprint_px ** 2 pixels: under it, a sliver
    # ... and under this share, too few pixels to judge at all: Eq. 1's mean over a hub's
    # rim of 17 pixels (at the stats resolution) read -0.4 five frames in a row while the
    # hub was still there; the smallest part seen leaving had 57
    min_judged_fill: float = 0.2
    frames_below: int = 5  # consecutive informative frames below t_removed


class Verdict(Enum):
    PRESENT = "present"  # informative frame, confidence at or above t_removed
    BELOW = "below"  # informative frame, confidence below t_removed
    OCCLUDED = "occluded"  # more than max_hand_share of the footprint under hands: skipped
    UNDETECTABLE = "undetectable"  # footprint too small to judge
    OFFSCREEN = "offscreen"  # footprint empty in this view


@dataclass(frozen=True)
class PartObservation:
    verdict: Verdict
    confidence: float | None  # P(O_k), None when not informative
    footprint_px: int
    hand_share: float  # share of the footprint covered by hands and tools


def footprint_is_solid(footprint: np.ndarray, min_px: int, min_fill: float) -> bool:
    """Detectable and not a sliver: at least ``min_fill * min_px ** 2`` pixels."""
    return bool(np.count_nonzero(footprint) >= min_fill * min_px * min_px) and \
        footprint_is_detectable(footprint, min_px)


def footprint_is_detectable(footprint: np.ndarray, min_px: int) -> bool:
    """True when the footprint's bounding box is at least ``min_px`` in both directions."""
    ys = np.flatnonzero(footprint.any(axis=1))
    if ys.size == 0:
        return False
    xs = np.flatnonzero(footprint.any(axis=0))
    return bool(ys[-1] - ys[0] + 1 >= min_px and xs[-1] - xs[0] + 1 >= min_px)


def observe_part(pf_minus_pb: np.ndarray, footprint: np.ndarray, hands: np.ndarray | None,
                 settings: RemovalSettings = RemovalSettings()) -> PartObservation:
    """Eq. 1 with occlusion skipping for one part in one frame.

    ``pf_minus_pb``: float array (H, W) of P_f - P_b in [-1, 1]; ``footprint`` and ``hands``:
    boolean arrays of the same shape.
    """
    n = int(np.count_nonzero(footprint))
    if n == 0:
        return PartObservation(Verdict.OFFSCREEN, None, 0, 0.0)
    if not footprint_is_detectable(footprint, settings.min_footprint_px) or \
            n < settings.min_judged_fill * settings.min_footprint_px ** 2:
        return PartObservation(Verdict.UNDETECTABLE, None, n, 0.0)
    if hands is None:
        visible = footprint
        hand_share = 0.0
    else:
        visible = footprint & ~hands
        hand_share = 1.0 - np.count_nonzero(visible) / n
    if hand_share > settings.max_hand_share:
        return PartObservation(Verdict.OCCLUDED, None, n, hand_share)
    conf = float(pf_minus_pb[visible].mean())
    verdict = Verdict.BELOW if conf < settings.t_removed else Verdict.PRESENT
    return PartObservation(verdict, conf, n, hand_share)


def may_update_histogram(obs: PartObservation, settings: RemovalSettings) -> bool:
    """Histograms learn only from frames where the part is confidently there."""
    return obs.confidence is not None and obs.confidence > settings.t_track


@dataclass
class RemovalDetector:
    """Turns per-frame observations of each part into removal events.

    Frames arrive in the order the pipeline reads them (backwards through the video). Skipped
    frames (occluded, undetectable, offscreen) neither advance nor reset a part's run below the
    threshold: a hand passing over a part must not reset the evidence that it is gone.
    """

    settings: RemovalSettings = field(default_factory=RemovalSettings)
    _run: dict[str, int] = field(default_factory=dict)
    _first_below: dict[str, int] = field(default_factory=dict)

    def update(self, frame: int, observations: dict[str, PartObservation]) -> list[tuple[str, int]]:
        """Feed one frame; returns ``(part, frame)`` for each part now declared removed, where
        ``frame`` is the first frame of the run below the threshold (the removal moment)."""
        removed = []
        for part, obs in observations.items():
            if obs.verdict is Verdict.PRESENT:
                self._run[part] = 0
                self._first_below.pop(part, None)
            elif obs.verdict is Verdict.BELOW:
                if self._run.get(part, 0) == 0:
                    self._first_below[part] = frame
                self._run[part] = self._run.get(part, 0) + 1
                if self._run[part] >= self.settings.frames_below:
                    removed.append((part, self._first_below.pop(part)))
                    self._run.pop(part)
        return removed

    def forget(self, part: str) -> None:
        self._run.pop(part, None)
        self._first_below.pop(part, None)
