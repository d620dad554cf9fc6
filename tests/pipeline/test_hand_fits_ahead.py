"""The hand fits' motion masks computed ahead (pipeline.hands.plan_fits): the same model as
a fit that computes them itself, whether the plan was right or not; the schedule is the
frames the backward pass fits on."""

from __future__ import annotations

import cv2
import numpy as np

from extractor.pipeline.hands import VideoHands, fit_schedule


def _frames(n: int, seed: int = 1) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """BGR frames of a textured table with a skin-coloured blob moving over it, and the
    footprint of a grey box standing still in the middle."""
    rng = np.random.default_rng(seed)
    h, w = 180, 320
    blotches = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 2.0)
    table = np.full((h, w, 3), (140, 120, 110), np.float32) + 60.0 * blotches[..., None]
    box = np.zeros((h, w), bool)
    box[60:120, 110:200] = True
    frames, prints = [], []
    for i in range(n):
        img = table + rng.normal(0, 3, table.shape)
        img[box] = (90, 90, 90)
        hand = np.zeros((h, w), np.uint8)
        cv2.ellipse(hand, (40 + 12 * i, 40 + 5 * i), (40, 18), 20, 0, 360, 1, -1)
        img[hand > 0] = (120, 150, 205)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
        prints.append(box)
    return frames, prints


def _same_model(a: VideoHands, b: VideoHands) -> None:
    for name in ("skin_counts", "object_counts", "background_counts", "_lut", "_lut_inside",
                 "_weak_lut", "_other_lut"):
        assert np.array_equal(getattr(a.model, name), getattr(b.model, name)), name


def test_planned_fits_give_the_model_of_plain_fits() -> None:
    frames, prints = _frames(20)
    schedule = [[0, 3, 6, 9, 12], [1, 5, 9, 13, 17, 19], [2, 4, 6]]
    plain, ahead = VideoHands(), VideoHands()
    ahead.plan_fits(schedule, frames.__getitem__)
    try:
        for fits in schedule:
            plain.fit([frames[f] for f in fits], [prints[f] for f in fits])
            ahead.fit([frames[f] for f in fits], [prints[f] for f in fits])
            _same_model(plain, ahead)
            frame = frames[fits[-1]]
            assert np.array_equal(plain(frame, prints[0]), ahead(frame, prints[0]))
        assert ahead.motion_ahead == [3, 0]
    finally:
        ahead.close()


def test_a_wrong_plan_is_noticed_and_costs_only_time() -> None:
    frames, prints = _frames(12)
    plain, ahead = VideoHands(), VideoHands()
    ahead.plan_fits([[0, 2, 4, 6], [1, 3, 5]], frames.__getitem__)
    try:
        for fits in ([0, 2, 4, 7], [1, 3, 5], [6, 8, 10]):  # off, right, beyond the plan
            plain.fit([frames[f] for f in fits], [prints[f] for f in fits])
            ahead.fit([frames[f] for f in fits], [prints[f] for f in fits])
            _same_model(plain, ahead)
        # the third fit had no plan: computed in the fit, not counted
        assert ahead.motion_ahead == [1, 1]
    finally:
        ahead.close()


def test_schedule_is_the_frames_the_pass_fits_on() -> None:
    """The pass (pipeline.sequence.SequenceExtractor.run) fits on hand_fit_frames frames
    spread over the last hand_fit_span frames, then, at every hand_refit_every-th frame it
    comes to, on hand_fit_frames spread over the sorted frames it has tracked: replayed here
    with its own bookkeeping (a dict of tracked frames filled from the last one down)."""
    for n_frames, fit_frames, span, every in ((2350, 16, 60, 240), (100, 16, 60, 240),
                                              (700, 5, 10, 50), (30, 16, 60, 7), (50, 4, 9, 0)):
        last = n_frames - 1
        want = [[int(f) for f in np.unique(np.linspace(max(0, last - span), last,
                                                       fit_frames).round())]]
        poses = {last: None}
        for done, i in enumerate(range(last, -1, -1)):
            if every and done and done % every == 0:
                seen = sorted(poses)
                want.append([seen[j] for j in np.unique(np.linspace(
                    0, len(seen) - 1, fit_frames).round().astype(int))])
            poses[i] = None
        assert fit_schedule(n_frames, fit_frames, span, every) == want


def test_hands_ahead_hands_over_exactly_the_frame_it_started() -> None:
    from extractor.output.labels import mask_stats
    from extractor.pipeline.hands import HandsAhead

    frames, prints = _frames(8)
    seg = VideoHands()
    seg.fit(frames[:6], prints[:6])
    reads: list[int] = []

    def frame(i: int) -> np.ndarray:
        reads.append(i)
        return frames[i]

    ahead = HandsAhead(seg, frame)
    try:
        assert ahead.take(7) is None  # nothing started
        for i in (6, 5, 4):
            ahead.start(i, prints[i + 1])
            got = ahead.take(i)
            assert got is not None
            img, hands, stats = got
            assert img is frames[i]
            want = seg(frames[i], prints[i + 1])
            assert np.array_equal(hands, want) and stats == mask_stats(want)
        ahead.start(3, prints[4])
        assert ahead.take(2) is None  # another frame: not handed over, and dropped
        assert ahead.take(3) is None
        assert reads == [6, 5, 4, 3] or reads == [6, 5, 4]  # frame 3 read unless cancelled
    finally:
        ahead.close()


def test_background_from_the_footprints_box_equals_the_whole_frame_dilation() -> None:
    hands = VideoHands()
    rng = np.random.default_rng(4)
    h, w = 180, 320
    r = max(2, int(hands.s.background_margin_share * float(np.hypot(h, w))))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2)
    for i in range(30):
        fp = np.zeros((h, w), bool)
        if i:  # blobs anywhere, touching edges and corners too; the first is empty
            for _ in range(int(rng.integers(1, 4))):
                y, x = int(rng.integers(-20, h)), int(rng.integers(-20, w))
                dy, dx = int(rng.integers(1, 60)), int(rng.integers(1, 80))
                fp[max(0, y):y + dy, max(0, x):x + dx] = True
        want = cv2.dilate(fp.astype(np.uint8), kernel) == 0
        assert np.array_equal(hands._background(fp), want), i
