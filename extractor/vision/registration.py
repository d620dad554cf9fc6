"""First pose of a rigid model in one frame (the last one of a video watched backwards).

1. Segment the object with GrabCut, started from a rectangle the user gives or, without one,
   from the largest region whose colours are rare along the image border (objects are held
   in the middle of the shot; the border shows table, wall and the arm).
2. Rotation: compare the mask with a bank of model silhouettes rendered from ``n_views``
   directions on a sphere (Fibonacci lattice), each rotated in-plane in ``n_inplane`` steps.
   Every silhouette and the query are normalised the same way (centroid to the middle,
   sqrt(area) to a fixed size, ``size_px`` squared, area-sampled), so one matrix
   product scores all templates (soft IoU).
3. Translation: depth from the ratio of the bounding rectangles of mask and rendering, lateral
   position from their centres, corrected for the viewing ray (an object away from the image
   centre is seen from the side), refined twice by re-rendering.
4. The best few candidates are refined by the region tracker on the still frame and the one
   whose silhouette overlaps the GrabCut mask best wins.

Speed (the pipeline registers at least once per video): with a GL mask renderer the bank's
silhouettes are drawn as tiles of one framebuffer (one read-back per few hundred views), the
fit's candidates are refined in lockstep so that each step's silhouettes of all of them are
drawn together, and silhouettes are drawn only over the object's projected rectangle
(silhouette.AtlasMaskRenderer); a memo lets the fit and the tracker share renderings of the
same pose. benchmarks/registration.py compares with an older revision in the same process.

:func:`pose_from_descriptors` is an alternative first pose for models that come with 3D points
and ORB descriptors (the OpenCV box): ORB matching and PnP with RANSAC.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from extractor.vision.camera import Intrinsics
from extractor.vision.silhouette import (
    AtlasMaskRenderer,
    MaskRenderer,
    RigidModel,
    fibonacci_sphere,
    mask_iou,
    render_mask,
)
from extractor.vision.tracker import RegionTracker, TrackerSettings


class RegistrationError(RuntimeError):
    """The object could not be found or registered (one-line message)."""


# -- segmentation -------------------------------------------------------------------------

def candidate_rects(frame_bgr: np.ndarray, exclusion: np.ndarray | None = None,
                    border_share: float = 0.06, bits: int = 4,
                    opening_shares: tuple[float, ...] = (0.015, 0.05, 0.1, 0.16)
                    ) -> list[tuple[int, int, int, int]]:
    """Rectangles (x, y, w, h) around regions whose colours are rare on the image border.

    The rare-colour map is opened at several scales, each giving its largest blob (with a
    margin): a coarse opening
    cuts thin things attached to the object, such as the arm that holds it. The caller picks
    among them by how well the model fits (see :meth:`Registrar.register`).
    """
    h, w = frame_bgr.shape[:2]
    blur = cv2.GaussianBlur(frame_bgr, (5, 5), 0)
    p = blur.astype(np.int64) >> (8 - bits)
    bins = (p[..., 0] << (2 * bits)) | (p[..., 1] << bits) | p[..., 2]
    n = 1 << (3 * bits)
    bw, bh = max(2, int(w * border_share)), max(2, int(h * border_share))
    border = np.zeros((h, w), bool)
    border[:bh] = border[-bh:] = True
    border[:, :bw] = border[:, -bw:] = True
    h_border = np.bincount(bins[border], minlength=n) / border.sum()
    h_all = np.bincount(bins.ravel(), minlength=n) / bins.size
    rare = (h_all + 1e-6) / (h_all + 4.0 * h_border + 1e-6)
    fg = (rare[bins] > 0.6).astype(np.uint8)
    if exclusion is not None:
        fg[exclusion > 0] = 0
    rects: list[tuple[int, int, int, int]] = []
    for share in opening_shares:
        k = max(3, int(min(h, w) * share) | 1)
        m = cv2.morphologyEx(fg, cv2.MORPH_OPEN,
                             cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
        count, _, stats, _ = cv2.connectedComponentsWithStats(m)
        if count <= 1:
            continue
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[best, cv2.CC_STAT_AREA] < 0.002 * h * w:
            continue
        x, y, rw, rh = (int(v) for v in stats[best, :4])
        m_px = int(0.15 * max(rw, rh)) + 6
        x0, y0 = max(0, x - m_px), max(0, y - m_px)
        r = (x0, y0, min(w, x + rw + m_px) - x0, min(h, y + rh + m_px) - y0)
        if all(_rect_iou(r, q) < 0.7 for q in rects):
            rects.append(r)
    if not rects:
        raise RegistrationError("object not found: no region stands out from the background")
    return rects


def _rect_iou(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0, x1 - x0) * max(0, y1 - y0)
    return inter / float(a[2] * a[3] + b[2] * b[3] - inter)


def auto_rect(frame_bgr: np.ndarray, exclusion: np.ndarray | None = None
              ) -> tuple[int, int, int, int]:
    """The finest-scale candidate of :func:`candidate_rects`."""
    return candidate_rects(frame_bgr, exclusion)[0]


def grabcut_mask(frame_bgr: np.ndarray, rect: tuple[int, int, int, int] | None = None,
                 exclusion: np.ndarray | None = None, iterations: int = 4,
                 max_side_px: int = 240, prior: np.ndarray | None = None) -> np.ndarray:
    """(H, W) uint8 0/1 object mask by GrabCut, run at most ``max_side_px`` wide for speed.

    GrabCut's cost grows faster than its pixel count (colour models, graph, max-flow over
    all of it): at 240 px it takes about a third of the time at 360 px, and its masks stay
    within ~0.01 IoU of the truth masks of synthetic frames either way (the fit refines the
    pose against the frame itself afterwards, not against this mask).

    Started from ``rect`` (probably object inside, surely background outside) or, given a
    ``prior`` silhouette (a rendering of the model at a first pose), from that silhouette:
    its eroded core probably object, a band around it unknown, the rest background.
    """
    h, w = frame_bgr.shape[:2]
    s = min(1.0, max_side_px / max(h, w))
    small = cv2.resize(frame_bgr, (max(1, round(w * s)), max(1, round(h * s))),
                       interpolation=cv2.INTER_AREA) if s < 1 else frame_bgr
    sh, sw = small.shape[:2]
    gc = np.zeros((sh, sw), np.uint8)
    gc[:] = cv2.GC_BGD
    if prior is not None:
        pr = cv2.resize(prior.astype(np.uint8), (sw, sh), interpolation=cv2.INTER_NEAREST)
        band = max(3, int(0.04 * max(sw, sh)))
        grown = cv2.dilate(pr, np.ones((2 * band + 1,) * 2, np.uint8))
        core = cv2.erode(pr, np.ones((band + 1,) * 2, np.uint8))
        gc[grown > 0] = cv2.GC_PR_BGD
        gc[pr > 0] = cv2.GC_PR_FGD
        gc[core > 0] = cv2.GC_FGD
    else:
        if rect is None:
            rect = auto_rect(frame_bgr, exclusion)
        x, y, rw, rh = rect
        if rw < 4 or rh < 4 or x < 0 or y < 0 or x + rw > w or y + rh > h:
            raise RegistrationError(f"rectangle {rect} does not fit the {w}x{h} frame")
        r = (int(x * s), int(y * s), max(2, int(rw * s)), max(2, int(rh * s)))
        gc[r[1]:r[1] + r[3], r[0]:r[0] + r[2]] = cv2.GC_PR_FGD
    if exclusion is not None:
        ex = cv2.resize(exclusion.astype(np.uint8), (sw, sh), interpolation=cv2.INTER_NEAREST)
        gc[ex > 0] = cv2.GC_BGD
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    # GrabCut seeds its colour models' k-means from OpenCV's global random state: a fixed
    # seed makes the same frame give the same mask, so an extraction can be repeated
    cv2.setRNGSeed(0)
    cv2.grabCut(small, gc, None, bgd, fgd, iterations,  # type: ignore[call-overload]
                cv2.GC_INIT_WITH_MASK)
    m = ((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)).astype(np.uint8)
    # keep the largest blob: GrabCut leaves speckles of similar colour in the rectangle
    count, labels, stats, _ = cv2.connectedComponentsWithStats(m)
    if count <= 1:
        raise RegistrationError("object not found: GrabCut left an empty mask")
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    m = (labels == best).astype(np.uint8)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    if s < 1:
        m = (cv2.resize(m.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) > 0.5)
        m = m.astype(np.uint8)
    return m


# -- template bank ------------------------------------------------------------------------

def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _view_rotation(direction: np.ndarray) -> np.ndarray:
    """R_cam_model for a camera placed along ``direction`` from the centre, looking at it."""
    z = -direction / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


_FILL = 0.38  # sqrt(area) of a normalised silhouette, as a share of its side


def normalise_mask(mask: np.ndarray, size_px: int, angle_deg: float = 0.0,
                   fill: float = _FILL, moments: dict[str, float] | None = None
                   ) -> np.ndarray | None:
    """Centroid to the middle, sqrt(area) to ``fill * size_px``, rotated, float32 in [0, 1]."""
    mom = moments if moments is not None else cv2.moments(mask.astype(np.uint8),
                                                          binaryImage=True)
    if mom["m00"] < 4:
        return None
    cx, cy = mom["m10"] / mom["m00"], mom["m01"] / mom["m00"]
    scale = fill * size_px / math.sqrt(mom["m00"])
    A = cv2.getRotationMatrix2D((cx, cy), angle_deg, scale)
    A[0, 2] += size_px / 2 - cx
    A[1, 2] += size_px / 2 - cy
    # no extra blur: area-averaged edges are soft enough, and blurring flattens the scores
    return cv2.warpAffine(mask.astype(np.float32), A, (size_px, size_px), flags=cv2.INTER_AREA
                          if scale < 1 else cv2.INTER_LINEAR)


def _is_gl_context(ctx: object) -> bool:
    return type(ctx).__name__ == "Context" and type(ctx).__module__ == "moderngl"


class ViewMasks:
    """Silhouettes of a model's parts from ``n_views`` directions, kept per part (bit-packed).

    The silhouette of any subset of the parts is the union of theirs, so the templates of
    every tracking hypothesis (the assembly without one part, ...) come from one rendering
    pass of the full model instead of one pass per hypothesis (a 15k-face model costs about
    40 ms per view in the software fill).
    """

    def __init__(self, model: RigidModel, n_views: int = 300, render_px: int = 160,
                 renderer: MaskRenderer = render_mask, atlas: bool | None = None) -> None:
        f = render_px * 2.0
        k = Intrinsics(f, f, (render_px - 1) / 2, (render_px - 1) / 2, render_px, render_px)
        dist = f * model.diameter / (0.8 * render_px)  # the object fills ~80 % of the view
        self.shape = (render_px, render_px)
        self.part_ids = [id(p) for p in model.parts]
        singles = [RigidModel((p,), p.name) for p in model.parts] if len(model.parts) > 1 \
            else [model]
        rots, poses = [], []
        for v in fibonacci_sphere(n_views):
            R_view = _view_rotation(v)
            T = np.eye(4)
            T[:3, :3] = R_view
            T[:3, 3] = np.array([0.0, 0.0, dist]) - R_view @ model.centre
            rots.append(R_view)
            poses.append(T)
        self.rotations = np.array(rots)
        ctx = getattr(renderer, "ctx", None)
        if atlas is None:
            # a GL renderer (it exposes its moderngl context) draws the bank as atlas tiles:
            # one read-back per few hundred views instead of one per view and part
            atlas = _is_gl_context(ctx)
        if atlas:
            gl = AtlasMaskRenderer(ctx)
            try:
                sil = gl.render([m.parts[0] for m in singles], poses, k)
            finally:
                gl.release()
            n_px = render_px * render_px
            self.packed = np.packbits(sil.reshape(len(poses), len(singles), n_px), axis=-1)
        else:
            self.packed = np.stack([np.stack([np.packbits(renderer(m, T, k).ravel() > 0)
                                              for m in singles]) for T in poses])
        # (V, P, H*W/8) uint8

    def covers(self, model: RigidModel) -> bool:
        return set(id(p) for p in model.parts) <= set(self.part_ids)

    def union(self, model: RigidModel) -> list[np.ndarray]:
        """(H, W) uint8 silhouettes of ``model``'s parts, one per view."""
        index = {pid: i for i, pid in enumerate(self.part_ids)}
        sel = [index[id(p)] for p in model.parts]
        bits = np.bitwise_or.reduce(self.packed[:, sel], axis=1)
        n = self.shape[0] * self.shape[1]
        return [np.unpackbits(b, count=n).reshape(self.shape) for b in bits]


