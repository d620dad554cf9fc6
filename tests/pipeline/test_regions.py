"""regions: the image boxes of parts' 3D boxes and hands near a box."""

from __future__ import annotations

import numpy as np

from extractor.pipeline.regions import bboxes_px, hand_near_box
from extractor.vision.camera import Intrinsics

K = Intrinsics(fx=100.0, fy=100.0, cx=50.0, cy=40.0, width=100, height=80)


def test_boxes_project_in_one_call_and_unseeable_boxes_are_none() -> None:
    lo = np.array([[-0.5, -0.5, 4.5],    # in front of the camera, centred
                   [-0.5, -0.5, -1.0],   # reaches behind the camera
                   [50.0, 50.0, 5.0]])   # far outside the image
    hi = lo + np.array([1.0, 1.0, 1.0])
    boxes = bboxes_px(K, np.eye(4), lo, hi)
    # corners at z 4.5 span +-0.5 * 100 / 4.5 = 11.1 px around the centre
    assert boxes[0] == (38, 28, 62, 52)
    assert boxes[1] is None and boxes[2] is None
    T = np.eye(4)
    T[0, 3] = 0.45  # the camera moved left: the box moves right by 0.45 * 100 / z px
    moved = bboxes_px(K, T, lo[:1], hi[:1])[0]
    assert moved is not None and moved[0] > boxes[0][0] and moved[2] > boxes[0][2]


def test_hands_near_a_box_within_the_margin_or_the_box_size() -> None:
    hands = np.zeros((80, 100), bool)
    box = (30, 34, 40, 44)  # y0, y1, x0, x1 inclusive: 5 x 5 px
    hands[30, 60] = True  # 16 px to the right of the box
    assert not hand_near_box(hands, box, 10)
    assert hand_near_box(hands, box, 16)
    big = (30, 34, 20, 44)  # 25 px wide: its own size is the margin
    assert hand_near_box(hands, big, 0)
