"""Hand and tool segmentation: precision and recall on rendered hands with known masks (the
synth generator's), constructed frames, and a sanity check on real skin (../shared).

Figures (32 frames spread over the video, through mp4v, footprints given as object masks,
the toy car, stated plan; precision P / recall R of the hand mask). Tuned on seeds 11-13 only;
seeds 21-30 are held out and reported (benchmark harness: every difficulty of every seed).

Before (colour + persistence, commit 5b5b10b), held-out 21-30 means: easy P 0.89 R 0.78
(worst R 0.15: easy 21, light skin on wood), medium P 0.86 R 0.78, hard P 0.81 R 0.66.

Motion-seeded skin model (fit: each sampled frame against the median of its neighbours
aligned by ORB homographies, a second plane for the wall's parallax; skin seeds must move)
plus a per-frame refinement from the frame's own confident hand pixels:
- development 11-13 means: easy P 0.98 R 0.92, medium P 0.93 R 0.78, hard P 0.92 R 0.85.
- held-out 21-30 means: easy P 0.97 R 0.94 (worst P 0.92, R 0.78), medium P 0.95 R 0.93
  (worst P 0.86, R 0.74), hard P 0.90 R 0.77 (worst P 0.76, R 0.47: dark skin under dim,
  changing light). The ones asserted here: easy 21 P 0.95 R 0.99, easy 22 P 0.98 R 0.82,
  medium 25 P 0.98 R 0.97, hard 23 P 0.97 R 0.63.
(Motion seeding alone, commit 7ac090a: held-out easy 0.97/0.92, medium 0.94/0.90, hard
0.91/0.73.) Segment time after fitting: see benchmarks/synth_and_hands.py.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from extractor.vision.hands import (
    HandSegmenter,
    HandSettings,
    _apply_gain,
    _channel_medians,
    _link_homographies,
    _moving_masks,
    _stack_median_u8,
)

ROOT = Path(__file__).resolve().parents[2]
CAR = ROOT / "assets" / "toy_car" / "toy_car.glb"


def _through_mp4(frames: list[np.ndarray], path: Path) -> list[np.ndarray]:
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 30.0, (w, h))
    for f in frames:
        writer.write(np.ascontiguousarray(f[:, :, ::-1]))
    writer.release()
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        out.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    assert len(out) == len(frames)
    return out


def _precision_recall(gl, tmp_path: Path, difficulty: str, seed: int) -> tuple[float, float]:
    from extractor.synth.generate import SynthSettings, SynthVideo

    if not CAR.exists():
        pytest.skip("assets/toy_car/toy_car.glb not built")
    video = SynthVideo(gl, CAR, SynthSettings(seed=seed, difficulty=difficulty, plan="stated"))
    try:
        picks = np.linspace(0, video.n_frames - 1, 32).astype(int)
        truth = [video.render(int(f)) for f in picks]
    finally:
        video.release()
    rgbs = _through_mp4([t.rgb for t in truth], tmp_path / "frames.mp4")
    footprints = [t.footprint for t in truth]
    ring = np.ones((15, 15), np.uint8)
    backgrounds = [~cv2.dilate(f.astype(np.uint8), ring).astype(bool) for f in footprints]
    seg = HandSegmenter()
    seg.fit(rgbs, footprints, backgrounds)
    tp = fp = fn = 0
    for rgb, t, fpm in zip(rgbs, truth, footprints, strict=True):
        hand = seg.segment(rgb, fpm).hand
        tp += int((hand & t.hand).sum())
        fp += int((hand & ~t.hand).sum())
        fn += int((~hand & t.hand).sum())
    return tp / max(tp + fp, 1), tp / max(tp + fn, 1)


@pytest.mark.gl
@pytest.mark.slow
def test_precision_and_recall_on_easy_rendered_hands(gl, tmp_path: Path) -> None:
    """Held-out seeds (never tuned on); bounds just under the figures in the docstring."""
    p21, r21 = _precision_recall(gl, tmp_path, "easy", 21)  # light skin on a wooden table
    p22, r22 = _precision_recall(gl, tmp_path, "easy", 22)
    assert min(p21, p22) >= 0.93
    assert min(r21, r22) >= 0.78 and (r21 + r22) / 2 >= 0.88


@pytest.mark.gl
@pytest.mark.slow
def test_precision_and_recall_on_medium_and_hard_rendered_hands(gl, tmp_path: Path) -> None:
    p, r = _precision_recall(gl, tmp_path, "medium", 25)
    assert p >= 0.95 and r >= 0.93
    p, r = _precision_recall(gl, tmp_path, "hard", 23)
    assert p >= 0.93 and r >= 0.58


def _frame_with_hand(tool: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grey-blue table, a skin-coloured hand blob entering from the right, optionally a blue
    screwdriver held at its fingertips; returns (rgb, hand truth, tool truth)."""
    rng = np.random.default_rng(0)
    h, w = 180, 320
    img = np.empty((h, w, 3), np.float32)
    img[:] = (110, 120, 140)
    hand = np.zeros((h, w), np.uint8)
    cv2.ellipse(hand, (250, 90), (70, 28), 0, 0, 360, 1, -1)
    cv2.rectangle(hand, (250, 70), (320, 110), 1, -1)
    hand_b = hand.astype(bool)
    shade = np.linspace(0.8, 1.1, w)[None, :, None]
    img[hand_b] = (np.array([205, 150, 120]) * shade.repeat(h, 0)[hand_b])
    toolm = np.zeros((h, w), np.uint8)
    if tool:
        cv2.rectangle(toolm, (120, 84), (184, 96), 1, -1)
        img[toolm.astype(bool)] = (40, 60, 200)
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), hand_b, toolm.astype(bool)