@dataclass
class TemplateBank:
    """Normalised silhouettes with the camera-from-model rotation of each."""

    rotations: np.ndarray  # (T, 3, 3)
    templates: np.ndarray  # (T, P) float32
    size_px: int
    norms: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.norms = self.templates.sum(1)

    @classmethod
    def build(cls, model: RigidModel, n_views: int = 300, n_inplane: int = 36,
              size_px: int = 32, render_px: int = 160,
              renderer: MaskRenderer = render_mask) -> TemplateBank:
        views = ViewMasks(model, n_views, render_px, renderer)
        return cls.from_views(views, model, n_inplane, size_px)

    @classmethod
    def from_views(cls, views: ViewMasks, model: RigidModel, n_inplane: int = 36,
                   size_px: int = 32) -> TemplateBank:
        """Templates of ``model`` (the views' model or a subset of its parts)."""
        # what normalise_mask does for each (view, in-plane angle), with everything that is
        # shared hoisted out of the 10k-template loop: one float copy and one moments call per
        # view, the angles' cos / sin and turns once, each warp written into the bank in place
        # (the same arithmetic as cv2.getRotationMatrix2D, so the same templates bit for bit)
        angles = [360.0 * j / n_inplane for j in range(n_inplane)]
        # cv2 turns the image by +a counter-clockwise on screen (y down), which is a
        # camera rotation of -a about the optical axis
        turns = np.array([_rot_z(-math.radians(a)) for a in angles])
        trig = [(math.cos(a * (math.pi / 180)), math.sin(a * (math.pi / 180))) for a in angles]
        masks = views.union(model)
        temps = np.empty((len(masks) * n_inplane, size_px * size_px), np.float32)
        rots = np.empty((len(masks) * n_inplane, 3, 3))
        n = 0
        half = size_px / 2
        for R_view, mask in zip(views.rotations, masks, strict=True):
            mom = cv2.moments(mask, binaryImage=True)
            if mom["m00"] < 4:
                continue
            cx, cy = mom["m10"] / mom["m00"], mom["m01"] / mom["m00"]
            fcx, fcy = float(np.float32(cx)), float(np.float32(cy))  # cv2 takes a Point2f
            scale = _FILL * size_px / math.sqrt(mom["m00"])
            flags = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
            src = mask.astype(np.float32)
            A = np.empty((2, 3))
            for c, s in trig:
                alpha, beta = c * scale, s * scale
                A[0, 0], A[0, 1], A[1, 0], A[1, 1] = alpha, beta, -beta, alpha
                A[0, 2] = (1 - alpha) * fcx - beta * fcy + (half - cx)
                A[1, 2] = beta * fcx + (1 - alpha) * fcy + (half - cy)
                cv2.warpAffine(src, A, (size_px, size_px), dst=temps[n].reshape(size_px, size_px),
                               flags=flags)
                n += 1
            rots[n - n_inplane:n] = turns @ R_view
        if n == 0:
            raise RegistrationError("the model renders empty from every view")
        return cls(rots[:n], temps[:n], size_px)

    def match(self, mask: np.ndarray, top_k: int = 5) -> list[tuple[np.ndarray, float]]:
        """The ``top_k`` best rotations (distinct views) with their soft-IoU scores."""
        q = normalise_mask(mask, self.size_px)
        if q is None:
            raise RegistrationError("object not found: the mask is empty")
        qv = q.ravel()
        inter = self.templates @ qv
        iou = inter / (self.norms + qv.sum() - inter + 1e-6)
        order = np.argsort(-iou)
        picked: list[tuple[np.ndarray, float]] = []
        for i in order:
            R = self.rotations[i]
            # skip near-duplicates of a pick (neighbouring views / in-plane steps)
            if any(_angle_deg(R, P) < 20.0 for P, _ in picked):
                continue
            picked.append((R, float(iou[i])))
            if len(picked) >= top_k:
                break
        return picked


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra @ Rb.T) - 1) / 2
    return math.degrees(math.acos(float(np.clip(c, -1, 1))))


