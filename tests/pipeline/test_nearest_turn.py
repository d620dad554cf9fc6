"""A re-registration turned end for end against the track gives way to its nearer turn."""

from __future__ import annotations

import cv2
import numpy as np

from extractor.pipeline.colours import nearest_turn, turned
from extractor.vision.registration import rotation_error_deg


def _pose(rvec: tuple[float, float, float], t: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, np.float64))[0]
    T[:3, 3] = t
    return T


CENTRE = np.array([0.0, 0.04, 0.0])


def test_a_pose_near_the_track_is_kept_as_it_is() -> None:
    tracked = _pose((0.3, 0.8, 0.1), (0.0, 0.05, 0.5))
    new = _pose((0.32, 0.85, 0.1), (0.004, 0.05, 0.5))
    assert nearest_turn(new, tracked, CENTRE) is new


def test_a_pose_turned_end_for_end_comes_back_to_the_tracked_orientation() -> None:
    tracked = _pose((0.3, 0.8, 0.1), (0.0, 0.05, 0.5))
    # a registration a few degrees off the track, but turned about the model's up axis
    new = turned(_pose((0.33, 0.84, 0.08), (0.005, 0.05, 0.5)), CENTRE, 1)
    assert rotation_error_deg(new, tracked) > 170
    near = nearest_turn(new, tracked, CENTRE)
    assert rotation_error_deg(near, tracked) < 5
    # the turn is about the model's centre: the centre stays where the registration put it
    c = np.append(CENTRE, 1.0)
    assert np.allclose(near @ c, new @ c)
