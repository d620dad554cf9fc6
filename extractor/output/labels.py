"""Circular video labels: the circle around a step's part, hands and tools, per frame.

For the part's minimal enclosing circle (c_p, r_p) and the hands-and-tools circle (c_h, r_h)
(a tool and the hand holding it, or two hands, merged into one circle first), the label is the
smallest circle holding both:

    r_l = (|c_h - c_p| + r_h + r_p) / 2
    c_l = c_p + (r_l - r_p) (c_h - c_p) / |c_h - c_p|

(when one circle already holds the other, the label is that circle). Over a step the centre is
smoothed with a rolling average and the radius is the median, so the label neither jitters nor
breathes while it plays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Circle:
    cx: float
    cy: float
    r: float

    def contains(self, other: Circle, slack: float = 1e-6) -> bool:
        d = float(np.hypot(other.cx - self.cx, other.cy - self.cy))
        return d + other.r <= self.r + slack


def enclosing_circle(mask: np.ndarray) -> Circle | None:
    """Minimal enclosing circle of every contour of a boolean mask (None when empty)."""
    # a C-contiguous boolean mask is already 0/1 bytes: view it instead of copying it
    m = (mask.view(np.uint8) if mask.dtype == np.bool_ and mask.flags.c_contiguous
         else np.ascontiguousarray(mask, dtype=np.uint8))
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    pts = np.concatenate(contours).reshape(-1, 2).astype(np.float32)
    (cx, cy), r = cv2.minEnclosingCircle(pts)
    # minEnclosingCircle runs through pixel centres; +0.5 px covers the pixels' own extent.
    return Circle(float(cx), float(cy), float(r) + 0.5)


def mask_stats(mask: np.ndarray) -> tuple[int, Circle | None]:
    """What a label needs of a hand-and-tool mask: its pixel count (the action mask) and its
    enclosing circle. A few bytes per frame, so the backward pass, which segments every frame
    anyway, can keep them for the labels instead of the labels segmenting the frames again."""
    n = int(np.count_nonzero(mask))
    return n, enclosing_circle(mask) if n else None


def label_circle(part: Circle, hands: Circle | None) -> Circle:
    """The label circle from the part circle and the merged hands-and-tools circle."""
    if hands is None:
        return part
    dx, dy = hands.cx - part.cx, hands.cy - part.cy
    d = float(np.hypot(dx, dy))
    if part.contains(hands):
        return part
    if hands.contains(part):
        return hands
    r_l = (d + hands.r + part.r) / 2.0
    k = (r_l - part.r) / d
    return Circle(part.cx + k * dx, part.cy + k * dy, r_l)


def action_frames(hand_tool_pixels: Sequence[int], min_pixels: int = 50) -> list[bool]:
    """Frames worth showing: those where a hand or tool is visible (the action mask)."""
    return [n >= min_pixels for n in hand_tool_pixels]


def stabilise(circles: Sequence[Circle], window: int = 15) -> list[Circle]:
    """Rolling average of the centre (centred window) and the median radius of the step."""
    if not circles:
        return []
    c = np.array([[k.cx, k.cy] for k in circles], float)
    r = float(np.median([k.r for k in circles]))
    half = max(window, 1) // 2
    csum = np.vstack([np.zeros((1, 2)), np.cumsum(c, axis=0)])
    out = []
    for i in range(len(circles)):
        a, b = max(0, i - half), min(len(circles), i + half + 1)
        m = (csum[b] - csum[a]) / (b - a)
        out.append(Circle(float(m[0]), float(m[1]), r))
    return out


def crop_circle(frame: np.ndarray, circle: Circle, out_px: int) -> np.ndarray:
    """The square around the circle, resampled to ``out_px`` x ``out_px``; outside the frame is
    filled with the border colour so the label never shows a black wedge at image edges."""
    r = max(circle.r, 1.0)
    scale = out_px / (2.0 * r)
    m = np.array([[scale, 0, out_px / 2 - scale * circle.cx],
                  [0, scale, out_px / 2 - scale * circle.cy]], np.float32)
    return cv2.warpAffine(frame, m, (out_px, out_px), flags=cv2.INTER_AREA,
                          borderMode=cv2.BORDER_REPLICATE)