def rotation_error_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return _angle_deg(Ra[:3, :3], Rb[:3, :3])


def _bbox(mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x0, y0, x1, y1) around the mask's non-zero pixels (x1, y1 exclusive), or None."""
    m = mask if mask.dtype == np.uint8 else (mask != 0).astype(np.uint8)
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(m))  # ~10x faster than np.nonzero
    if w == 0 or h == 0:
        return None
    return float(x), float(y), float(x + w), float(y + h)


def _ray_rotation(k: Intrinsics, u: float, v: float) -> np.ndarray:
    """Rotation taking the optical axis onto the viewing ray through pixel (u, v)."""
    r = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    r /= np.linalg.norm(r)
    axis = np.cross([0.0, 0.0, 1.0], r)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return np.eye(3)
    R, _ = cv2.Rodrigues(axis / s * math.atan2(s, r[2]))
    return R


def pose_from_rotation(model: RigidModel, R_view: np.ndarray, mask: np.ndarray, k: Intrinsics,
                       renderer: MaskRenderer = render_mask, rounds: int = 3) -> np.ndarray:
    """Place the model, seen as in its template, where the mask's bounding rectangle is."""
    return poses_from_rotations(model, [R_view], mask, k, renderer, rounds)[0]


def poses_from_rotations(model: RigidModel, R_views: list[np.ndarray], mask: np.ndarray,
                         k: Intrinsics, renderer: MaskRenderer = render_mask, rounds: int = 3,
                         prefetch: Callable[[list[np.ndarray]], None] | None = None
                         ) -> list[np.ndarray]:
    """:func:`pose_from_rotation` of several rotations in lockstep: each round's renderings
    of all of them can be drawn together (``prefetch``, given the round's poses)."""
    qb = _bbox(mask)
    if qb is None:
        raise RegistrationError("object not found: the mask is empty")
    q_w, q_h = qb[2] - qb[0], qb[3] - qb[1]
    q_c = ((qb[0] + qb[2]) / 2 - 0.5, (qb[1] + qb[3]) / 2 - 0.5)
    z0 = k.fx * model.diameter / (0.5 * min(k.width, k.height))
    state = [[q_c[0], q_c[1], z0] for _ in R_views]  # u, v, z of each
    centre = model.centre
    out = [np.eye(4) for _ in R_views]
    for _ in range(rounds):
        for i, R_view in enumerate(R_views):
            u, v, z = state[i]
            R = _ray_rotation(k, u, v) @ R_view
            ray = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = ray * z - R @ centre
            out[i] = T
        if prefetch is not None:
            prefetch(out)
        for i, T in enumerate(out):
            u, v, z = state[i]
            rb = _bbox(renderer(model, T, k))
            if rb is None:
                state[i][2] = z * 1.5
                continue
            r_w, r_h = rb[2] - rb[0], rb[3] - rb[1]
            ratio = math.sqrt((q_w * q_h) / max(r_w * r_h, 1.0))
            r_c = ((rb[0] + rb[2]) / 2 - 0.5, (rb[1] + rb[3]) / 2 - 0.5)
            # move the projected centre by the offset between the rectangles' centres, then
            # scale
            state[i] = [u + (q_c[0] - r_c[0]), v + (q_c[1] - r_c[1]), z / ratio]
    return out


