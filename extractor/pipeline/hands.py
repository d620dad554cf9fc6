"""The hand-and-tool segmenter the pipeline uses: extractor.vision.hands fitted per video.

A fixed skin-colour box cannot tell skin from a wooden table (both are orange-pink in YCrCb);
the table then swallows the whole background. The adaptive model of extractor.vision.hands
learns skin against the video's own object and background colours; it is much better when
told where the object is. The pipeline knows that: after registration it fits the model on
sampled frames with the registered footprint (object) and everything well away from it
(background), and refits every ``refit_every`` frames from the footprints of the poses
tracked so far. Each frame is segmented with the object's predicted footprint, so inside it
skin competes with the object's colours rather than the table's.

Measured on the synthetic small model (seed 3, easy) with truth footprints: precision 0.99,
recall 0.44 (the synthetic hand has the table's colour; the pixels it misses are those no
colour model can separate); on the car video: 0.90 / 0.58.

Half of a fit's time is its motion masks (ORB features, homographies and warps between the
sampled frames), which depend on those frames alone. The backward pass knows which frames
every fit will sample before it starts (``fit_schedule``): given them (``plan_fits``), a
worker thread computes the next fit's motion masks while the pass tracks the frames before
it, and ``fit`` takes them when its sampled frames are exactly the planned ones (compared
pixel for pixel), else computes them itself. The model is the same either way.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from extractor.output.labels import Circle, mask_stats
from extractor.vision.hands import HandSegmenter, HandSettings


@dataclass(frozen=True)
class PipelineHandSettings:
    fit_frames: int = 24
    refit_every: int = 300  # frames of the backward pass between refits
    background_margin_share: float = 0.04  # of the frame diagonal, kept out of B
    work_width: int = 320


class VideoHands:
    """``fit`` with frames and their object footprints, then call per frame."""

    def __init__(self, settings: PipelineHandSettings | None = None) -> None:
        self.s = settings or PipelineHandSettings()
        self.model = HandSegmenter(HandSettings(work_width=self.s.work_width))
        self.fitted = False
        self._plan: deque[list[int]] = deque()
        self._frame: Callable[[int], np.ndarray] | None = None
        self._worker: ThreadPoolExecutor | None = None
        self._next: Future[tuple[list[np.ndarray], list[np.ndarray] | None]] | None = None
        self.motion_ahead = [0, 0]  # fits that took the planned motion masks, that did not

    def plan_fits(self, schedule: Sequence[Sequence[int]],
                  frame: Callable[[int], np.ndarray]) -> None:
        """The frames (indices for ``frame``, BGR) of each coming ``fit``, in order: each
        fit's motion masks are computed by a worker thread ahead of it (see the module doc).
        """
        self._plan = deque([int(f) for f in fits] for fits in schedule)
        self._frame = frame
        self._next = None
        self._submit_next()

    def _submit_next(self) -> None:
        if not self._plan or self._frame is None:
            self._next = None
            return
        if self._worker is None:
            self._worker = ThreadPoolExecutor(1, thread_name_prefix="hands-motion")
        self._next = self._worker.submit(self._motion_of, self._plan.popleft(), self._frame)

    def _motion_of(self, frames: list[int], frame: Callable[[int], np.ndarray]
                   ) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
        seg = HandSegmenter(HandSettings(work_width=self.s.work_width))
        smalls = seg.fit_smalls([cv2.cvtColor(frame(f), cv2.COLOR_BGR2RGB) for f in frames])
        return smalls, seg.motion_masks(smalls)

    def close(self) -> None:
        """Stop computing ahead (the worker finishes what it started)."""
        self._plan.clear()
        if self._next is not None:
            self._next.cancel()
            self._next = None
        if self._worker is not None:
            self._worker.shutdown(wait=True)
            self._worker = None

    def _background(self, footprint: np.ndarray) -> np.ndarray:
        h, w = footprint.shape
        r = max(2, int(self.s.background_margin_share * float(np.hypot(h, w))))
        fp = footprint.astype(np.uint8)
        grown = np.zeros_like(fp)
        rows, cols = np.flatnonzero(fp.any(axis=1)), np.flatnonzero(fp.any(axis=0))
        if rows.size:
            # only the footprint's box grown by r can change (the kernel reaches r; outside
            # the image counts as empty either way): dilating that crop gives the same mask
            y0, y1 = max(0, rows[0] - r), min(h, rows[-1] + r + 1)
            x0, x1 = max(0, cols[0] - r), min(w, cols[-1] + r + 1)
            grown[y0:y1, x0:x1] = cv2.dilate(fp[y0:y1, x0:x1], cv2.getStructuringElement(
                cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2))
        return np.asarray(grown == 0)

    def fit(self, frames_bgr: Sequence[np.ndarray],
            footprints: Sequence[np.ndarray | None]) -> None:
        rgb = [cv2.cvtColor(f, cv2.COLOR_BGR2RGB) for f in frames_bgr]
        om = [None if fp is None else np.asarray(fp, bool) for fp in footprints]
        bm = [None if fp is None else self._background(fp) for fp in footprints]
        self.model = HandSegmenter(HandSettings(work_width=self.s.work_width))
        ahead, self._next = self._next, None
        if ahead is not None:
            self.model.motion = self._planned(ahead, self.model)
        self._submit_next()  # the next fit's, while the pass goes on to it
        self.model.fit(rgb, om, bm)
        self.fitted = True

    def _planned(self, ahead: Future[tuple[list[np.ndarray], list[np.ndarray] | None]],
                 model: HandSegmenter) -> Callable[[list[np.ndarray]], list[np.ndarray] | None]:
        def motion(smalls: list[np.ndarray]) -> list[np.ndarray] | None:
            try:
                planned, masks = ahead.result()
            except Exception:  # computed again below, where it raises if it must
                planned, masks = [], None
            if len(planned) == len(smalls) and all(
                    a.shape == b.shape and np.array_equal(a, b)
                    for a, b in zip(planned, smalls, strict=True)):
                self.motion_ahead[0] += 1
                return masks
            self.motion_ahead[1] += 1
            return model.motion_masks(smalls)
        return motion

    def __call__(self, frame_bgr: np.ndarray, footprint: np.ndarray | None = None
                 ) -> np.ndarray:
        """Hand and tool pixels (bool, frame size); ``footprint``: the object's projected
        silhouette when known."""
        if not self.fitted:
            return np.zeros(frame_bgr.shape[:2], bool)
        m = self.model.segment(cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2RGB), footprint)
        return np.asarray(m.hand | m.tool)


class HandsAhead:
    """The next frame's hand mask, segmented on a worker thread while the backward pass
    finishes the current frame.

    Frame i's segmentation needs frame i + 1's tracked footprint (the object's predicted
    silhouette) and the hand model, nothing else the pass computes: once the footprint is
    known, ``start(i, footprint)`` reads frame i and segments it beside the rest of frame
    i + 1's work (OpenCV and most of numpy let go of the GIL). ``take(i)`` hands over
    (frame, mask, mask_stats) of exactly that call, or None when frame i was not started.
    The caller must not start a frame whose hand model will change before it is segmented
    (a refit), nor change the footprint array it passed.
    """

    def __init__(self, segment: Callable[[np.ndarray, np.ndarray | None], np.ndarray],
                 frame: Callable[[int], np.ndarray]) -> None:
        self.segment, self.frame = segment, frame
        self._pool: ThreadPoolExecutor | None = None
        self._job: tuple[int, Future[tuple[np.ndarray, np.ndarray,
                                           tuple[int, Circle | None]]]] | None = None

    def _run(self, i: int, footprint: np.ndarray | None
             ) -> tuple[np.ndarray, np.ndarray, tuple[int, Circle | None]]:
        img = self.frame(i)
        hands = self.segment(img, footprint)
        return img, hands, mask_stats(hands)

    def start(self, i: int, footprint: np.ndarray | None) -> None:
        if self._job is not None:
            self._job[1].cancel()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="hands-ahead")
        self._job = (i, self._pool.submit(self._run, i, footprint))

    def take(self, i: int) -> tuple[np.ndarray, np.ndarray, tuple[int, Circle | None]] | None:
        job, self._job = self._job, None
        if job is None or job[0] != i:
            if job is not None and not job[1].cancel():
                job[1].exception()  # let it end: the caller segments next, never two at once
            return None
        return job[1].result()

    def close(self) -> None:
        if self._job is not None:
            self._job[1].cancel()
            self._job = None
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


def fit_schedule(n_frames: int, fit_frames: int, fit_span: int, refit_every: int
                 ) -> list[list[int]]:
    """The frames the backward pass (pipeline.sequence) fits the hand model on, in order:
    ``fit_frames`` spread over the last ``fit_span`` frames, then at every ``refit_every``-th
    frame of the pass (frame i, before it is tracked) ``fit_frames`` spread over the frames
    tracked so far (i + 1 .. the last)."""
    last = n_frames - 1
    out = [[int(f) for f in np.unique(np.linspace(max(0, last - fit_span), last,
                                                  fit_frames).round())]]
    for done in range(refit_every, n_frames, refit_every) if refit_every > 0 else ():
        first = last - done + 1  # the lowest frame tracked so far
        out.append([first + int(j) for j in np.unique(np.linspace(0, done - 1, fit_frames)
                                                       .round().astype(int))])
    return out


def no_hands(frame_bgr: np.ndarray, footprint: np.ndarray | None = None) -> np.ndarray:
    return np.zeros(frame_bgr.shape[:2], bool)


def default_hand_segmenter() -> VideoHands:
    return VideoHands()