def test_prior_alone_finds_skin_on_a_plain_table() -> None:
    rgb, truth, _ = _frame_with_hand()
    hand = HandSegmenter().segment(rgb).hand
    assert (hand & truth).sum() / truth.sum() > 0.9
    assert (hand & ~truth).sum() / max(hand.sum(), 1) < 0.05


def test_fitted_model_and_tool_held_by_the_hand() -> None:
    """The model is fitted while the hand comes and goes without a tool; then the hand picks
    up a screwdriver. (A tool seen in every fitted frame is learned as background: a stated
    limit of colour alone; with motion it is not, see the next test.)"""
    frames = []
    for i in range(10):
        rgb, _, _ = _frame_with_hand(tool=False)
        if i % 3 == 0:
            rgb[:] = (110, 120, 140)  # persistence must not eat a hand that comes and goes
        frames.append(rgb)
    seg = HandSegmenter()
    seg.fit(frames, None, [np.ones(f.shape[:2], bool) for f in frames])
    rgb, hand_t, tool_t = _frame_with_hand(tool=True)
    masks = seg.segment(rgb)
    assert (masks.hand & hand_t).sum() / hand_t.sum() > 0.9
    assert (masks.hand & ~hand_t).sum() < 0.05 * hand_t.sum()
    assert (masks.tool & tool_t).sum() / tool_t.sum() > 0.8
    assert (masks.tool & ~tool_t).sum() < 0.2 * tool_t.sum()
    empty = seg.segment(np.full_like(rgb, (110, 120, 140)))
    assert not empty.hand.any() and not empty.tool.any()