@dataclass(frozen=True)
class Registration:
    pose: np.ndarray
    mask: np.ndarray  # the GrabCut (or given) object mask
    iou: float  # rendered silhouette at ``pose`` vs ``mask``
    template_score: float
    confidence: float


class _PoseMemo:
    """A MaskRenderer that keeps its latest silhouettes by (model, pose, intrinsics).

    With an atlas (the renderer is a GL one), what it draws itself it draws there: only the
    rectangle around the object (~3x cheaper than a full frame on llvmpipe), and with
    :meth:`prefetch` many poses as tiles of one read-back. The first drawing of each model is
    checked against the renderer's own (a renderer may draw some models differently, e.g.
    fall back to software); a mismatch leaves that model to the renderer. The masks it hands
    out are read-only: one array may go to several callers.
    """

    def __init__(self, renderer: MaskRenderer, atlas: AtlasMaskRenderer | None = None,
                 size: int = 32) -> None:
        self.renderer = renderer
        self.atlas = atlas
        self.size = size
        # the model is kept with its entry, so its id() cannot be reused while cached
        self.entries: dict[tuple[int, bytes, Intrinsics], tuple[RigidModel, np.ndarray]] = {}
        self._atlas_ok: dict[int, tuple[RigidModel, bool]] = {}
        self.hits = self.misses = 0

    @staticmethod
    def _key(model: RigidModel, T: np.ndarray, k: Intrinsics) -> tuple[int, bytes, Intrinsics]:
        return id(model), np.asarray(T, np.float64).tobytes(), k

    def _put(self, key: tuple[int, bytes, Intrinsics], model: RigidModel, mask: np.ndarray
             ) -> None:
        mask.setflags(write=False)
        while len(self.entries) >= self.size:
            del self.entries[next(iter(self.entries))]
        self.entries[key] = (model, mask)

    def _atlas_for(self, model: RigidModel, T: np.ndarray, k: Intrinsics
                   ) -> tuple[AtlasMaskRenderer | None, np.ndarray | None]:
        """The atlas if it may draw ``model``, and the renderer's mask if it checked now."""
        if self.atlas is None or not self.atlas.fits(k):
            return None, None
        hit = self._atlas_ok.get(id(model))
        if hit is not None and hit[0] is model:
            return (self.atlas if hit[1] else None), None
        own = self.renderer(model, T, k)
        mine = self.atlas.render_models(model.parts, [T], k)[0]
        differ = int(np.count_nonzero((own > 0) != (mine > 0)))
        ok = differ <= 0.01 * max(int(np.count_nonzero(own)), 100)
        self._atlas_ok[id(model)] = (model, ok)
        return (self.atlas if ok else None), own

    def __call__(self, model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics) -> np.ndarray:
        key = self._key(model, T_cam_model, k)
        hit = self.entries.get(key)
        if hit is not None and hit[0] is model:
            self.hits += 1
            return hit[1]
        self.misses += 1
        atlas, out = self._atlas_for(model, T_cam_model, k)
        if out is None:
            out = (atlas.render_models(model.parts, [T_cam_model], k)[0] if atlas is not None
                   else self.renderer(model, T_cam_model, k))
        self._put(key, model, out)
        return out

    def prefetch(self, model: RigidModel, poses: list[np.ndarray], k: Intrinsics) -> None:
        """Draw the silhouettes of ``poses`` together, for the calls that follow."""
        todo = [T for T in poses if self._key(model, T, k) not in self.entries]
        if len(todo) < 2 or self._atlas_for(model, todo[0], k)[0] is None:
            return
        assert self.atlas is not None
        for T, m in zip(todo, self.atlas.render_models(model.parts, todo, k), strict=True):
            self._put(self._key(model, T, k), model, m)


