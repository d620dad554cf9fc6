"""Hand and tool segmentation: an adaptive per-video skin-colour model, refined by what is
neither object nor background.

Colour space: YCrCb, quantised to ``Y/16 x Cr/4 x Cb/4`` bins (16 x 64 x 64). Skin chroma
clusters tightly in Cr/Cb across skin tones while Y carries most of the lighting, so the
model is finer in chroma than in luma. (Normalised rg chromaticity, which is shading
invariant, was tried and lost recall on the synthetic suite: noise at low light spreads it.)

1. Prior: a deliberately conservative YCrCb box (Cr 136..175, Cb 80..128, Y > 45) with a
   Cr - Cb gap, known to hold most skin under indoor light (Chai and Ngan style).
2. Per-video fit (``fit``): three histograms, skin S, object O and background B. B and O come
   from the caller's masks when given (``background_mask``: pixels believed to be the
   static scene, e.g. outside the tracked footprint; ``object_mask``: the footprint); without
   them, B is every pixel not taken as skin. S is seeded by MOTION: each sampled frame is
   compared with the per-pixel median of its neighbours in time, warped onto it by chained
   ORB homographies (the table plane, plus a second plane fitted to the outliers for the
   wall's parallax) and gain-matched; moving pixels of a wide skin colour (wider than the
   prior: dark skin in dim light) in large blobs seed S, and pixels that do not move feed B
   and O. A skin-coloured wooden table never moves, so it never seeds S however often a hand
   is in view, and a tool in every frame still moves with the hand. When nothing moves (a
   still hand, too few frames) the older seeding is used: the prior's blobs minus colours
   PERSISTENT over the frames. A few EM rounds then move pixels between the classes by
   posterior (skin only near motion).
3. Per frame (``segment``): one table lookup per pixel gives P(skin | colour); a threshold,
   a morphological clean-up, a minimum blob area and hysteresis give confident hand pixels;
   a GrabCut-like refinement (without the graph) then grows them by the frame's OWN hand
   colours against a ring of background around them (the shaded band of an arm that the
   video-wide model confuses with the table). Tools are regions touching a hand that none
   of S, O, B explains (low likelihood under all three).
   Tried and dropped (measured on development seeds): requiring blobs to touch the image
   border (the synthetic forearm ends inside the frame in some views: recall fell).

Everything per pixel is a cv2 call or one numpy gather, at ``work_width`` (default 320 px);
masks are returned at the input size.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

_YB, _CB = 4, 2  # bits dropped: Y/16, Cr/4, Cb/4
_NY, _NC = 256 >> _YB, 256 >> _CB
N_BINS = _NY * _NC * _NC


@dataclass(frozen=True)
class HandSettings:
    work_width: int = 320
    prior_cr: tuple[int, int] = (136, 175)
    prior_cb: tuple[int, int] = (80, 128)
    prior_y_min: int = 45
    prior_cr_minus_cb_min: int = 15
    skin_threshold: float = 0.4
    weak_max_density: float = 0.5  # times uniform, for hysteresis growth
    fit_threshold: float = 0.3  # lower while fitting: a weak first model still seeds S
    skin_prior: float = 0.15  # share of skin pixels expected in a frame with a hand
    min_blob_share: float = 0.002  # of the frame's pixels
    close_radius_px: int = 1  # at work resolution (wider bridges arm bands, costs precision)
    em_rounds: int = 3
    persistent_quantile: float = 0.2
    persistent_chunks: int = 8  # runs of consecutive sampled frames judged apart
    persistent_stability: float = 0.6  # quantile share / median share for "persistent"
    # per-frame refinement (``_refine``)
    refine_rounds: int = 2
    refine_reach_px: int = 6  # at work resolution
    refine_ratio: float = 2.0  # frame hand / ring likelihood to join
    tool_max_likelihood: float = 0.15  # S, O and B densities all below this times uniform
    tool_reach_px: int = 6  # at work resolution: how far from a hand a tool may start
    max_fit_frames: int = 40
    # motion (fit only): each sampled frame against the per-pixel median of its aligned
    # neighbours in time; skin seeds must move, the table does not
    use_motion: bool = True
    motion_neighbours: int = 4  # sampled frames each side
    motion_threshold: int = 20  # outside the neighbours' min..max band, per channel
    motion_band_px: int = 2  # misalignment tolerated (band = erode/dilate of the median)
    orb_features: int = 400
    max_parallax_px: float = 60.0  # second plane's corners within this of the first's
    min_motion_seed_share: float = 0.002  # of all sampled pixels, else colour alone
    # skin colours a moving seed may have: wider than the prior (dark skin in dim light)
    seed_cr_min: int = 128
    seed_cr_minus_cb_min: int = 6
    seed_y_min: int = 12


@dataclass
class HandMasks:
    hand: np.ndarray  # (H, W) bool
    tool: np.ndarray  # (H, W) bool
    skin_prob: np.ndarray  # (h, w) float32 at work resolution


def _bin_index(ycrcb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 YCrCb -> flat histogram bin index (int32)."""
    y = ycrcb[..., 0].astype(np.int32) >> _YB
    cr = ycrcb[..., 1].astype(np.int32) >> _CB
    cb = ycrcb[..., 2].astype(np.int32) >> _CB
    return (y * _NC + cr) * _NC + cb


