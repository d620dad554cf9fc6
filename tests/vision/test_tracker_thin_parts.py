"""Thin parts and narrow gaps do not pull the contour at coarse scales.

A correspondence line is a step model: object on one side of the contour, background on the
other. Across a spoiler's thin wing, or across the gap between wing and body, a line longer
than the run sees the far side's colours as well; at a coarse scale its segments then say
"background" or "object" on the wrong side, and the tracker walked off a pose it had exactly
(car seed 23's last frame: from the true pose to 8 degrees off in four refinements). Lines
shorter than ``min_continuous_segments`` segments of a scale sit that scale out (SRT3D / ICG's
continuous distance)."""

from __future__ import annotations

import cv2
import numpy as np
import trimesh

from extractor.vision.silhouette import (
    CONTINUOUS_CAP_PX,
    RigidModel,
    _part_from_trimesh,
    continuous_px,
    mask_iou,
    render_colour,
    render_mask,
    sample_contour,
)
from extractor.vision.tracker import RegionTracker, TrackerSettings
from tests.vision.rigid_scenes import K_640, pose_at, rotation_error_deg

COLOURS_BGR = {"body": (40, 40, 210), "wing": (30, 30, 30), "strut_l": (30, 30, 30),
               "strut_r": (30, 30, 30)}


def spoiler_model() -> RigidModel:
    """A body with a thin wing on two struts above it, a gap between them (a car's spoiler)."""
    body = trimesh.creation.box((14.0, 5.0, 7.0))
    wing = trimesh.creation.box((16.0, 0.8, 2.0))
    wing.apply_translation((0.0, -5.5, 0.0))
    meshes = [("body", body), ("wing", wing)]
    for name, x in (("strut_l", -4.0), ("strut_r", 4.0)):
        strut = trimesh.creation.box((0.6, 3.0, 0.6))
        strut.apply_translation((x, -3.8, 0.0))
        meshes.append((name, strut))
    return RigidModel(tuple(_part_from_trimesh(n, m) for n, m in meshes), "spoiler")


def scene(model: RigidModel, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The model over a plain light table with sensor noise, rendered at twice the size and
    area-averaged (edges as a camera sees them)."""
    cols = np.concatenate([np.repeat(np.array(COLOURS_BGR[p.name], float)[None],
                                     len(p.faces), 0) for p in model.parts])
    bg = np.full((720, 1280, 3), (150, 180, 200), np.float32)
    bg += rng.normal(0.0, 4.0, bg.shape)
    big = render_colour(model, pose, K_640.scaled(1280, 720), cols,
                        background=bg.clip(0, 255).astype(np.uint8))
    return cv2.resize(big, (640, 360), interpolation=cv2.INTER_AREA)


def settle(tracker: RegionTracker, img: np.ndarray, model: RigidModel, pose: np.ndarray,
           rounds: int = 6) -> np.ndarray:
    """Refinements on a still frame, colours learned afresh from the pose's own silhouette
    each time (as registration polishes its fit, and as tracking does frame after frame)."""
    for _ in range(rounds):
        tracker.init_histograms(img, render_mask(model, pose, K_640))
        pose = tracker.refine(img, model, pose).pose
    return pose


def test_continuous_run_is_the_shorter_side_up_to_the_cap() -> None:
    mask = np.zeros((100, 100), np.uint8)
    mask[20:80, 10:16] = 1  # a bar 6 px wide
    mask[20:80, 30:90] = 1  # a block 12 px to its right
    # on the bar's left edge, normal pointing left: inside runs 5 px, outside to the border
    left = continuous_px(mask, np.array([[10.0, 50.0]]), np.array([[-1.0, 0.0]]))
    # on the block's left edge, normal left: the gap of 14 px to the bar is the short side
    gap = continuous_px(mask, np.array([[30.0, 50.0]]), np.array([[-1.0, 0.0]]))
    # on the block's right edge: 59 px inside, the image border 10 px out (empty): capped
    right = continuous_px(mask, np.array([[89.0, 50.0]]), np.array([[1.0, 0.0]]))
    assert 4 <= left[0] <= 6
    assert 12 <= gap[0] <= 14
    assert right[0] == CONTINUOUS_CAP_PX
    cs = sample_contour(spoiler_model(), pose_at(40.0, 0.3, 0.5), K_640, 200)
    assert cs.continuous_px is not None and len(cs.continuous_px) == len(cs.points_model)
    assert (cs.continuous_px < 12).any() and (cs.continuous_px >= CONTINUOUS_CAP_PX).any()


def test_a_thin_wing_does_not_pull_the_contour_off_the_true_pose() -> None:
    model = spoiler_model()
    errors = {}
    for min_segments in (3.0, 0.0):
        worst = 0.0
        for case in range(4):
            truth = pose_at(40.0 + 3 * case, 0.3 + 0.4 * case, 0.5 - 0.15 * case, 0.1 * case)
            img = scene(model, truth, np.random.default_rng(case))
            tr = RegionTracker(K_640, TrackerSettings(contour_source="direct",
                                                      min_continuous_segments=min_segments))
            pose = settle(tr, img, model, truth)
            worst = max(worst, rotation_error_deg(pose, truth))
            if min_segments:
                assert mask_iou(render_mask(model, pose, K_640),
                                render_mask(model, truth, K_640)) >= 0.98, case
        errors[min_segments] = worst
    assert errors[3.0] < 1.0, errors
    # every line at every scale (the tracker before): the wing pulls it degrees off
    assert errors[0.0] > 3.0 * errors[3.0], errors
