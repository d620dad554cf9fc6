"""Cut one circular video label per step from the source video.

For the frames of a step (source-video order, i.e. as the author filmed the assembly):
1. keep only the action: frames where a hand or tool is visible (if none is, keep them all so
   the label still shows the part);
2. per kept frame, the part circle (minimal enclosing circle of the part's projected
   footprint), the hands-and-tools circle (one circle around every hand and tool pixel: a tool
   and its hand, or two hands, are merged) and the label circle holding both;
3. smooth: rolling-average centre and one radius for the step: the median radius, or, when
   larger, the radius that holds part and hands around the smoothed centres in 97 % of the
   frames (the median alone loses a hand that reaches in from afar);
4. crop each kept frame to its circle, write the clip forwards with a codec that
   opencv-python-headless both writes and reads (mp4v).
The crop is square; the player masks it to a circle and draws the border.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from extractor.output.labels import (
    Circle,
    action_frames,
    crop_circle,
    enclosing_circle,
    label_circle,
    mask_stats,
    stabilise,
)

CLIP_FOURCC = "mp4v"


@dataclass(frozen=True)
class LabelClip:
    path: Path
    frames: tuple[int, ...]  # source frame numbers kept, in order
    circles: tuple[Circle, ...]  # stabilised label circle per kept frame (source pixels)
    part_circles: tuple[Circle | None, ...]
    hand_circles: tuple[Circle | None, ...]

    def containment_share(self) -> float:
        """Share of kept frames whose label circle holds both the part and the hands."""
        ok = 0
        for lab, p, h in zip(self.circles, self.part_circles, self.hand_circles, strict=True):
            ok += int((p is None or lab.contains(p, 1.0)) and (h is None or lab.contains(h, 1.0)))
        return ok / max(len(self.circles), 1)


def cut_label_clip(frames: Sequence[int], part_mask: Callable[[int], np.ndarray],
                   hand_mask: Callable[[int], np.ndarray] | None,
                   read_frame: Callable[[int], np.ndarray], out_path: Path, fps: float,
                   out_px: int = 256, window: int = 15, min_hand_px: int = 50,
                   max_frames: int = 450, keep_share: float = 0.97,
                   hand_stats: Callable[[int], tuple[int, Circle | None]] | None = None,
                   frames_bgr: bool = False) -> LabelClip | None:
    """The label of one step; None when the part is never in view.

    ``part_mask(i)``/``hand_mask(i)``: boolean masks of source frame ``i`` (hand mask includes
    tools); ``read_frame(i)``: its RGB image. ``hand_stats(i)``, when given, replaces
    ``hand_mask``: the ``mask_stats`` of frame ``i``'s hand mask, kept from an earlier pass
    (segmenting the hands again was half the label time). Frames beyond ``max_frames`` are
    subsampled so a long step makes a watchable, bounded clip. ``frames_bgr``: ``read_frame``
    gives BGR images (as decoded, e.g. a FrameStore's own frames): they are cropped as they
    are, sparing a colour conversion of every frame and of every crop (the crop resamples each
    channel alone, so the clip is the same, bit for bit).
    """
    if hand_stats is None and hand_mask is None:
        raise ValueError("cut_label_clip needs hand_mask or hand_stats")
    mask_of = hand_mask

    def stats_of(i: int) -> tuple[int, Circle | None]:
        if hand_stats is not None:
            return hand_stats(i)
        assert mask_of is not None
        return mask_stats(mask_of(i))
    frames = list(frames)
    if len(frames) > max_frames:
        pick = np.linspace(0, len(frames) - 1, max_frames).round().astype(int)
        frames = [frames[i] for i in pick]
    # Each hand mask is reduced to its pixel count and circle at once: holding every mask of
    # a long step until the action frames are known cost 230 kB per 640x360 frame.
    hand_px: list[int] = []
    hand_circle: dict[int, Circle | None] = {}
    for i in frames:
        n, hand_circle[i] = stats_of(i)
        hand_px.append(n)
    keep = action_frames(hand_px, min_hand_px)
    kept = [i for i, k in zip(frames, keep, strict=True) if k] or frames
    part_c: list[Circle | None] = []
    hand_c: list[Circle | None] = []
    raw: list[Circle] = []
    frames_used: list[int] = []
    last_part: Circle | None = None
    for i in kept:
        p = enclosing_circle(part_mask(i)) or last_part  # the part may be behind the hand
        h = hand_circle[i]
        if p is None:
            continue
        last_part = p
        part_c.append(p)
        hand_c.append(h)
        raw.append(label_circle(p, h))
        frames_used.append(i)
    if not raw:
        return None
    circles = stabilise(raw, window)
    # The median radius undercuts the frames where the hand reaches wide: take instead the
    # radius that holds part and hand around the smoothed centres in ``keep_share`` of the
    # frames, when it is larger. One radius per step, so the label never breathes.
    need = [_needed(c, p, h) for c, p, h in zip(circles, part_c, hand_c, strict=True)]
    # "higher": never interpolate below a frame, so at least keep_share of short clips fit
    r = max(circles[0].r, float(np.quantile(need, keep_share, method="higher")))
    circles = [Circle(c.cx, c.cy, r) for c in circles]
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fourcc = int(cv2.VideoWriter_fourcc(*CLIP_FOURCC))  # type: ignore[attr-defined]
    writer = cv2.VideoWriter(str(out_path), fourcc, fps,
                             (out_px, out_px))
    if not writer.isOpened():
        raise OSError(f"cannot write clip {out_path}")
    try:
        for i, c in zip(frames_used, circles, strict=True):
            crop = crop_circle(read_frame(i), c, out_px)
            writer.write(crop if frames_bgr else cv2.cvtColor(crop, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return LabelClip(out_path, tuple(frames_used), tuple(circles), tuple(part_c), tuple(hand_c))


def _needed(c: Circle, p: Circle | None, h: Circle | None) -> float:
    """Radius around c's centre that holds both p and h."""
    r = 0.0
    for o in (p, h):
        if o is not None:
            r = max(r, float(np.hypot(o.cx - c.cx, o.cy - c.cy)) + o.r)
    return r
