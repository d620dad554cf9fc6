"""Region-based 6-DoF tracking of rigid models (the SRT3D / ICG approach, vectorised numpy).

Per Newton iteration, for each hypothesis model:

1. sample points on the outer contour of the model projected at the current pose
   (:func:`extractor.vision.silhouette.sample_contour`); each gives a correspondence line
   through the point along the contour's outward normal;
2. read the pixels along every line (one gather for all lines), turn their colours into
   foreground log-odds with the foreground / background colour histograms, and sum them per
   segment of ``scale`` pixels (coarse-to-fine: long segments first, then single pixels);
   a line reads only as far as the silhouette runs on unbroken on both sides of its point
   (its continuous distance), and sits out the scales it is too short for: a line across a
   thin wing or a narrow gap would read the far side's colours and pull the contour there;
3. on each line, the posterior over the contour's position ``d`` is the product over segments
   of the smoothed-step mixture ``h_f(r - d) P_f + (1 - h_f(r - d)) P_b`` with
   ``h_f(x) = 1/2 - alpha tanh(x / (2 slope))``; its mean and variance give a Gaussian residual;
4. a Newton step on the 6-DoF twist (rotation about the object's centre, translation in units
   of its diameter) with Tikhonov regularisation ``diag(lambda_r, lambda_t)`` that pulls
   towards the previous pose, solved in closed form.

Pixels flagged in an exclusion mask (hands, tools) count as uninformative (log-odds 0).
Confidence per frame is the separation of the colour models across the final contour,
``mean P_f inside + mean P_b outside - 1`` over non-excluded pixels within a few pixels of
the contour, clipped to [0, 1] (0: no evidence, 1: perfect separation).

Contour samples come from a fresh silhouette at every step for small meshes, or, above
``views_above_faces`` faces, from :class:`ContourViews` (contour points cached per model and
viewing direction, built the first time a direction is seen: SRT3D's sparse viewpoints).
Everything derived from a model is cached on the RigidModel object or keyed by it, so pass the
same hypothesis objects frame after frame.

Colour frames are BGR uint8 at the working resolution of the intrinsics the tracker holds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from extractor.vision.camera import Intrinsics
from extractor.vision.silhouette import (
    CONTINUOUS_CAP_PX,
    ContourSamples,
    MaskRenderer,
    RigidModel,
    fibonacci_sphere,
    render_mask,
    sample_contour,
    transform,
)

_EPS = 1e-6


@dataclass(frozen=True)
class TrackerSettings:
    n_lines: int = 200
    scales_px: tuple[int, ...] = (7, 4, 2, 1, 1)  # one Newton step per entry
    # the other hypotheses of a frame (the assembly without one part, ...) differ from the
    # first only where that part was: a shorter schedule from the same previous pose
    secondary_scales_px: tuple[int, ...] = (5, 2, 1)
    segments_per_side: int = 8
    function_amplitude: float = 0.43  # alpha of the smoothed step
    function_slope: float = 0.5  # in segments
    min_variance_segments: float = 0.25
    tikhonov_rotation: float = 10000.0  # per rad^2, in the same px^2 / variance units as H
    tikhonov_translation: float = 2.0e3  # per (diameter)^2
    # a line takes part in a Newton step at a scale only where the silhouette runs on
    # unbroken for this many of its segments on both sides of the contour (thin parts and
    # narrow gaps are left to the finer scales); 0: every line (SRT3D / ICG use 3)
    min_continuous_segments: float = 3.0
    hist_bits: int = 4  # bins per channel = 2**bits
    learning_rate: float = 0.2
    update_confidence: float = 0.5  # histograms learn only from frames this confident
    confidence_band_px: int = 6
    # "direct": contour sampled from a fresh silhouette at every step (exact, costs one mask
    # render: fine for a few thousand faces); "views": SRT3D-style contour templates cached
    # per model and viewing direction (``view_bins`` directions), computed lazily the first
    # time a direction is seen; "auto": views above ``views_above_faces`` faces
    contour_source: str = "auto"
    view_bins: int = 1000
    views_above_faces: int = 3000


@dataclass(frozen=True)
class TrackResult:
    pose: np.ndarray  # T_cam_model 4x4, model units
    confidence: float
    n_lines: int


def colour_bins(pixels_bgr: np.ndarray, bits: int) -> np.ndarray:
    """(..., 3) uint8 -> (...) uint16 joint colour bin index (bits <= 5)."""
    q = pixels_bgr >> (8 - bits)  # stays uint8: 3x cheaper than widening first
    return ((q[..., 0].astype(np.uint16) << (2 * bits)) | (q[..., 1].astype(np.uint16) << bits)
            | q[..., 2])


@dataclass
class ColourHistograms:
    """Normalised foreground / background colour histograms (joint BGR bins)."""

    bits: int = 4
    fg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bg: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        n = 1 << (3 * self.bits)
        if self.fg.size != n:
            self.fg = np.full(n, 1.0 / n)
        if self.bg.size != n:
            self.bg = np.full(n, 1.0 / n)
        self._refresh()

    def _refresh(self) -> None:
        f, b = self.fg + _EPS, self.bg + _EPS
        self.log_odds = np.log(f / b).astype(np.float32)
        self.p_fg = (f / (f + b)).astype(np.float32)
        # the tables the tracker reads along its lines: one more entry for the code of a
        # sample that says nothing (off the frame or excluded), log-odds 0; float64 values
        # of the float32 tables, so the sums along the lines are the same
        self.log_odds_lines = np.append(self.log_odds.astype(np.float64), 0.0)
        self.p_fg_lines = np.append(self.p_fg, np.float32(0.5))

    @staticmethod
    def _hist(bins: np.ndarray, n: int) -> np.ndarray:
        h = np.bincount(bins, minlength=n).astype(np.float64)
        return h / max(h.sum(), 1.0)

    def update(self, fg_bins: np.ndarray, bg_bins: np.ndarray, rate: float = 1.0) -> None:
        n = self.fg.size
        if fg_bins.size >= 20:
            self.fg = (1 - rate) * self.fg + rate * self._hist(fg_bins, n)
        if bg_bins.size >= 20:
            self.bg = (1 - rate) * self.bg + rate * self._hist(bg_bins, n)
        self._refresh()

    @classmethod
    def from_mask(cls, frame_bgr: np.ndarray, mask: np.ndarray, band_px: int = 30,
                  exclusion: np.ndarray | None = None, bits: int = 4) -> ColourHistograms:
        """Foreground from the mask, background from a band of ``band_px`` around it."""
        m = mask > 0
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band_px + 1,) * 2)
        around = cv2.dilate(m.astype(np.uint8), kernel) > 0
        inner = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        ok = np.ones_like(m) if exclusion is None else ~(exclusion > 0)
        bins = colour_bins(frame_bgr, bits)
        h = cls(bits)
        h.update(bins[inner & ok], bins[around & ~m & ok], 1.0)
        return h


def _segment_sums(a: np.ndarray) -> np.ndarray:
    """``a.sum(2)`` of an (N, S, k) array: numpy adds a short (k < 8) strided axis one
    element after the other, which k - 1 whole-array additions do with the same roundings
    at a fraction of the cost (tests check the bits against ``sum``); longer axes go to
    numpy's pairwise sum."""
    k = a.shape[2]
    if k >= 8 or k == 0:
        return a.sum(2)
    out = a[:, :, 0].copy()
    for j in range(1, k):
        out += a[:, :, j]
    return out


