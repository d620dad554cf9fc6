"""Per-part colour models for removal detection: P_f of the part against P_b of the rest.

The tracker's histograms separate the whole object from its surroundings; a removal shows
*other* parts or the table where the part was, so each part gets its own pair: foreground =
the part's visible pixels, background = everything else around the object (other parts
included). Both are joint colour histograms with a few bits per channel.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_EPS = 1e-6


def colour_bins(frame_bgr: np.ndarray, bits: int) -> np.ndarray:
    p = frame_bgr.astype(np.int32) >> (8 - bits)
    return (p[..., 0] << (2 * bits)) | (p[..., 1] << bits) | p[..., 2]


def may_learn(p_o: float, reference: Sequence[float], *, t_track: float, share: float,
              frames: int) -> bool:
    """Whether a part's colour model may learn from a frame in which its P(O_k) is ``p_o``.

    A part learns only while it surely is there: while its first ``frames`` values (its
    ``reference``) are being collected (it cannot have left before it was judged), then
    only with P(O_k) at least min(t_track, share * median reference). Learning from whatever
    the footprint shows would teach a part that has gone the colours of what was behind it
    (a black steering wheel's model becomes the dark grey chassis, and P(O_k) never falls).
    ``share`` <= 0 turns the gate off.
    """
    if share <= 0 or len(reference) < frames:
        return True
    return p_o >= min(t_track, share * float(np.median(reference)))


class PartColourModels:
    """One foreground histogram per part and one shared 'not this part' histogram each."""

    def __init__(self, n_parts: int, bits: int = 4, learning_rate: float = 0.1) -> None:
        self.bits = bits
        self.n_bins = 1 << (3 * bits)
        self.rate = learning_rate
        self.fg = np.full((n_parts, self.n_bins), 1.0 / self.n_bins)
        self.bg = np.full((n_parts, self.n_bins), 1.0 / self.n_bins)
        self.learned = np.zeros(n_parts, bool)
        # ever learned: a model a restart of the levels unlearned (learned False, to be
        # learned afresh) still reads what it knew until then
        self.trained = np.zeros(n_parts, bool)
        self._p_fg = np.full((n_parts, self.n_bins), 0.5, np.float32)

    def update(self, bins: np.ndarray, part_index: np.ndarray, region: np.ndarray,
               parts: np.ndarray, exclude: np.ndarray | None = None,
               rate: float | None = None) -> None:
        """Learn from one frame: ``part_index`` (H, W) int (-1 = none) of the rendered parts,
        ``region`` (H, W) bool the neighbourhood of the object used for the background,
        ``parts`` the part indices to update. A part learns its first frame fully."""
        ok = region if exclude is None else region & ~exclude
        idx = part_index[ok]
        b = bins[ok]
        parts = np.asarray(parts, np.int64).reshape(-1)
        n_parts = len(self.fg)
        if parts.size == 0:
            return
        if parts.min() < 0 or parts.max() >= n_parts:
            raise ValueError(f"part indices must lie in [0, {n_parts})")
        # all parts' colour counts in one pass over the region: row p + 1 counts part p's
        # pixels, row 0 the rest; a part's background is every row but its own. Counts are
        # integers (exact in float64 whatever the order of summation), so every histogram,
        # blend and table below has the same bits as one bincount per part and side did.
        own = idx.astype(np.int64) + 1
        own[(own < 0) | (own > n_parts)] = 0
        n_fg = np.bincount(own, minlength=n_parts + 1)[parts + 1]
        cand, times = np.unique(parts[(n_fg >= 20) & (n_fg != idx.size)], return_counts=True)
        if cand.size == 0:
            return
        joint = np.bincount(own * self.n_bins + b, minlength=(n_parts + 1) * self.n_bins)
        joint = joint.reshape(n_parts + 1, self.n_bins)
        all_n = np.bincount(b, minlength=self.n_bins)
        for k in range(int(times.max())):  # a part listed twice learns twice, as before
            rep = cand[times > k]
            self._blend(rep, joint[rep + 1], all_n, rate)

    def _blend(self, parts: np.ndarray, fg_n: np.ndarray, all_n: np.ndarray,
               rate: float | None) -> None:
        """One learning step for distinct ``parts`` from their colour counts (rows of
        ``fg_n``; ``all_n`` counts the whole region): per element the arithmetic of
        ``(1 - r) * model + r * (counts / total)``, in place."""
        r = np.where(self.learned[parts], self.rate if rate is None else rate, 1.0)[:, None]
        keep = 1 - r
        out = []
        for model, n in ((self.fg, fg_n), (self.bg, all_n[None, :] - fg_n)):
            h = n.astype(np.float64)
            h /= np.maximum(h.sum(axis=1, keepdims=True), 1.0)
            h *= r
            rows = model[parts]
            rows *= keep
            rows += h
            model[parts] = rows
            rows += _EPS
            out.append(rows)
        f, g = out
        g += f
        f /= g
        self._p_fg[parts] = f
        self.learned[parts] = True
        self.trained[parts] = True

    def pf_minus_pb(self, part: int, bins: np.ndarray) -> np.ndarray:
        """P_f - P_b = 2 P_f - 1 for the given pixel bins (any shape)."""
        return 2.0 * self._p_fg[part][bins] - 1.0

    def pf_minus_pb_at(self, parts: np.ndarray, bins: np.ndarray) -> np.ndarray:
        """P_f - P_b of each pixel under its own part's model (``parts``, ``bins`` 1-D)."""
        return 2.0 * self._p_fg[parts, bins] - 1.0