@dataclass
class Registrar:
    """Registration with a template bank cached per model (build once, register often).

    With a GL renderer it keeps a few GL objects (an atlas framebuffer, the meshes):
    :meth:`release` frees them before the renderer's context goes.
    """

    intrinsics: Intrinsics
    renderer: MaskRenderer = render_mask
    n_views: int = 300
    n_inplane: int = 36
    top_k: int = 6
    max_candidates: int = 4  # automatic rectangles tried when none is given
    polish_rounds: int = 3  # alternate silhouette colours and tracker refinement at the end
    _banks: dict[int, tuple[RigidModel, TemplateBank]] = field(default_factory=dict)
    _views: list[ViewMasks] = field(default_factory=list)
    _memo: _PoseMemo | None = field(default=None, repr=False)
    # tiles for the fit's batched renderings; None until first needed, False without GL
    _atlas: AtlasMaskRenderer | bool | None = field(default=None, repr=False)

    def _gl_atlas(self) -> AtlasMaskRenderer | None:
        """The atlas for batched renderings, when the renderer is a GL one (has ``ctx``)."""
        if self._atlas is None:
            ctx = getattr(self.renderer, "ctx", None)
            self._atlas = AtlasMaskRenderer(ctx) if _is_gl_context(ctx) else False
        return self._atlas if isinstance(self._atlas, AtlasMaskRenderer) else None

    def release(self) -> None:
        """Free the GL objects of the batched renderings (the registrar can go on, without)."""
        if isinstance(self._atlas, AtlasMaskRenderer):
            self._atlas.release()
        self._atlas = False

    def _render(self, model: RigidModel, pose: np.ndarray, k: Intrinsics) -> np.ndarray:
        return (self._memo or self.renderer)(model, pose, k)

    def bank(self, model: RigidModel) -> TemplateBank:
        """The model's template bank; a subset of an earlier model's parts reuses its views."""
        hit = self._banks.get(id(model))
        if hit is None or hit[0] is not model:
            views = next((v for v in self._views if v.covers(model)), None)
            if views is None:
                views = ViewMasks(model, self.n_views, renderer=self.renderer)
                self._views.append(views)
            hit = (model, TemplateBank.from_views(views, model, self.n_inplane))
            self._banks[id(model)] = hit
        return hit[1]

    def register(self, frame_bgr: np.ndarray, model: RigidModel,
                 rect: tuple[int, int, int, int] | None = None,
                 exclusion: np.ndarray | None = None, mask: np.ndarray | None = None,
                 tracker: RegionTracker | None = None, min_iou: float = 0.5,
                 resegment_rounds: int = 2) -> Registration:
        """Pose of ``model`` in ``frame_bgr``; the tracker's histograms are left initialised.

        Without a given ``mask``, a poor fit (IoU < 0.9) starts another GrabCut from the
        fitted silhouette, which cuts away what the first rectangle wrongly took in (the arm
        holding the object, say); the better of the rounds wins.
        """
        tr = tracker or RegionTracker(self.intrinsics, TrackerSettings(), self.renderer)
        # the tracker and the fit render the same pose several times in a row (a refinement
        # ends where the next starts, the fitted pose is rendered for its overlap and its
        # contour): for the call, both draw through a memo of the latest silhouettes
        outer, saved = self._memo, tr.renderer
        self._memo = tr.renderer = _PoseMemo(self.renderer, self._gl_atlas())
        try:
            return self._register(frame_bgr, model, rect, exclusion, mask, tr, min_iou,
                                  resegment_rounds)
        finally:
            self._memo, tr.renderer = outer, saved

    def _register(self, frame_bgr: np.ndarray, model: RigidModel,
                  rect: tuple[int, int, int, int] | None, exclusion: np.ndarray | None,
                  mask: np.ndarray | None, tr: RegionTracker, min_iou: float,
                  resegment_rounds: int) -> Registration:
        k = self.intrinsics
        given = mask is not None
        if mask is not None:
            best = self._fit(frame_bgr, model, mask, exclusion, tr)
        elif rect is not None:
            best = self._fit(frame_bgr, model, grabcut_mask(frame_bgr, rect, exclusion),
                             exclusion, tr)
        else:
            # no rectangle: every candidate region is segmented and fitted; the model's
            # shape (overlap with the segment) and the colour contrast across the fitted
            # contour (the tracker's confidence) decide which region is the object
            # (each after re-segmentation from its own fit, which repairs a rectangle that
            # cut the object or took in its surroundings)
            fits = []
            for r in candidate_rects(frame_bgr, exclusion)[:self.max_candidates]:
                try:
                    fit = self._fit(frame_bgr, model, grabcut_mask(frame_bgr, r, exclusion),
                                    exclusion, tr)
                except RegistrationError:
                    continue
                fits.append(self._refit(frame_bgr, model, fit, exclusion, tr,
                                        resegment_rounds))
                if fits[-1].iou >= 0.93 and fits[-1].confidence >= 0.6:
                    break
            if not fits:
                raise RegistrationError("object not found: no candidate region segments")
            best = max(fits, key=lambda f: f.iou + f.confidence)
        if not given:
            best = self._refit(frame_bgr, model, best, exclusion, tr, resegment_rounds)
        if best.iou < min_iou:
            raise RegistrationError(f"model could not be registered: best silhouette overlap "
                                    f"{best.iou:.2f} < {min_iou:.2f}")
        pose = best.pose
        for _ in range(self.polish_rounds):
            # colours from the fitted silhouette itself, not from the segmentation: what the
            # segment took in wrongly (a hand) is mostly outside the silhouette, so it becomes
            # background and the contour settles on the object's own edge
            tr.init_histograms(frame_bgr, self._render(model, pose, k), exclusion)
            pose = tr.refine(frame_bgr, model, pose, exclusion).pose
        tr.init_histograms(frame_bgr, self._render(model, pose, k), exclusion)
        if self.polish_rounds:
            best = Registration(pose, best.mask, mask_iou(self._render(model, pose, k), best.mask),
                                best.template_score, tr.confidence(frame_bgr, model, pose,
                                                                   exclusion))
        return best

    def _refit(self, frame_bgr: np.ndarray, model: RigidModel, best: Registration,
               exclusion: np.ndarray | None, tr: RegionTracker, rounds: int) -> Registration:
        """GrabCut again from the fitted silhouette while the fit is poor and improves."""
        for _ in range(rounds):
            if best.iou >= 0.9:
                break
            prior = self._render(model, best.pose, self.intrinsics)
            try:
                mask2 = grabcut_mask(frame_bgr, exclusion=exclusion, prior=prior)
                again = self._fit(frame_bgr, model, mask2, exclusion, tr)
            except RegistrationError:
                break
            if again.iou <= best.iou:
                break
            best = again
        return best

    def _fit(self, frame_bgr: np.ndarray, model: RigidModel, mask: np.ndarray,
             exclusion: np.ndarray | None, tr: RegionTracker) -> Registration:
        k = self.intrinsics
        if mask.sum() < 50:
            raise RegistrationError("object not found: the object mask is nearly empty")
        tr.init_histograms(frame_bgr, mask, exclusion)
        picks = self.bank(model).match(mask, self.top_k)
        memo = self._memo
        # with a GL atlas and a tracker that renders a silhouette per Newton step, the
        # candidates move in lockstep so that each step's renderings of all of them are one
        # atlas draw and one read-back; the arithmetic per candidate is the same (the
        # histograms stay fixed during the fit, and refine's final confidence is unused)
        batched = (memo is not None and memo.atlas is not None and len(picks) > 1
                   and _direct_contours(tr, model))
        if batched:
            assert memo is not None

            def prefetch(poses: list[np.ndarray]) -> None:
                memo.prefetch(model, poses, k)

            poses = poses_from_rotations(model, [R for R, _ in picks], mask, k, self._render,
                                         prefetch=prefetch)
            scales = [int(sc) for sc in tr.settings.scales_px]
            for _ in range(3):  # three refine calls, as below
                for scale in scales:
                    prefetch(poses)
                    poses = [tr._newton_step(frame_bgr, model, pose, scale, exclusion)[0]
                             for pose in poses]
            prefetch(poses)
        else:
            poses = []
            for R, _ in picks:
                pose = pose_from_rotation(model, R, mask, k, self._render)
                for _ in range(3):
                    pose = tr.refine(frame_bgr, model, pose, exclusion).pose
                poses.append(pose)
        best: Registration | None = None
        for (_, score), pose in zip(picks, poses, strict=True):
            iou = mask_iou(self._render(model, pose, k), mask)
            if best is None or iou > best.iou:
                conf = tr.confidence(frame_bgr, model, pose, exclusion)
                best = Registration(pose, mask, iou, score, conf)
        assert best is not None
        return best