def _rodrigues(w: np.ndarray) -> np.ndarray:
    R, _ = cv2.Rodrigues(w.reshape(3, 1).astype(np.float64))
    return R


class ContourViews:
    """Contour points of one model per viewing direction, cached (SRT3D's sparse viewpoints).

    A direction bin holds model-frame contour points and their outward normals lifted to 3D
    (in the image plane of that view). At run time the bin nearest to the current viewing
    direction is projected with the current pose: no rendering once the bin exists.
    """

    def __init__(self, model: RigidModel, k: Intrinsics, n_bins: int, n_points: int,
                 renderer: MaskRenderer) -> None:
        self.model, self.k, self.n_points, self.renderer = model, k, n_points, renderer
        self.directions = fibonacci_sphere(n_bins)
        # per bin: model-frame points, 3D normals, continuous distances (model units)
        self.bins: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _build(self, b: int, distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self.directions[b]
        centre = self.model.centre
        z = -d
        up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.array([0.0, 0.0, distance]) - R @ centre
        # a virtual camera with the working focal length, just large enough for the object
        f = self.k.fx
        half = min(1024.0, f * 0.5 * self.model.diameter / max(distance - self.model.diameter
                                                                 * 0.5, 1e-9) + 8)
        size = int(2 * half) + 1
        vk = Intrinsics(f, f, half, half, size, size)
        cs = sample_contour(self.model, T, vk, self.n_points, self.renderer)
        n3 = np.concatenate([cs.normals_px, np.zeros((len(cs.normals_px), 1))], 1) @ R
        # the continuous distances in model units at the point's depth in the view, so that
        # they scale with the distance at run time (a capped run stays capped: inf)
        assert cs.continuous_px is not None
        z = transform(T, cs.points_model)[:, 2]
        run = np.where(cs.continuous_px >= CONTINUOUS_CAP_PX, np.inf, cs.continuous_px)
        self.bins[b] = (cs.points_model, n3, run * z / f)
        return self.bins[b]

    def samples(self, pose: np.ndarray) -> ContourSamples:
        R, t = pose[:3, :3], pose[:3, 3]
        cam = -R.T @ t - self.model.centre
        dist = float(np.linalg.norm(cam))
        b = int(np.argmax(self.directions @ (cam / max(dist, 1e-12))))
        pts, n3, run_m = self.bins.get(b) or self._build(b, dist)
        Xc = transform(pose, pts)
        uv = np.stack([self.k.fx * Xc[:, 0] / Xc[:, 2] + self.k.cx,
                       self.k.fy * Xc[:, 1] / Xc[:, 2] + self.k.cy], 1)
        nc = (n3 @ R.T)[:, :2]
        nc /= np.maximum(np.linalg.norm(nc, axis=1, keepdims=True), 1e-12)
        ok = (Xc[:, 2] > 1e-9) & (uv[:, 0] >= 0) & (uv[:, 0] < self.k.width) & \
            (uv[:, 1] >= 0) & (uv[:, 1] < self.k.height)
        run_px = np.minimum(run_m[ok] * self.k.fx / np.maximum(Xc[ok, 2], 1e-9),
                            float(CONTINUOUS_CAP_PX))
        return ContourSamples(pts[ok], uv[ok], nc[ok], np.zeros((0, 0), np.uint8), run_px)


class RegionTracker:
    """Tracks one or several rigid hypotheses with shared colour histograms."""

    def __init__(self, intrinsics: Intrinsics, settings: TrackerSettings | None = None,
                 renderer: MaskRenderer = render_mask) -> None:
        self.k = intrinsics
        self.settings = settings or TrackerSettings()
        self.renderer = renderer
        self.histograms = ColourHistograms(self.settings.hist_bits)
        self._bins: np.ndarray | None = None
        self._bins_key: tuple[object, ...] | None = None
        self._bins_frame: np.ndarray | None = None
        self._codes: np.ndarray | None = None
        self._codes_key: tuple[object, ...] | None = None
        self._codes_refs: tuple[np.ndarray, np.ndarray | None] | None = None
        self._step_tables: dict[tuple[float, ...], tuple[np.ndarray, ...]] = {}
        self._last_samples: ContourSamples | None = None
        self._views: dict[int, tuple[RigidModel, ContourViews]] = {}

    def contour(self, model: RigidModel, pose: np.ndarray) -> ContourSamples:
        """Contour samples of ``model`` at ``pose`` by the configured source (see settings)."""
        s = self.settings
        use_views = s.contour_source == "views" or (
            s.contour_source == "auto" and len(model.faces) > s.views_above_faces)
        if not use_views:
            return sample_contour(model, pose, self.k, s.n_lines, self.renderer)
        hit = self._views.get(id(model))
        if hit is None or hit[0] is not model:
            hit = (model, ContourViews(model, self.k, s.view_bins, s.n_lines, self.renderer))
            self._views[id(model)] = hit
        return hit[1].samples(pose)

    # -- colour model -----------------------------------------------------------------
    def init_histograms(self, frame_bgr: np.ndarray, mask: np.ndarray,
                        exclusion: np.ndarray | None = None) -> None:
        self.histograms = ColourHistograms.from_mask(frame_bgr, mask, exclusion=exclusion,
                                                     bits=self.settings.hist_bits)

    def _frame_bins(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Flat colour-bin image of a frame, computed once per frame (about 1 ms at 640x360)
        and reused by every Newton step and hypothesis of that frame."""
        key = (id(frame_bgr), frame_bgr.shape, self.histograms.bits)
        if self._bins_key != key or self._bins is None:
            self._bins = colour_bins(frame_bgr, self.histograms.bits).ravel()
            self._bins_key = key
            self._bins_frame = frame_bgr  # keeps id() unique while cached
        return self._bins

    def _frame_codes(self, frame_bgr: np.ndarray, exclusion: np.ndarray | None
                     ) -> np.ndarray:
        """Flat colour-bin image of a frame with a one-pixel border, bins of excluded pixels
        and of the border replaced by the code ``n_bins`` (says nothing), computed once per
        frame and exclusion mask and reused by every Newton step and hypothesis."""
        key = (id(frame_bgr), frame_bgr.shape, self.histograms.bits, id(exclusion))
        if self._codes_key != key or self._codes is None:
            h, w = frame_bgr.shape[:2]
            none = 1 << (3 * self.histograms.bits)
            codes = np.full((h + 2, w + 2), none, np.uint16)
            codes[1:-1, 1:-1] = self._frame_bins(frame_bgr).reshape(h, w)
            if exclusion is not None:
                if exclusion.shape[:2] != (h, w):
                    raise ValueError(f"exclusion mask is {exclusion.shape[:2]}, frame {(h, w)}")
                np.copyto(codes[1:-1, 1:-1], np.uint16(none),
                          where=np.asarray(exclusion).reshape(h, w) > 0)
            self._codes = codes.ravel()
            self._codes_key = key
            self._codes_refs = (frame_bgr, exclusion)  # keeps the ids unique while cached
        return self._codes

    def _line_codes(self, frame_bgr: np.ndarray, exclusion: np.ndarray | None,
                    cs: ContourSamples, offsets_px: np.ndarray) -> np.ndarray:
        """Colour bin of the pixel at each offset along every line (N, M); ``n_bins`` where
        the sample says nothing (off the frame, or excluded): index the histograms'
        ``*_lines`` tables with these."""
        h, w = frame_bgr.shape[:2]
        codes = self._frame_codes(frame_bgr, exclusion)
        # +0.5 then flooring picks the nearest pixel; off the frame lands on the border
        xf = cs.centres_px[:, 0:1] + 0.5 + offsets_px[None, :] * cs.normals_px[:, 0:1]
        yf = cs.centres_px[:, 1:2] + 0.5 + offsets_px[None, :] * cs.normals_px[:, 1:2]
        x = np.clip(np.floor(xf, out=xf), -1, w, out=xf).astype(np.int32)
        y = np.clip(np.floor(yf, out=yf), -1, h, out=yf).astype(np.int32)
        y += 1
        y *= w + 2
        y += x
        y += 1
        return np.take(codes, y)

    def _gather(self, frame_bgr: np.ndarray, exclusion: np.ndarray | None, cs: ContourSamples,
                offsets_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Colour bins and validity of the pixels along every line at the offsets (N, M):
        valid where in the frame and not excluded (invalid ones have the code ``n_bins``)."""
        bins = self._line_codes(frame_bgr, exclusion, cs, offsets_px)
        return bins, bins != (1 << (3 * self.histograms.bits))

    def update_histograms(self, frame_bgr: np.ndarray, model: RigidModel, pose: np.ndarray,
                          exclusion: np.ndarray | None = None, rate: float | None = None,
                          cs: ContourSamples | None = None) -> None:
        """Learn colours along correspondence lines at a (confident) pose, as SRT3D does."""
        s = self.settings
        if cs is None:
            cs = self.contour(model, pose)
        if len(cs.points_model) < 10:
            return
        band = 2 * s.segments_per_side
        off = np.arange(-band, band + 1, dtype=np.float64)
        bins, valid = self._gather(frame_bgr, exclusion, cs, off)
        inside = (off < -1)[None, :] & valid
        outside = (off > 1)[None, :] & valid
        self.histograms.update(bins[inside], bins[outside],
                               s.learning_rate if rate is None else rate)

    # -- tracking ---------------------------------------------------------------------
    def confidence(self, frame_bgr: np.ndarray, model: RigidModel, pose: np.ndarray,
                   exclusion: np.ndarray | None = None, cs: ContourSamples | None = None
                   ) -> float:
        s = self.settings
        if cs is None:
            cs = self.contour(model, pose)
        if len(cs.points_model) < 10:
            return 0.0
        b = s.confidence_band_px
        off = np.concatenate([-np.arange(1, b + 1), np.arange(1, b + 1)]).astype(np.float64)
        bins, valid = self._gather(frame_bgr, exclusion, cs, off)
        pf = np.take(self.histograms.p_fg_lines, bins)
        inside = (off < 0)[None, :] & valid
        outside = (off > 0)[None, :] & valid
        if inside.sum() < 10 or outside.sum() < 10:
            return 0.0
        sep = pf[inside].mean() + (1.0 - pf[outside]).mean() - 1.0
        return float(np.clip(sep, 0.0, 1.0))

    def _tables(self, scale: int) -> tuple[np.ndarray, ...]:
        """Per settings and scale, what every Newton step uses: the contour positions d (in
        segments), the smoothed step h_f(r - d) per position and segment and 1 - h_f, the
        pixel offsets along a line, the Tikhonov matrix."""
        s = self.settings
        key = (s.segments_per_side, s.function_slope, s.function_amplitude, scale,
               s.tikhonov_rotation, s.tikhonov_translation)
        hit = self._step_tables.get(key)
        if hit is None:
            L = s.segments_per_side
            r = np.arange(-L, L) + 0.5  # segment centres, in segments
            D = L - 2
            d = np.arange(-D, D + 1, dtype=np.float64)
            x = (r[None, :] - d[:, None]) / (2 * s.function_slope)
            hf = 0.5 - s.function_amplitude * np.tanh(x)
            # pixel offsets, grouped by segment: segment j covers [j*scale, (j+1)*scale)
            off = (np.arange(-L * scale, L * scale) + 0.5).astype(np.float64)
            reg = np.diag([s.tikhonov_rotation] * 3 + [s.tikhonov_translation] * 3)
            hit = (d, hf, 1 - hf, off, reg)
            self._step_tables[key] = hit
        return hit

    def _newton_step(self, frame_bgr: np.ndarray, model: RigidModel, pose: np.ndarray,
                     scale: int, exclusion: np.ndarray | None) -> tuple[np.ndarray, int]:
        s = self.settings
        cs = self.contour(model, pose)
        n = len(cs.points_model)
        if n < 6:
            return pose, n
        run = cs.continuous_px if s.min_continuous_segments > 0 else None
        if run is not None:
            long = run >= min(s.min_continuous_segments * scale, float(CONTINUOUS_CAP_PX))
            if int(long.sum()) < 6:
                return pose, n
            if not long.all():
                run = run[long]
                cs = ContourSamples(cs.points_model[long], cs.centres_px[long],
                                    cs.normals_px[long], cs.mask, run)
                n = len(cs.points_model)
        L = s.segments_per_side
        d, hf, one_minus_hf, off, reg = self._tables(scale)
        bins = self._line_codes(frame_bgr, exclusion, cs, off)
        lo = np.take(self.histograms.log_odds_lines, bins)  # 0 where a sample says nothing
        if run is not None:
            # past the silhouette's unbroken run the line would read the far side (the
            # body beyond a gap, the table beyond a wing): those samples say nothing
            lo[np.abs(off)[None, :] > run[:, None]] = 0.0
        seg_lo = _segment_sums(lo.reshape(n, 2 * L, scale))
        seg_pf = 1.0 / (1.0 + np.exp(-np.clip(seg_lo, -30, 30)))
        # the smoothed-step mixture per line, position and segment, in two buffers
        mix = np.multiply(hf[None], seg_pf[:, None, :])
        mix += np.multiply(one_minus_hf[None], (1 - seg_pf)[:, None, :])
        np.maximum(mix, 1e-12, out=mix)
        logp = np.log(mix, out=mix).sum(2)  # (n, K)
        logp -= logp.max(1, keepdims=True)
        p = np.exp(logp)
        p /= p.sum(1, keepdims=True)
        mu = (p * d).sum(1)
        var = np.maximum((p * (d - mu[:, None]) ** 2).sum(1), s.min_variance_segments)
        mu_px, var_px = mu * scale, var * scale * scale

        Xc = transform(pose, cs.points_model)
        centre_c = transform(pose, model.centre[None])[0]
        diam = model.diameter
        z = np.maximum(Xc[:, 2], _EPS)
        fx, fy = self.k.fx, self.k.fy
        # the normal times the projection's Jacobian (n, 3) and its cross product with the
        # point about the centre, written out (the products and sums einsum formed with
        # the Jacobian's and the skew matrix's zeros, without them)
        nx, ny = cs.normals_px[:, 0], cs.normals_px[:, 1]
        z2 = z**2
        a0 = nx * (fx / z)
        a1 = ny * (fy / z)
        a2 = nx * (-fx * Xc[:, 0] / z2) + ny * (-fy * Xc[:, 1] / z2)
        v = Xc - centre_c
        v0, v1, v2 = v[:, 0], v[:, 1], v[:, 2]
        J = np.empty((n, 6))
        J[:, 0] = -(a1 * v2 + a2 * -v1)
        J[:, 1] = -(a0 * -v2 + a2 * v0)
        J[:, 2] = -(a0 * v1 + a1 * -v0)
        J[:, 3] = a0 * diam
        J[:, 4] = a1 * diam
        J[:, 5] = a2 * diam  # (n, 6): d(offset)/d(omega, v)
        wgt = 1.0 / var_px
        H = (J * wgt[:, None]).T @ J
        g = (J * (wgt * mu_px)[:, None]).sum(0)
        delta = np.linalg.solve(H + reg, g)
        R_d = _rodrigues(delta[:3])
        new = pose.copy()
        new[:3, :3] = R_d @ pose[:3, :3]
        new[:3, 3] = R_d @ (pose[:3, 3] - centre_c) + centre_c + delta[3:] * diam
        return new, n

    def refine(self, frame_bgr: np.ndarray, model: RigidModel, pose: np.ndarray,
               exclusion: np.ndarray | None = None, scales_px: Sequence[int] | None = None
               ) -> TrackResult:
        """Newton iterations from ``pose`` over the coarse-to-fine scales."""
        current = np.asarray(pose, np.float64)
        for scale in (scales_px or self.settings.scales_px):
            current, _ = self._newton_step(frame_bgr, model, current, int(scale), exclusion)
        cs = self.contour(model, current)
        conf = self.confidence(frame_bgr, model, current, exclusion, cs)
        self._last_samples = cs
        return TrackResult(current, conf, len(cs.points_model))

    def track_step(self, frame_bgr: np.ndarray, hypotheses: Sequence[RigidModel],
                   prev_pose: np.ndarray, exclusion: np.ndarray | None = None,
                   learn: bool = True) -> list[TrackResult]:
        """One frame for every hypothesis from the same previous pose.

        The first hypothesis gets the full coarse-to-fine schedule, the others
        ``secondary_scales_px``; put the one most likely right (the current assembly) first.

        The colour histograms are shared (object vs surroundings) and, when ``learn``, are
        updated from the most confident hypothesis if it beats ``update_confidence``.
        """
        results, samples = [], []
        for j, m in enumerate(hypotheses):
            scales = self.settings.scales_px if j == 0 else self.settings.secondary_scales_px
            results.append(self.refine(frame_bgr, m, prev_pose, exclusion, scales))
            samples.append(self._last_samples)
        if learn and results:
            best = int(np.argmax([r.confidence for r in results]))
            if results[best].confidence >= self.settings.update_confidence:
                self.update_histograms(frame_bgr, hypotheses[best], results[best].pose,
                                       exclusion, cs=samples[best])
        return results