def _bin_centres() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    y, cr, cb = np.meshgrid(np.arange(_NY), np.arange(_NC), np.arange(_NC), indexing="ij")
    return ((y << _YB) + (1 << _YB) // 2, (cr << _CB) + (1 << _CB) // 2,
            (cb << _CB) + (1 << _CB) // 2)


def _density(counts: np.ndarray) -> np.ndarray:
    """Histogram counts -> smoothed probability per bin: a small blur in chroma and between
    neighbouring luma slices (lighting moves colours along Y), plus a Laplace floor."""
    h = counts.reshape(_NY, _NC, _NC).astype(np.float32)
    h = np.stack([cv2.GaussianBlur(h[i], (5, 5), 0.8) for i in range(_NY)])
    padded = np.concatenate([h[:1], h, h[-1:]])
    h = 0.5 * h + 0.25 * (padded[:-2] + padded[2:])
    flat = h.ravel().astype(np.float64) + 1e-3
    return flat / flat.sum()


# cv2.calcHist counts in float32: exact while every count stays below 2**24
_HIST_EXACT_MAX_PX = 1 << 24


def _channel_medians(img: np.ndarray) -> np.ndarray:
    """``np.median(img.reshape(-1, C), axis=0)`` of a uint8 (H, W) or (H, W, C) image, from
    per-channel histograms (a 256-bin count and its cumulative sum; about 25x faster than
    numpy's partition at work size). Same values: an even count averages the two middle
    values, as np.median does ((a + b) / 2 in float64, exact for integers)."""
    if img.dtype != np.uint8:
        raise TypeError(f"uint8 image expected, got {img.dtype}")
    img = np.ascontiguousarray(img)
    c = 1 if img.ndim == 2 else img.shape[2]
    n = img.size // c
    if n == 0:
        raise ValueError("median of an empty image")
    lo_rank, hi_rank = (n - 1) // 2, n // 2  # the middle ranks (equal for an odd count)
    out = np.empty(c, np.float64)
    flat = img.reshape(-1, c)
    for ch in range(c):
        hist: np.ndarray
        if n < _HIST_EXACT_MAX_PX:
            hist = cv2.calcHist([img], [ch], None, [256], [0, 256]).ravel()
        else:
            hist = np.bincount(flat[:, ch], minlength=256)
        cum = np.cumsum(hist.astype(np.int64))
        # the value of rank r is the first bin whose cumulative count exceeds r
        lo = int(np.searchsorted(cum, lo_rank, side="right"))
        hi = int(np.searchsorted(cum, hi_rank, side="right"))
        out[ch] = (lo + hi) / 2.0
    return out


_Comparator = tuple[int, int, bool, bool]  # wires i < j, keep min on i, keep max on j


def _transposition_network(m: int) -> list[tuple[int, int]]:
    return [(i, i + 1) for p in range(m) for i in range(p % 2, m - 1, 2)]


def _batcher_network(m: int) -> list[tuple[int, int]]:
    """Batcher's odd-even merge sort on the next power of two, comparators touching the
    padding dropped (padding wires hold +inf above the real ones: those are no-ops)."""
    n = 1
    while n < m:
        n *= 2
    out = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p) and i + j + k < m:
                        out.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return out


