"""Where things are for the backward pass: a part's box in the image, hands near a box or
the object, and which directions a part standing on the table cannot leave by."""

from __future__ import annotations

import cv2
import numpy as np

from extractor.geometry.graph import AssemblyGraph
from extractor.vision.camera import Intrinsics

_CORNERS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], bool)


def project_boxes(k: Intrinsics, T: np.ndarray, lo: np.ndarray, hi: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The image extents of the 3D boxes ``lo``, ``hi`` (P, 3) at pose T, in one projection
    of their corners, unclipped: (u_min, v_min, u_max, v_max, behind), each (P,); ``behind``
    marks a box with a corner not in front of the camera (its extent then bounds nothing)."""
    corners = np.where(_CORNERS[None], hi[:, None, :], lo[:, None, :])  # (P, 8, 3)
    pc = corners @ T[:3, :3].T + T[:3, 3]
    behind = (pc[..., 2] <= 1e-6).any(axis=1)
    z = np.where(pc[..., 2] > 1e-6, pc[..., 2], 1.0)
    u = k.fx * pc[..., 0] / z + k.cx
    v = k.fy * pc[..., 1] / z + k.cy
    return u.min(axis=1), v.min(axis=1), u.max(axis=1), v.max(axis=1), behind


def bboxes_px(k: Intrinsics, T: np.ndarray, lo: np.ndarray, hi: np.ndarray
              ) -> list[tuple[int, int, int, int] | None]:
    """Image boxes (x0, y0, x1, y1, exclusive ends, clipped to the image) of the 3D boxes
    ``lo``, ``hi`` (P, 3) at pose T, all in one projection; None for a box that reaches
    behind the camera or lies outside the image."""
    u0, v0, u1, v1, bad = project_boxes(k, T, lo, hi)
    x0 = np.clip(np.floor(u0), 0, k.width).astype(int)
    x1 = np.clip(np.ceil(u1), 0, k.width).astype(int)
    y0 = np.clip(np.floor(v0), 0, k.height).astype(int)
    y1 = np.clip(np.ceil(v1), 0, k.height).astype(int)
    return [None if bad[j] or x1[j] <= x0[j] or y1[j] <= y0[j]
            else (int(x0[j]), int(y0[j]), int(x1[j]), int(y1[j])) for j in range(len(lo))]


def hand_near_box(hands: np.ndarray, box: tuple[int, int, int, int], margin_px: int
                   ) -> bool:
    """Any hand pixel within ``margin_px``, or the box's own larger side, of the box
    (y0, y1, x0, x1 inclusive, in the pixels of ``hands``)."""
    y0, y1, x0, x1 = box
    m = max(margin_px, y1 - y0 + 1, x1 - x0 + 1)
    return bool(hands[max(0, y0 - m):y1 + m + 1, max(0, x0 - m):x1 + m + 1].any())


def hands_near(hands: np.ndarray, footprint: np.ndarray, band_px: int = 24) -> float:
    """Share of the object's neighbourhood (its footprint grown by ``band_px``) under hands,
    at a quarter of the resolution (a coarse question)."""
    fp = footprint[::4, ::4].astype(np.uint8)
    b = max(1, band_px // 4)
    near = cv2.dilate(fp, np.ones((2 * b + 1, 2 * b + 1), np.uint8)) > 0
    n = int(np.count_nonzero(near))
    return float(np.count_nonzero(hands[::4, ::4] & near)) / n if n else 0.0


def grounded_blockers(graph: AssemblyGraph, ids: list[str], vertices: list[np.ndarray],
                       up: tuple[float, float, float] = (0.0, 1.0, 0.0)
                       ) -> dict[str, list[frozenset[str]]]:
    """Per part, the blocker sets of its candidate directions, without the directions that
    go down into the table for the parts that stand on it (the graph has no table: to it a
    chassis is always free downwards, so nothing on top of it would ever have to leave
    first). +Y is up, as in the planner."""
    u = np.asarray(up, np.float64)
    heights = [v @ u for v in vertices]
    lo = min(float(h.min()) for h in heights)
    span = max(float(h.max()) for h in heights) - lo
    out: dict[str, list[frozenset[str]]] = {}
    for i, pid in enumerate(ids):
        d = graph.dirs[i]
        sets = [frozenset(graph.names(b)) for b in d.blockers]
        if float(heights[i].min()) <= lo + 0.02 * span:
            keep = [blk for v, blk in zip(d.vectors, sets, strict=True) if float(v @ u) > -0.7]
            sets = keep or sets
        out[pid] = sets
    return out