def test_tool_in_every_fitted_frame_is_not_background() -> None:
    """The hand holds the screwdriver in EVERY fitted frame (colour persistence alone learned
    it as background); it moves with the hand, so motion keeps it out of B."""
    rng = np.random.default_rng(1)
    table = np.full((180, 320, 3), (110, 120, 140), np.float32)
    # a textured table (blotches): the camera's alignment needs features off the hand
    blotches = cv2.GaussianBlur(rng.normal(0, 1, (180, 320)).astype(np.float32), (0, 0), 2.0)
    table += 60.0 * blotches[..., None]
    table += rng.normal(0, 3, table.shape)
    table_u8 = np.clip(table, 0, 255).astype(np.uint8)
    rgb, hand_t, tool_t = _frame_with_hand(tool=True)
    fg = hand_t | tool_t

    def shifted(dy: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = np.roll(fg, dy, axis=0)
        out = table_u8.copy()
        out[m] = np.roll(rgb, dy, axis=0)[m]
        return out, np.roll(hand_t, dy, axis=0), np.roll(tool_t, dy, axis=0)

    frames = [shifted(dy)[0] for dy in (-60, -45, -30, -15, 15, 30, 45, 60)]
    seg = HandSegmenter()
    seg.fit(frames)
    frame, hand_t2, tool_t2 = shifted(5)  # a position not fitted on
    masks = seg.segment(frame)
    assert (masks.hand & hand_t2).sum() / hand_t2.sum() > 0.9
    assert (masks.hand & ~hand_t2).sum() < 0.05 * hand_t2.sum()
    assert (masks.tool & tool_t2).sum() / tool_t2.sum() > 0.8
    assert (masks.tool & ~tool_t2).sum() < 0.2 * tool_t2.sum()
    old = HandSegmenter(HandSettings(use_motion=False))
    old.fit(frames)
    assert (old.segment(frame).tool & tool_t2).sum() < 0.5 * tool_t2.sum()  # the old limit


def test_bad_frames_are_rejected() -> None:
    seg = HandSegmenter()
    with pytest.raises(ValueError):
        seg.segment(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError):
        seg.fit([])


def _box_centre(rgb: np.ndarray) -> np.ndarray:
    """The printed box's central region: the convex hull of its largest saturated
    yellow-orange component, shrunk to half its size about its centre."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    box = ((hsv[..., 0] >= 12) & (hsv[..., 0] <= 32) & (hsv[..., 1] > 120)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(box)
    centre = np.zeros(rgb.shape[:2], np.uint8)
    if n > 1:
        biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        pts = np.column_stack(np.nonzero(labels == biggest)[::-1]).astype(np.float32)
        hull = cv2.convexHull(pts).reshape(-1, 2)
        c = hull.mean(axis=0)
        cv2.fillConvexPoly(centre, (c + 0.5 * (hull - c)).astype(np.int32), 1)
    return centre.astype(bool)


@pytest.mark.shared
@pytest.mark.slow
def test_real_hand_holding_the_box(shared_dir: Path) -> None:
    """Real skin under indoor light, a skin-toned printed box (orange-brown trim).
    Measured when written: a hand-sized blob in 16 of 16 sampled frames; the box centre
    covered by "hand" 9 % on average, 20 % at worst (the trim's colour is skin-like)."""
    cap = cv2.VideoCapture(str(shared_dir / "real" / "opencv-box" / "box.mp4"))
    frames = []
    i = 0
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        if i % 5 == 0:
            frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        i += 1
    assert len(frames) > 50
    seg = HandSegmenter()
    seg.fit(frames)
    found, covered = 0, []
    sampled = frames[::6]
    for rgb in sampled:
        hand = seg.segment(rgb).hand
        n, _, stats, _ = cv2.connectedComponentsWithStats(hand.astype(np.uint8))
        big = stats[1:, cv2.CC_STAT_AREA].max() if n > 1 else 0
        found += big >= 0.005 * hand.size  # a hand-sized blob: skin is in every frame
        centre = _box_centre(rgb)
        if centre.sum() > 500:
            covered.append((hand & centre).sum() / centre.sum())
    assert found >= 0.9 * len(sampled)
    assert len(covered) >= 0.8 * len(sampled)
    assert float(np.mean(covered)) < 0.15 and max(covered) < 0.3


# -- the fast medians of the motion fit against numpy's (same values, so the same masks) ---

def test_histogram_channel_medians_equal_numpy_median() -> None:
    """Odd and even pixel counts (an even count averages the two middle values), few
    values (ties, middle values far apart: 0 and 255), one and three channels."""
    rng = np.random.default_rng(3)
    shapes = [(1, 1, 3), (1, 2, 3), (2, 2, 3), (3, 5, 3), (4, 5, 3), (180, 320, 3), (181, 319, 3),
              (7, 9), (6, 10), (1, 1)]
    for shape in shapes:
        for levels in (2, 3, 256):
            img = (rng.integers(0, levels, shape) * (255 // (levels - 1))).astype(np.uint8)
            ref = np.median(img.reshape(-1, img.shape[2] if img.ndim == 3 else 1), axis=0)
            got = _channel_medians(img)
            assert got.dtype == ref.dtype and np.array_equal(got, ref), (shape, levels)
    half = np.zeros((2, 2, 3), np.uint8)
    half[0] = 255
    assert np.array_equal(_channel_medians(half), [127.5] * 3)  # the even-count mean
    strided = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)[::3, 1::2]
    assert np.array_equal(_channel_medians(strided), np.median(strided.reshape(-1, 3), axis=0))


def test_stack_median_equals_numpy_median_cast_to_uint8() -> None:
    """Every stack size up to 12, random values and the extremes (an even count's mean of
    0 and 255 truncates to 127, of 255 and 255 must not overflow); plus the 0-1 principle:
    every pattern of zeros and ones over the stack, one pattern per pixel. Inputs stay
    untouched."""
    rng = np.random.default_rng(4)
    for m in range(1, 13):
        for levels in (2, 3, 256):
            stack = [(rng.integers(0, levels, (9, 13, 3)) * (255 // (levels - 1))).astype(np.uint8)
                     for _ in range(m)]
            before = [x.copy() for x in stack]
            ref = np.median(np.stack(stack), axis=0).astype(np.uint8)
            got = _stack_median_u8(stack)
            assert got.dtype == np.uint8 and np.array_equal(got, ref), (m, levels)
            assert all(np.array_equal(a, b) for a, b in zip(stack, before, strict=True))
        patterns = (np.arange(2 ** m)[None, :] >> np.arange(m)[:, None]) & 1
        stack01 = [(p * 255).astype(np.uint8).reshape(1, -1) for p in patterns]
        ref01 = np.median(np.stack(stack01), axis=0).astype(np.uint8)
        assert np.array_equal(_stack_median_u8(stack01), ref01), m


def test_gain_table_equals_float_gain() -> None:
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (31, 17, 3), dtype=np.uint8)
    gains = (rng.uniform(0.2, 3.0, 3), np.array([1.0, 0.5, 255 / 3]), np.array([9.0, 0.0, 1.0]))
    for gain in gains:
        assert np.array_equal(_apply_gain(img, gain),
                              np.clip(img * gain, 0, 255).astype(np.uint8))


def _moving_masks_reference(smalls: list[np.ndarray], s: HandSettings) -> list[np.ndarray] | None:
    """The motion masks written plainly (np.median everywhere, every warp done per plane),
    as before the fast medians."""
    n = len(smalls)
    if n < 3:
        return None
    greys = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in smalls]
    links = _link_homographies(greys, s.orb_features, s.max_parallax_px)
    h, w = greys[0].shape
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * s.motion_band_px + 1,) * 2)
    out = []
    for i in range(n):
        diff = None
        for plane in (0, 1):
            if plane == 1 and all(lk is None or lk[0] is lk[1] for lk in links):
                break
            stack = [smalls[i]]
            for step in (-1, 1):
                hm = np.eye(3)
                j = i
                for _ in range(s.motion_neighbours):
                    link = links[j - 1] if step < 0 and j > 0 else (
                        links[j] if step > 0 and j < n - 1 else None)
                    if link is None:
                        break
                    hm = hm @ (np.linalg.inv(link[plane]) if step < 0 else link[plane])
                    j += step
                    warped = cv2.warpPerspective(smalls[j], hm, (w, h),
                                                 borderMode=cv2.BORDER_REPLICATE)
                    gain = (np.median(smalls[i].reshape(-1, 3), axis=0) + 1.0) / (
                        np.median(warped.reshape(-1, 3), axis=0) + 1.0)
                    stack.append(np.clip(warped * gain, 0, 255).astype(np.uint8))
            if len(stack) < 3:
                break
            med = np.median(np.stack(stack), axis=0).astype(np.uint8)
            over = smalls[i].astype(np.int16) - cv2.dilate(med, k).astype(np.int16)
            under = cv2.erode(med, k).astype(np.int16) - smalls[i].astype(np.int16)
            d = np.maximum(over, under).max(axis=2)
            diff = d if diff is None else np.minimum(diff, d)
        if diff is None:
            out.append(np.zeros((h, w), bool))
            continue
        moved = (diff > s.motion_threshold).astype(np.uint8)
        out.append(cv2.morphologyEx(moved, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0)
    return out


def test_motion_masks_equal_the_plain_median_reference() -> None:
    """A textured table and a textured wall drifting apart (two planes: the second-plane
    path and its reuse of the first plane's warps where a link has one plane), a hand
    moving over them, light changing (gain matching), and a blank frame (a cut: failed
    links end the chains). The masks must equal the plain np.median version's, pixel for
    pixel."""
    rng = np.random.default_rng(6)
    h, w = 180, 320

    def texture(scale: float) -> np.ndarray:
        t = cv2.GaussianBlur(rng.normal(0, 1, (h + 80, w + 80)).astype(np.float32), (0, 0), scale)
        return 120.0 + 60.0 * t / t.std()

    table, wall = texture(2.0), texture(1.5)
    rgb, hand_t, _ = _frame_with_hand()
    frames = []
    for f in range(12):
        if f == 8:
            frames.append(np.full((h, w, 3), 128, np.uint8))
            continue
        img = np.empty((h, w, 3), np.float32)
        img[90:] = table[40 + f: 40 + f + 90, 40 + 2 * f: 40 + 2 * f + w, None]
        img[:90] = wall[40: 130, 40 + f // 2: 40 + f // 2 + w, None] * (0.9, 1.0, 1.1)
        img *= 1.0 + 0.03 * f  # the light brightens
        dy = 12 * f - 66
        m = np.roll(hand_t, dy, axis=0)
        img[m] = np.roll(rgb, dy, axis=0)[m]
        frames.append(np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))
    s = HandSettings()
    greys = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in frames]
    links = _link_homographies(greys, s.orb_features, s.max_parallax_px)
    assert any(lk is None for lk in links)  # the cut
    assert any(lk is not None and lk[0] is not lk[1] for lk in links)  # a second plane
    assert any(lk is not None and lk[0] is lk[1] for lk in links)  # and links without one
    got, ref = _moving_masks(frames, s), _moving_masks_reference(frames, s)
    assert got is not None and ref is not None and len(got) == len(ref) == len(frames)
    assert sum(int(m.sum()) for m in ref) > 0  # the hand moved
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a, b)