@lru_cache(maxsize=32)
def _median_network(m: int) -> tuple[_Comparator, ...]:
    """A sorting network on m wires, pruned to what the middle rank(s) depend on: a
    comparator whose outputs nobody reads is dropped, one whose min (or max) alone is read
    computes only that. The smaller of two sorting networks after pruning."""
    best: tuple[_Comparator, ...] | None = None
    for net in (_transposition_network(m), _batcher_network(m)):
        needed = {(m - 1) // 2, m // 2}
        kept: list[_Comparator] = []
        for i, j in reversed(net):
            keep_min, keep_max = i in needed, j in needed
            if keep_min or keep_max:
                kept.append((i, j, keep_min, keep_max))
                needed |= {i, j}
        cost = sum(int(a) + int(b) for _, _, a, b in kept)
        if best is None or cost < sum(int(a) + int(b) for _, _, a, b in best):
            best = tuple(reversed(kept))
    assert best is not None
    return best


def _stack_median_u8(images: Sequence[np.ndarray]) -> np.ndarray:
    """``np.median(np.stack(images), axis=0).astype(np.uint8)`` for same-shape uint8
    images, by a pruned sorting network of elementwise min/max (about 40x faster than
    numpy's per-pixel partition for 3..9 images). For an even count np.median gives the
    float mean of the two middle values and astype truncates it: floor((a + b) / 2),
    computed here without overflow as (a >> 1) + (b >> 1) + (a & b & 1)."""
    m = len(images)
    if m == 0:
        raise ValueError("median of no images")
    wires = [np.array(x, np.uint8, copy=True) for x in images]  # the inputs stay intact
    spare = np.empty_like(wires[0])
    for i, j, keep_min, keep_max in _median_network(m):
        if keep_min and keep_max:
            np.minimum(wires[i], wires[j], out=spare)
            np.maximum(wires[i], wires[j], out=wires[j])
            wires[i], spare = spare, wires[i]
        elif keep_min:
            np.minimum(wires[i], wires[j], out=wires[i])
        else:
            np.maximum(wires[i], wires[j], out=wires[j])
    if m % 2:
        return wires[m // 2]
    a, b = wires[m // 2 - 1], wires[m // 2]
    return (a >> 1) + (b >> 1) + (a & b & 1)


def _apply_gain(img: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """``np.clip(img * gain, 0, 255).astype(np.uint8)`` for a uint8 (H, W, 3) image and a
    gain per channel, as one 256-entry table per channel (the same float64 product per
    value, so the same bytes) applied by cv2.LUT instead of a float image."""
    lut = np.clip(np.arange(256, dtype=np.float64)[:, None] * gain[None, :], 0, 255)
    return cv2.LUT(np.ascontiguousarray(img), lut.astype(np.uint8).reshape(1, 256, 3))


_Link = tuple[np.ndarray, np.ndarray]


def _max_shift_px(ha: np.ndarray, hb: np.ndarray, shape: tuple[int, ...]) -> float:
    """Largest distance between where two homographies send the image corners."""
    h, w = shape[:2]
    c = np.array([[[0, 0]], [[w, 0]], [[0, h]], [[w, h]]], np.float32)
    d = cv2.perspectiveTransform(c, ha) - cv2.perspectiveTransform(c, hb)
    return float(np.sqrt((d ** 2).sum(axis=-1)).max())


def _link_homographies(greys: list[np.ndarray], n_features: int,
                       max_parallax_px: float) -> list[_Link | None]:
    """Per pair of consecutive frames, two homographies mapping frame k+1's pixels onto
    frame k's, from ORB matches: the dominant plane (the table), then a second one fitted to
    the first's outliers (a wall behind it, whose parallax would otherwise look like
    motion; the first again when there is none); None where no reliable fit exists (a cut).
    """
    # RANSAC draws on OpenCV's global random state: a fixed seed makes a fit repeatable
    cv2.setRNGSeed(0)
    orb = cv2.ORB.create(n_features, fastThreshold=10)
    feats = [orb.detectAndCompute(g, None) for g in greys]  # type: ignore[call-overload]
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    out: list[_Link | None] = []
    for k in range(len(greys) - 1):
        (ka, da), (kb, db) = feats[k], feats[k + 1]
        hm: np.ndarray | None = None
        h2: np.ndarray | None = None
        if da is not None and db is not None and len(ka) >= 12 and len(kb) >= 12:
            m = bf.match(da, db)
            if len(m) >= 12:
                a = np.array([ka[x.queryIdx].pt for x in m], np.float32)
                b = np.array([kb[x.trainIdx].pt for x in m], np.float32)
                h, inl = cv2.findHomography(b, a, cv2.RANSAC, 2.0)
                if h is not None and inl is not None and int(inl.sum()) >= max(10, len(m) // 4):
                    hm = h
                    rest = ~inl.ravel().astype(bool)
                    if int(rest.sum()) >= 16:
                        g, inl2 = cv2.findHomography(b[rest], a[rest], cv2.RANSAC, 2.0)
                        if (g is not None and inl2 is not None and int(inl2.sum()) >= 10
                                and _max_shift_px(g, hm, greys[k].shape) <= max_parallax_px):
                            h2 = g  # close to the first: parallax, not a moving hand
        if hm is None:
            # featureless scenes (a plain table): accept identity when the frames agree
            d = cv2.absdiff(greys[k], greys[k + 1])
            if float(_channel_medians(d)[0]) < 4.0:
                hm = np.eye(3)
        out.append(None if hm is None else (hm, hm if h2 is None else h2))
    return out


def _moving_masks(smalls: list[np.ndarray], s: HandSettings) -> list[np.ndarray] | None:
    """Per sampled frame: pixels outside the band of the median of its aligned neighbours.

    Neighbours are warped onto the frame by chained homographies (a failed link, i.e. a cut
    or a blank frame, ends the chain), gain-matched per channel (light changes), and their
    per-pixel median is the static scene: a hand that comes and goes is not in it. The
    band (erode..dilate of the median) forgives a pixel or two of misalignment and parallax.
    """
    n = len(smalls)
    if n < 3:
        return None
    greys = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in smalls]
    links = _link_homographies(greys, s.orb_features, s.max_parallax_px)
    h, w = greys[0].shape
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * s.motion_band_px + 1,) * 2)
    out = []
    f_cache = [x.astype(np.int16) for x in smalls]
    frame_med = [_channel_medians(x) for x in smalls]  # each frame's, once (gain matching)
    for i in range(n):
        diff: np.ndarray | None = None
        # plane 0's gain-matched neighbours by (step, hop): plane 1 reuses those reached
        # through links without a second plane (same homography product, same warp)
        plane0: dict[tuple[int, int], np.ndarray] = {}
        for plane in (0, 1):
            if plane == 1 and all(lk is None or lk[0] is lk[1] for lk in links):
                break
            stack = [smalls[i]]
            reused = 0
            for step in (-1, 1):
                hm = np.eye(3)
                j = i
                same = True  # every link so far has one plane: the warp is plane 0's
                for hop in range(s.motion_neighbours):
                    link = links[j - 1] if step < 0 and j > 0 else (
                        links[j] if step > 0 and j < n - 1 else None)
                    if link is None:
                        break
                    same = same and link[0] is link[1]
                    # link k maps k+1 onto k: going back we need its inverse
                    hm = hm @ (np.linalg.inv(link[plane]) if step < 0 else link[plane])
                    j += step
                    if plane == 1 and same:
                        stack.append(plane0[(step, hop)])
                        reused += 1
                        continue
                    warped = cv2.warpPerspective(smalls[j], hm, (w, h),
                                                 borderMode=cv2.BORDER_REPLICATE)
                    gain = (frame_med[i] + 1.0) / (_channel_medians(warped) + 1.0)
                    stack.append(_apply_gain(warped, gain))
                    if plane == 0:
                        plane0[(step, hop)] = stack[-1]
            if len(stack) < 3:
                break
            if plane == 1 and reused == len(stack) - 1:
                break  # the same stack as plane 0's: the same d, min(d, d) = d
            med = _stack_median_u8(stack)
            over = f_cache[i] - cv2.dilate(med, k).astype(np.int16)
            under = cv2.erode(med, k).astype(np.int16) - f_cache[i]
            d = np.maximum(over, under).max(axis=2)
            diff = d if diff is None else np.minimum(diff, d)  # either plane explains it
        if diff is None:
            out.append(np.zeros((h, w), bool))
            continue
        moved = (diff > s.motion_threshold).astype(np.uint8)
        out.append(cv2.morphologyEx(moved, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0)
    return out


class HandSegmenter:
    """Fit once per video (``fit``), then ``segment`` each frame; ``update`` adapts online."""

    def __init__(self, settings: HandSettings | None = None) -> None:
        self.s = settings or HandSettings()
        self.skin_counts = np.zeros(N_BINS, np.float64)
        self.object_counts = np.zeros(N_BINS, np.float64)
        self.background_counts = np.zeros(N_BINS, np.float64)
        self._lut: np.ndarray | None = None  # P(skin | bin) against the background, float32
        self._lut_inside: np.ndarray | None = None  # ... against the object and background
        self._other_lut: np.ndarray | None = None  # bin unexplained by S, O and B
        self._weak_lut: np.ndarray | None = None
        self._prior_lut = self._make_prior_lut()
        self._seed_lut = self._make_seed_lut()
        # the motion masks of ``fit`` (a function of the sampled frames alone): None computes
        # them in ``fit``; a caller that computed them ahead (pipeline.hands) puts its lookup
        # here, which must return what ``motion_masks`` would
        self.motion: Callable[[list[np.ndarray]], list[np.ndarray] | None] | None = None

    # -- colour handling -----------------------------------------------------------------
    def _make_prior_lut(self) -> np.ndarray:
        s = self.s
        yc, crc, cbc = _bin_centres()
        ok = ((crc >= s.prior_cr[0]) & (crc <= s.prior_cr[1]) & (cbc >= s.prior_cb[0])
              & (cbc <= s.prior_cb[1]) & (yc >= s.prior_y_min)
              & (crc - cbc >= s.prior_cr_minus_cb_min))
        return ok.ravel()

    def _make_seed_lut(self) -> np.ndarray:
        """Colours a MOVING pixel may have to seed skin: reddish, any brightness but black."""
        s = self.s
        yc, crc, cbc = _bin_centres()
        ok = ((crc >= s.seed_cr_min) & (crc - cbc >= s.seed_cr_minus_cb_min)
              & (yc >= s.seed_y_min))
        return ok.ravel()

    def _small(self, frame_rgb: np.ndarray) -> np.ndarray:
        h, w = frame_rgb.shape[:2]
        scale = min(1.0, self.s.work_width / float(w))
        small = frame_rgb if scale == 1.0 else cv2.resize(
            frame_rgb, (max(1, round(w * scale)), max(1, round(h * scale))),
            interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(small)

    def _prepare(self, frame_rgb: np.ndarray) -> tuple[np.ndarray, float]:
        small = self._small(frame_rgb)
        scale = small.shape[1] / float(frame_rgb.shape[1])
        return _bin_index(cv2.cvtColor(small, cv2.COLOR_RGB2YCrCb)), scale

    @staticmethod
    def _resize_mask(mask: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray | None:
        if mask is None:
            return None
        m = np.asarray(mask, bool)
        if m.shape == shape:
            return m
        return cv2.resize(m.astype(np.uint8), (shape[1], shape[0]),
                          interpolation=cv2.INTER_NEAREST).astype(bool)

    def _blobs(self, mask: np.ndarray, min_area: int) -> np.ndarray:
        m: np.ndarray = mask.astype(np.uint8)
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
        r = self.s.close_radius_px
        # a wide closing bridges bands of an arm whose shade a skin-toned table shares
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, cv2.getStructuringElement(
            cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        labels = np.asarray(labels, np.int32)  # int32 already (no copy); typed for mypy
        if n <= 1:
            return np.zeros(mask.shape, bool)
        keep = np.zeros(n, bool)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
        return keep[labels]

    def _refine(self, idx: np.ndarray, hand: np.ndarray) -> np.ndarray:
        """GrabCut-style, without the graph: this frame's own colours of its confident hand
        pixels against a ring of background around them; pixels next to the hand that are
        likelier under the frame's hand colours join it (the shaded band of an arm whose
        shade the table shares under the video-wide model)."""
        s = self.s
        coarse = (((idx >> 13) << 10) | (((idx >> 7) & 31) << 5) | ((idx >> 1) & 31))
        # square kernels: separable in OpenCV, several times faster than discs this size
        k_in = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * s.refine_reach_px + 1,) * 2)
        k_out = cv2.getStructuringElement(cv2.MORPH_RECT, (4 * s.refine_reach_px + 1,) * 2)
        n = 8 * 32 * 32
        for _ in range(s.refine_rounds):
            h8 = hand.astype(np.uint8)
            region = cv2.dilate(h8, k_in).astype(bool)
            ring = cv2.dilate(h8, k_out).astype(bool) & ~region
            if not ring.any():
                break
            ph = np.bincount(coarse[hand], minlength=n) + 0.5
            pb = np.bincount(coarse[ring], minlength=n) + 0.5
            ratio = (ph / ph.sum()) / (pb / pb.sum())
            cand = region & (ratio[coarse] > s.refine_ratio)
            grown = (cand | hand).astype(np.uint8)
            m, labels = cv2.connectedComponents(grown, connectivity=8)
            seeded = np.zeros(m, bool)
            seeded |= np.bincount(labels[hand], minlength=m) > 0  # faster than np.unique
            seeded[0] = False
            hand = seeded[labels]
        return hand

    # -- model fitting -------------------------------------------------------------------
    def fit_picks(self, n_frames: int) -> list[int]:
        """Which of ``n_frames`` frames given to ``fit`` it samples."""
        pick = np.linspace(0, n_frames - 1, min(n_frames, self.s.max_fit_frames))
        return [int(i) for i in np.unique(pick.round().astype(int))]

    def fit_smalls(self, frames_rgb: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The sampled frames at work resolution, as ``fit`` uses them."""
        return [self._small(frames_rgb[i]) for i in self.fit_picks(len(frames_rgb))]

    def motion_masks(self, smalls: list[np.ndarray]) -> list[np.ndarray] | None:
        """The moving pixels of ``fit_smalls``' frames (None: too few frames)."""
        return _moving_masks(smalls, self.s)

    def fit(self, frames_rgb: Sequence[np.ndarray],
            object_masks: Sequence[np.ndarray | None] | None = None,
            background_masks: Sequence[np.ndarray | None] | None = None) -> None:
        """Fit S, O and B on (a sample of) a video's frames."""
        if len(frames_rgb) == 0:
            raise ValueError("no frames to fit the hand model on")
        samples = []
        smalls = self.fit_smalls(frames_rgb)
        for i, small in zip(self.fit_picks(len(frames_rgb)), smalls, strict=True):
            idx = _bin_index(cv2.cvtColor(small, cv2.COLOR_RGB2YCrCb))
            om = self._resize_mask(object_masks[i] if object_masks else None, idx.shape)
            bm = self._resize_mask(background_masks[i] if background_masks else None, idx.shape)
            samples.append((idx, om, bm))
        moving = None
        if self.s.use_motion:
            moving = (self.motion or self.motion_masks)(smalls)
        near: list[np.ndarray | None] = [None] * len(samples)
        skin = []
        if moving is not None:
            # Round 0 from motion: skin seeds are moving pixels of a (wide) skin colour in
            # large blobs; B and O are what does not move. A skin-coloured table never
            # moves, so it never seeds S, however often a hand is in view.
            for (idx, _, _), mv in zip(samples, moving, strict=True):
                min_area = max(4, int(self.s.min_blob_share * idx.size))
                skin.append(self._blobs(mv & self._seed_lut[idx], min_area))
            n_px = sum(idx.size for idx, _, _ in samples)
            if sum(int(sk.sum()) for sk in skin) < self.s.min_motion_seed_share * n_px:
                moving = None  # a hand that never moves (or no hand): colour alone
        if moving is not None:
            ring = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))
            near = [cv2.dilate(mv.astype(np.uint8), ring).astype(bool) for mv in moving]
            moved_b = np.zeros(N_BINS)
            moved_o = np.zeros(N_BINS)
        else:
            # Without motion: S = the prior's pixels in large blobs, minus the colours that
            # are PERSISTENT (a table fills every frame in about the same share, a hand
            # comes and goes): their share present in 80 % of the frames is moved to B.
            skin = []
            for idx, _, _ in samples:
                min_area = max(4, int(self.s.min_blob_share * idx.size))
                skin.append(self._blobs(self._prior_lut[idx], min_area))
            moved_b = self._persistent([idx[bm] if bm is not None else idx.ravel()
                                        for idx, _, bm in samples])
            moved_o = self._persistent([idx[om] for idx, om, _ in samples if om is not None]) \
                if object_masks else np.zeros(N_BINS)
        first = True
        for _ in range(max(1, self.s.em_rounds)):
            s_c: np.ndarray = np.zeros(N_BINS)
            o_c: np.ndarray = np.zeros(N_BINS)
            b_c: np.ndarray = np.zeros(N_BINS)
            for (idx, om, bm), sk, nr in zip(samples, skin, near, strict=True):
                s_c += np.bincount(idx[sk], minlength=N_BINS)
                keep = ~sk if nr is None else ~(sk | nr)  # moving non-skin: a tool, unknown
                if om is not None:
                    o_c += np.bincount(idx[om & keep], minlength=N_BINS)
                if bm is not None:
                    b_c += np.bincount(idx[bm & keep], minlength=N_BINS)
                if om is None and bm is None:
                    b_c += np.bincount(idx[keep], minlength=N_BINS)
            if first:
                s_c = np.maximum(s_c - moved_b - moved_o, 0.0)
                b_c = b_c + moved_b
                o_c = o_c + moved_o
            self.skin_counts, self.object_counts, self.background_counts = s_c, o_c, b_c
            self._rebuild()
            assert self._lut is not None and self._lut_inside is not None
            skin = []
            for (idx, om, _), nr in zip(samples, near, strict=True):
                min_area = max(4, int(self.s.min_blob_share * idx.size))
                prob = self._lut[idx] if om is None else np.where(
                    om, self._lut_inside[idx], self._lut[idx])
                cand = prob > self.s.fit_threshold
                skin.append(self._blobs(cand if nr is None else cand & nr, min_area))
            first = False

    def _persistent(self, regions: list[np.ndarray]) -> np.ndarray:
        """Counts per prior bin present in (1 - quantile) of the frames in a stable share.

        Judged per run of consecutive sampled frames (``persistent_chunks``), so a table
        whose colours shift at a lighting change or a camera cut is persistent on each side
        of it.
        """
        out = np.zeros(N_BINS)
        if not regions:
            return out
        for chunk in np.array_split(np.arange(len(regions)), max(1, self.s.persistent_chunks)):
            if len(chunk) == 0:
                continue
            sizes = np.array([max(regions[i].size, 1) for i in chunk], np.float64)
            shares = np.stack([np.bincount(regions[i], minlength=N_BINS) / n
                               for i, n in zip(chunk, sizes, strict=True)])
            q, med = np.quantile(shares, [self.s.persistent_quantile, 0.5], axis=0)
            # only colours whose share hardly changes: a table's; an arm that is always in
            # view still changes its share as it moves, and must stay skin
            stable = q >= self.s.persistent_stability * np.maximum(med, 1e-12)
            out += q * (self._prior_lut & stable) * float(sizes.sum())
        return out

    def _rebuild(self) -> None:
        """P(skin | colour) against the object (inside the footprint) and the background
        (outside it), and the "explained by nothing" table for tools."""
        s = self.s
        p_s = _density(self.skin_counts + 50.0 * self._prior_lut / max(self._prior_lut.sum(), 1))
        p_b = _density(self.background_counts)
        has_o = self.object_counts.sum() > 0
        p_o = _density(self.object_counts) if has_o else p_b
        luts = []
        for p_other in (p_b, 0.5 * (p_o + p_b)):
            num = s.skin_prior * p_s
            lut = num / (num + (1.0 - s.skin_prior) * p_other)
            lut[~self._prior_lut] *= 0.5  # outside the prior box skin must be very likely
            lut[~self._seed_lut] = 0.0  # not even reddish (a blue screwdriver): never skin
            luts.append(lut.astype(np.float32))
        self._lut, self._lut_inside = luts
        # weak skin: in the prior box and rare in both the background and the object; it
        # extends strong skin by hysteresis (the shadowed side of an arm)
        rel = np.maximum(p_b, p_o) * N_BINS
        self._weak_lut = self._prior_lut & (rel < s.weak_max_density)
        uniform = 1.0 / N_BINS
        best = np.maximum(np.maximum(p_s, p_o), p_b)
        self._other_lut = best < s.tool_max_likelihood * uniform

    def update(self, frame_rgb: np.ndarray, masks: HandMasks, rate: float = 0.05) -> None:
        """Blend one segmented frame into the skin and background histograms (online)."""
        idx, _ = self._prepare(frame_rgb)
        hand = self._resize_mask(masks.hand, idx.shape)
        assert hand is not None
        total = max(self.skin_counts.sum(), 1.0)
        add = np.bincount(idx[hand], minlength=N_BINS).astype(np.float64)
        if add.sum() > 0:
            self.skin_counts = (1 - rate) * self.skin_counts + rate * add * total / add.sum()
        total_b = max(self.background_counts.sum(), 1.0)
        add_b = np.bincount(idx[~hand], minlength=N_BINS).astype(np.float64)
        self.background_counts = ((1 - rate) * self.background_counts
                                  + rate * add_b * total_b / max(add_b.sum(), 1.0))
        self._rebuild()

    # -- per frame -----------------------------------------------------------------------
    def segment(self, frame_rgb: np.ndarray, object_mask: np.ndarray | None = None
                ) -> HandMasks:
        """Hand and tool masks of one RGB frame (fit first, else the prior alone is used).

        ``object_mask``: the object's projected footprint when known (e.g. from the tracker);
        inside it skin competes with the object's colours, outside with the background's.
        """
        if frame_rgb.ndim != 3 or frame_rgb.shape[2] != 3 or frame_rgb.dtype != np.uint8:
            raise ValueError("expected an (H, W, 3) uint8 RGB frame")
        h, w = frame_rgb.shape[:2]
        idx, _ = self._prepare(frame_rgb)
        if self._lut is None or self._lut_inside is None:
            prob = self._prior_lut.astype(np.float32)[idx]
        else:
            prob = self._lut[idx]
            inside = self._resize_mask(object_mask, idx.shape)
            if inside is not None and self.object_counts.sum() > 0:
                prob = np.where(inside, self._lut_inside[idx], prob)
        min_area = max(4, int(self.s.min_blob_share * idx.size))
        hand_small = self._blobs(prob > self.s.skin_threshold, min_area)
        if self._weak_lut is not None and hand_small.any():
            grown = (self._weak_lut[idx] | hand_small).astype(np.uint8)
            n, labels = cv2.connectedComponents(grown, connectivity=8)
            seeded = np.zeros(n, bool)
            seeded |= np.bincount(labels[hand_small], minlength=n) > 0
            seeded[0] = False
            hand_small = seeded[labels]
        if self.s.refine_rounds > 0 and hand_small.any():
            # only the hand's neighbourhood can change: refine in its bounding box
            ys, xs = np.nonzero(hand_small.any(axis=1))[0], np.nonzero(hand_small.any(axis=0))[0]
            m = 2 * self.s.refine_reach_px * self.s.refine_rounds + 2
            y0, y1 = max(0, ys[0] - m), min(idx.shape[0], ys[-1] + m + 1)
            x0, x1 = max(0, xs[0] - m), min(idx.shape[1], xs[-1] + m + 1)
            hand_small = hand_small.copy()
            hand_small[y0:y1, x0:x1] = self._refine(idx[y0:y1, x0:x1],
                                                    hand_small[y0:y1, x0:x1])
        tool_small = np.zeros_like(hand_small)
        if self._other_lut is not None and hand_small.any():
            other = self._other_lut[idx] & ~hand_small
            near = cv2.dilate(hand_small.astype(np.uint8), cv2.getStructuringElement(
                cv2.MORPH_ELLIPSE, (2 * self.s.tool_reach_px + 1,) * 2)).astype(bool)
            n, labels, stats, _ = cv2.connectedComponentsWithStats(
                np.asarray(other, np.uint8), connectivity=8)
            labels = np.asarray(labels, np.int32)  # int32 already (no copy); typed for mypy
            if n > 1:
                touching = np.zeros(n, bool)
                touching |= np.bincount(labels[near & other], minlength=n) > 0
                touching[0] = False
                touching &= stats[:, cv2.CC_STAT_AREA] >= max(4, min_area // 8)
                tool_small = touching[labels]
        return HandMasks(hand=_upsample(hand_small, h, w), tool=_upsample(tool_small, h, w),
                         skin_prob=prob)


def _upsample(mask: np.ndarray, h: int, w: int) -> np.ndarray:
    if mask.shape == (h, w):
        return mask
    up = cv2.resize(mask.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    return np.asarray(up > 0.5)
