"""Label clips on constructed frames: action frames kept, circles hold part and hands, the clip
decodes forwards with the kept frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from extractor.output.clips import cut_label_clip
from extractor.output.labels import mask_stats

H, W, N = 180, 320, 40


def _disc(cx: float, cy: float, r: float) -> np.ndarray:
    m = np.zeros((H, W), np.uint8)
    cv2.circle(m, (int(cx), int(cy)), int(r), 1, -1)
    return m.astype(bool)


def _hand_at(i: int) -> tuple[float, float] | None:
    if i < 8 or i >= 34:  # no hand at the start and end of the step
        return None
    s = (i - 8) / 26
    return 260 - 110 * np.sin(np.pi * s), 40 + 30 * s  # reaches in and leaves


def _part(i: int) -> np.ndarray:
    return _disc(120 + 0.3 * i, 100, 25)


def _hand(i: int) -> np.ndarray:
    c = _hand_at(i)
    return np.zeros((H, W), bool) if c is None else _disc(c[0], c[1], 18)


def _frame(i: int) -> np.ndarray:
    img = np.full((H, W, 3), 60, np.uint8)
    img[_part(i)] = (200, 40, 40)
    img[_hand(i)] = (220, 170, 140)
    cv2.putText(img, str(i), (5, 170), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
    return img


def test_label_clip_keeps_action_and_holds_part_and_hand(tmp_path: Path) -> None:
    clip = cut_label_clip(range(N), _part, _hand, _frame, tmp_path / "c.mp4", fps=30, out_px=96)
    assert clip is not None
    assert clip.frames == tuple(range(8, 34))  # only frames with a hand
    assert clip.containment_share() >= 0.95
    assert len({c.r for c in clip.circles}) == 1  # the label does not breathe
    centres = np.array([(c.cx, c.cy) for c in clip.circles])
    assert np.abs(np.diff(centres, axis=0)).max() < 6  # nor jump
    cap = cv2.VideoCapture(str(clip.path))
    n = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        assert img.shape == (96, 96, 3)
        n += 1
    assert n == len(clip.frames)


def test_no_hands_keeps_every_frame_and_missing_part_gives_none(tmp_path: Path) -> None:
    empty = np.zeros((H, W), bool)
    clip = cut_label_clip(range(10), _part, lambda i: empty, _frame, tmp_path / "a.mp4", 30)
    assert clip is not None and clip.frames == tuple(range(10))
    assert cut_label_clip(range(10), lambda i: empty, _hand, _frame, tmp_path / "b.mp4",
                          30) is None


def test_kept_hand_stats_give_the_same_label_as_the_masks(tmp_path: Path) -> None:
    """A pass that kept each frame's mask_stats spares the labels the hand masks."""
    kept = {i: mask_stats(_hand(i)) for i in range(N)}
    a = cut_label_clip(range(N), _part, _hand, _frame, tmp_path / "a.mp4", fps=30, out_px=96)
    b = cut_label_clip(range(N), _part, None, _frame, tmp_path / "b.mp4", fps=30, out_px=96,
                       hand_stats=kept.__getitem__)
    assert a is not None and b is not None
    assert (a.frames, a.circles, a.hand_circles) == (b.frames, b.circles, b.hand_circles)
    assert a.path.read_bytes() == b.path.read_bytes()
    assert mask_stats(np.zeros((H, W), bool)) == (0, None)


def test_bgr_frames_give_the_same_clip(tmp_path: Path) -> None:
    """Frames read as BGR (a frame store's own) and cropped as they are make the clip that
    RGB frames make: every channel is resampled alone."""
    a = cut_label_clip(range(N), _part, _hand, _frame, tmp_path / "a.mp4", fps=30, out_px=96)
    b = cut_label_clip(range(N), _part, _hand,
                       lambda i: np.ascontiguousarray(_frame(i)[:, :, ::-1]),
                       tmp_path / "b.mp4", fps=30, out_px=96, frames_bgr=True)
    assert a is not None and b is not None
    assert (a.frames, a.circles) == (b.frames, b.circles)
    assert a.path.read_bytes() == b.path.read_bytes()