def _direct_contours(tr: RegionTracker, model: RigidModel) -> bool:
    """Whether the tracker samples contours from a fresh silhouette per step (its rule in
    RegionTracker.contour); with cached contour views there is nothing to batch."""
    s = tr.settings
    return s.contour_source == "direct" or (s.contour_source == "auto"
                                            and len(model.faces) <= s.views_above_faces)


# -- descriptors (ORB + PnP) --------------------------------------------------------------

@dataclass(frozen=True)
class Descriptors:
    points_model: np.ndarray  # (N, 3) float32
    descriptors: np.ndarray  # (N, 32) uint8 ORB


def load_descriptors(path: Path) -> Descriptors:
    """An OpenCV FileStorage YAML with ``points_3d`` and ``descriptors`` (cookies_ORB.yml)."""
    if not Path(path).is_file():
        raise RegistrationError(f"descriptor file {path} does not exist")
    if Path(path).stat().st_size > 200_000_000:
        raise RegistrationError(f"descriptor file {path} is larger than 200 MB")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise RegistrationError(f"cannot read descriptor file {path}")
        pts = fs.getNode("points_3d").mat()
        des = fs.getNode("descriptors").mat()
    finally:
        fs.release()
    if pts is None or des is None:
        raise RegistrationError(f"{path} lacks points_3d or descriptors")
    pts = np.asarray(pts, np.float32).reshape(-1, 3)
    des = np.asarray(des, np.uint8).reshape(len(pts), -1)
    return Descriptors(pts, des)


def pose_from_descriptors(frame_bgr: np.ndarray, desc: Descriptors, k: Intrinsics,
                          min_inliers: int = 20) -> tuple[np.ndarray, int] | None:
    """ORB matches (ratio test) + solvePnPRansac; (T_cam_model, inliers) or None."""
    gray = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY)
    orb = cv2.ORB_create(nfeatures=2000)  # type: ignore[attr-defined]
    kps, des = orb.detectAndCompute(gray, None)
    if des is None or len(kps) < min_inliers:
        return None
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    pairs = matcher.knnMatch(des, desc.descriptors, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < 0.8 * p[1].distance]
    if len(good) < min_inliers:
        return None
    img = np.array([kps[m.queryIdx].pt for m in good], np.float64)
    obj = desc.points_model[[m.trainIdx for m in good]].astype(np.float64)
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(  # type: ignore[call-overload]
        obj, img, k.K, None, iterationsCount=500, reprojectionError=6.0, confidence=0.99)
    if not ok or inliers is None or len(inliers) < min_inliers:
        return None
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T, len(inliers)
