"""How far the background moved between two consecutive frames: did the camera move?

The pose's hold (pass_state.PassState.hold_lasts) assumes the camera stands still while a
hand moves a large part: the tracker's update then follows the part, and the previous pose
is the better one. A camera turn looks alike to the tracker (the update moves, the held pose
explains less and less), but there the background moves too. Corners of the frame outside
the object and the hands are followed by pyramidal Lucas-Kanade flow; their median
displacement is the camera's image motion (a hand-held camera's shake is a pixel or so per
frame, a turn of 2 degrees per frame some fifteen at 640 pixels).
"""

from __future__ import annotations

import cv2
import numpy as np


def grey_small(frame_bgr: np.ndarray, downscale: int = 2) -> np.ndarray:
    """The frame in grey at 1/``downscale`` of its size (what background_shift_px takes)."""
    g = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY)
    if downscale > 1:
        g = cv2.resize(g, (g.shape[1] // downscale, g.shape[0] // downscale),
                       interpolation=cv2.INTER_AREA)
    return g


def background_shift_px(prev_grey: np.ndarray, grey: np.ndarray, keep_out: np.ndarray,
                        max_corners: int = 120, min_points: int = 12) -> float | None:
    """Median displacement, in pixels of ``grey``, of corners of ``prev_grey`` outside
    ``keep_out`` (bool, any size: resized to the grey frames; the object grown by a margin
    and the hands) followed into ``grey``; None when the background has too few corners
    to tell (a plain table) or too few were followed (a cut)."""
    if prev_grey.shape != grey.shape:
        return None
    h, w = grey.shape
    out = cv2.resize(keep_out.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    mask = np.where(out > 0, 0, 255).astype(np.uint8)
    pts = cv2.goodFeaturesToTrack(prev_grey, max_corners, 0.01, 6, mask=mask, blockSize=5)
    if pts is None or len(pts) < min_points:
        return None
    nxt, status, _ = cv2.calcOpticalFlowPyrLK(prev_grey, grey, pts, np.empty_like(pts),
                                              winSize=(15, 15), maxLevel=3)
    ok = status.ravel() == 1
    if int(ok.sum()) < min_points:
        return None
    d = np.linalg.norm((nxt - pts).reshape(-1, 2)[ok], axis=1)
    return float(np.median(d))

