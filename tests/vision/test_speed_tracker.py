"""The tracker's fast paths compute what the straightforward formulation computed, bit for
bit: the Newton step and the line gathers as they were written before (kept here as the
reference) give the same poses and confidences on synthetic frames with exclusion masks,
lines running off the frame and every coarse-to-fine scale."""

from __future__ import annotations

import cv2
import numpy as np

from extractor.vision.silhouette import (
    CONTINUOUS_CAP_PX,
    ContourSamples,
    RigidModel,
    render_mask,
    transform,
)
from extractor.vision.tracker import (
    _EPS,
    RegionTracker,
    TrackerSettings,
    _rodrigues,
    _segment_sums,
)
from tests.vision.rigid_scenes import K_640, background, frame, pose_at, toy_model


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], 1),
                     np.stack([v[:, 2], z, -v[:, 0]], 1),
                     np.stack([-v[:, 1], v[:, 0], z], 1)], 1)


class ReferenceTracker(RegionTracker):
    """The gathers and the Newton step as they were before they were made fast."""

    def _gather(self, frame_bgr: np.ndarray, exclusion: np.ndarray | None, cs: ContourSamples,
                offsets_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = frame_bgr.shape[:2]
        xf = cs.centres_px[:, 0:1] + 0.5 + offsets_px[None, :] * cs.normals_px[:, 0:1]
        yf = cs.centres_px[:, 1:2] + 0.5 + offsets_px[None, :] * cs.normals_px[:, 1:2]
        valid = (xf >= 0) & (xf < w) & (yf >= 0) & (yf < h)
        x = np.clip(xf, 0, w - 1).astype(np.int32)
        y = np.clip(yf, 0, h - 1).astype(np.int32)
        flat = y * w + x
        bins = np.take(self._frame_bins(frame_bgr), flat)
        if exclusion is not None:
            valid &= ~np.take(exclusion.reshape(-1) > 0, flat)
        return bins, valid

    def _newton_step(self, frame_bgr: np.ndarray, model: RigidModel, pose: np.ndarray,
                     scale: int, exclusion: np.ndarray | None) -> tuple[np.ndarray, int]:
        s = self.settings
        cs = self.contour(model, pose)
        n = len(cs.points_model)
        if n < 6:
            return pose, n
        # the lines too short for the scale left out (as RegionTracker does; its own test)
        assert cs.continuous_px is not None
        long = cs.continuous_px >= min(s.min_continuous_segments * scale, CONTINUOUS_CAP_PX)
        if long.sum() < 6:
            return pose, n
        cs = ContourSamples(cs.points_model[long], cs.centres_px[long], cs.normals_px[long],
                            cs.mask, cs.continuous_px[long])
        n = len(cs.points_model)
        L = s.segments_per_side
        off = (np.arange(-L * scale, L * scale) + 0.5).astype(np.float64)
        bins, valid = self._gather(frame_bgr, exclusion, cs, off)
        lo = np.where(valid, self.histograms.log_odds[bins], 0.0).astype(np.float64)
        lo[np.abs(off)[None, :] > cs.continuous_px[:, None]] = 0.0  # past the run: nothing
        seg_lo = lo.reshape(n, 2 * L, scale).sum(2)
        seg_pf = 1.0 / (1.0 + np.exp(-np.clip(seg_lo, -30, 30)))
        r = np.arange(-L, L) + 0.5
        D = L - 2
        d = np.arange(-D, D + 1, dtype=np.float64)
        x = (r[None, :] - d[:, None]) / (2 * s.function_slope)
        hf = 0.5 - s.function_amplitude * np.tanh(x)
        mix = hf[None] * seg_pf[:, None, :] + (1 - hf[None]) * (1 - seg_pf[:, None, :])
        logp = np.log(np.maximum(mix, 1e-12)).sum(2)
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
        Jp = np.zeros((n, 2, 3))
        Jp[:, 0, 0] = fx / z
        Jp[:, 0, 2] = -fx * Xc[:, 0] / z**2
        Jp[:, 1, 1] = fy / z
        Jp[:, 1, 2] = -fy * Xc[:, 1] / z**2
        nJp = np.einsum("ni,nij->nj", cs.normals_px, Jp)
        J = np.concatenate([-np.einsum("nj,njk->nk", nJp, _skew(Xc - centre_c)),
                            nJp * diam], 1)
        wgt = 1.0 / var_px
        H = (J * wgt[:, None]).T @ J
        g = (J * (wgt * mu_px)[:, None]).sum(0)
        reg = np.diag([s.tikhonov_rotation] * 3 + [s.tikhonov_translation] * 3)
        delta = np.linalg.solve(H + reg, g)
        R_d = _rodrigues(delta[:3])
        new = pose.copy()
        new[:3, :3] = R_d @ pose[:3, :3]
        new[:3, 3] = R_d @ (pose[:3, 3] - centre_c) + centre_c + delta[3:] * diam
        return new, n


def test_segment_sums_have_the_bits_of_numpy_sum() -> None:
    rng = np.random.default_rng(2)
    for k in range(1, 10):
        a = rng.normal(size=(200, 16, k)) * rng.uniform(0.01, 50.0, (200, 16, 1))
        assert np.array_equal(_segment_sums(a), a.sum(2)), k


def test_fast_tracker_steps_equal_the_reference_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    model = toy_model()
    bg = background(rng)
    confidences = []
    for case in range(7):
        truth = pose_at(30.0 + 8 * case, 0.4 + 0.7 * case, 0.3 - 0.1 * case, 0.2 * case)
        # the last cases put the object across the frame's left, right and bottom edges
        du, dv = {4: (-260.0, 0.0), 5: (260.0, 0.0), 6: (0.0, 150.0)}.get(case, (0.0, 0.0))
        truth[:2, 3] += truth[2, 3] * np.array([du / K_640.fx, dv / K_640.fy])
        img = frame(model, truth, K_640, rng, bg)
        start = truth.copy()
        start[:3, :3] = cv2.Rodrigues(np.array([0.03, -0.02, 0.04]))[0] @ start[:3, :3]
        start[:3, 3] += (0.6, -0.4, 1.5)
        hands = np.zeros(img.shape[:2], bool)
        hands[100 + 20 * case:220, 200:330] = True  # a hand over part of the outline
        settings = TrackerSettings(scales_px=(9, 7, 5, 4, 3, 2, 1), contour_source="direct")
        results = []
        for cls in (RegionTracker, ReferenceTracker):
            tr = cls(K_640, settings)
            tr.init_histograms(img, render_mask(model, truth, K_640))
            exclusion = hands if case % 2 else None
            out = tr.track_step(img, [model, model.without("rod")], start, exclusion)
            results.append((out, tr.histograms.fg.copy(), tr.histograms.bg.copy(),
                            tr.confidence(img, model, out[0].pose, exclusion)))
        (fast, fg_a, bg_a, c_a), (ref, fg_b, bg_b, c_b) = results
        for a, b in zip(fast, ref, strict=True):
            assert np.array_equal(a.pose, b.pose), case
            assert a.confidence == b.confidence and a.n_lines == b.n_lines
        assert np.array_equal(fg_a, fg_b) and np.array_equal(bg_a, bg_b) and c_a == c_b
        confidences.append(fast[0].confidence)
    assert np.median(confidences) > 0.5  # it tracked something


def test_exclusion_mask_of_another_size_is_refused() -> None:
    model = toy_model()
    pose = pose_at(40.0, 0.5, 0.3)
    rng = np.random.default_rng(1)
    img = frame(model, pose, K_640, rng, background(rng))
    tr = RegionTracker(K_640)
    tr.init_histograms(img, render_mask(model, pose, K_640))
    try:
        tr.refine(img, model, pose, exclusion=np.zeros((10, 10), bool))
    except ValueError as exc:
        assert "exclusion" in str(exc)
    else:
        raise AssertionError("a 10x10 exclusion mask for a 640x360 frame was accepted")
