"""First pose in the pipeline: several object masks, one registration each, colour decides.

The registrar's automatic segmentation takes the object to be whatever is rare along the image
border. An object that touches the border (a base plate cut by the bottom edge) makes its own
colour "border colour" and loses that part of the mask; the silhouette fit then lands above
the object. The model's part colours (from its GLB) give a second, independent mask: pixels
whose chromaticity is close to a saturated part colour. Each mask (the registrar's own, the
colour mask, their union) is refined by GrabCut and registered; the candidate poses are then
judged by a score that does not depend on any mask:

    score = colour agreement (rendered flat part colours vs frame, colours.py)
          + recall of the colour mask by the silhouette   (a pose covering too little loses)
          - share of the silhouette's band outside that is object-coloured

and the 180-degree turns of the winner are compared by colour agreement (colours.py).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import cv2
import numpy as np

from extractor.pipeline.colours import FLAT, chroma, colour_agreement, turned
from extractor.render.renderer import PartRenderer
from extractor.vision.camera import Intrinsics
from extractor.vision.registration import Registrar, RegistrationError, grabcut_mask
from extractor.vision.silhouette import RigidModel, mask_iou
from extractor.vision.tracker import RegionTracker

_GREY = np.array([1.0 / 3.0, 1.0 / 3.0], np.float32)


@dataclass(frozen=True)
class RegisterSettings:
    chroma_tol: float = 0.06  # L1 chromaticity distance to a part colour for "object-like"
    min_saturation: float = 0.12  # part colours this close to grey are left out (unreliable)
    refine_rounds: int = 3
    band_px: int = 6


@dataclass(frozen=True)
class FirstPose:
    pose: np.ndarray
    score: float
    colour_agreement: float
    candidates: int


def object_colour_mask(frame_bgr: np.ndarray, colours: list[tuple[float, float, float]],
                       settings: RegisterSettings = RegisterSettings()) -> np.ndarray | None:
    """Pixels whose chromaticity is near a saturated part colour (uint8 0/1), holes filled;
    None when the model has no saturated colour."""
    cc = [chroma(np.asarray(c, np.float32) * 255.0) for c in set(colours)]
    cc = [c for c in cc if float(np.abs(c - _GREY).sum()) > settings.min_saturation]
    if not cc:
        return None
    rgb = cv2.cvtColor(cv2.GaussianBlur(frame_bgr, (5, 5), 0), cv2.COLOR_BGR2RGB)
    ch = chroma(rgb)
    d = np.min([np.abs(ch - c).sum(-1) for c in cc], axis=0)
    m = (d < settings.chroma_tol).astype(np.uint8)
    m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(m)
    labels = np.asarray(labels, np.int32)  # int32 already (no copy); typed for mypy
    if count <= 1:
        return None
    keep = stats[:, cv2.CC_STAT_AREA] >= max(30, 0.1 * stats[1:, cv2.CC_STAT_AREA].max())
    keep[0] = False
    out = keep[labels].astype(np.uint8)
    # fill holes (dark details inside a coloured body: windows, screws)
    contours, _ = cv2.findContours(out, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(out)
    cv2.drawContours(filled, contours, -1, 1, thickness=-1)
    return filled


def pose_score(frame_bgr: np.ndarray, colour_mask: np.ndarray | None, renderer: PartRenderer,
               k: Intrinsics, pose: np.ndarray, visible: np.ndarray,
               exclusion: np.ndarray | None, band_px: int) -> tuple[float, float]:
    """(score, colour agreement) of a pose; see the module docstring."""
    rgb = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2RGB)
    agree = colour_agreement(rgb, renderer, k, pose, visible, exclusion)
    if colour_mask is None:
        return agree, agree
    out = renderer.render(k, pose, visible=visible, light=FLAT)
    assert out.part_index is not None
    sil = (out.part_index >= 0).astype(np.uint8)
    cm = colour_mask > 0
    recall = float((cm & (sil > 0)).sum()) / max(float(cm.sum()), 1.0)
    ring = (cv2.dilate(sil, np.ones((2 * band_px + 1,) * 2, np.uint8)) > 0) & (sil == 0)
    spill = float((ring & cm).sum()) / max(float(ring.sum()), 1.0)
    return agree + recall - spill, agree


def register_first(frame_bgr: np.ndarray, model: RigidModel, registrar: Registrar,
                   tracker: RegionTracker, renderer: PartRenderer, k: Intrinsics,
                   visible: np.ndarray, colours: list[tuple[float, float, float]],
                   exclusion: np.ndarray | None = None,
                   rect: tuple[int, int, int, int] | None = None,
                   settings: RegisterSettings = RegisterSettings()) -> FirstPose:
    """The best pose over the registrar's own segmentation and the colour-mask ones."""
    cmask = object_colour_mask(frame_bgr, colours, settings)
    if cmask is not None and exclusion is not None:
        cmask = cmask & (exclusion == 0)
    poses: list[np.ndarray] = []
    errors: list[str] = []
    try:
        poses.append(registrar.register(frame_bgr, model, rect=rect, exclusion=exclusion,
                                        tracker=tracker, min_iou=0.0).pose)
    except RegistrationError as exc:
        errors.append(str(exc))
    if cmask is not None and cmask.sum() >= 50:
        masks = [cmask]
        with contextlib.suppress(RegistrationError):
            masks.append(grabcut_mask(frame_bgr, exclusion=exclusion, prior=cmask))
        for m in masks:
            try:
                poses.append(registrar.register(frame_bgr, model, mask=m, exclusion=exclusion,
                                                tracker=tracker, min_iou=0.0).pose)
            except RegistrationError as exc:
                errors.append(str(exc))
    if not poses:
        raise RegistrationError(errors[0] if errors else "object not found")
    centre = model.centre
    best, best_score, best_agree, n = poses[0], -np.inf, 0.0, 0
    for base in poses:
        for cand in [base] + [turned(base, centre, a) for a in range(3)]:
            if cand is not base:
                tracker.init_histograms(frame_bgr, registrar.renderer(model, base, k), exclusion)
                for _ in range(settings.refine_rounds):
                    cand = tracker.refine(frame_bgr, model, cand, exclusion).pose
            score, agree = pose_score(frame_bgr, cmask, renderer, k, cand, visible, exclusion,
                                      settings.band_px)
            n += 1
            if score > best_score:
                best, best_score, best_agree = cand, score, agree
    tracker.init_histograms(frame_bgr, registrar.renderer(model, best, k), exclusion)
    return FirstPose(best, float(best_score), float(best_agree), n)


def silhouette_iou(renderer_mask: np.ndarray, truth: np.ndarray) -> float:
    return mask_iou(renderer_mask, truth)
