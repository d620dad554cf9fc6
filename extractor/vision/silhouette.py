"""Rigid models as the vision code sees them, and a fast software rasteriser for them.

A :class:`RigidModel` is one rigid object made of one or more triangle meshes (parts) in one
frame, in the model's own units (poses ``T_cam_model`` then carry translations in those units).
Everything here is CPU-only: masks by filling projected triangles with ``cv2.fillConvexPoly``
(about 1.5 us per triangle), contour samples from the silhouette edges of the mesh, and a
painter's-algorithm colour / part-id render for synthetic test frames and debug overlays.

Anything that needs a mask takes a ``MaskRenderer`` callable, ``(model, T_cam_model,
intrinsics) -> (H, W) uint8 0/1``, so the moderngl renderer of ``extractor.render`` can replace
:func:`render_mask` without touching the tracker or the registration.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from extractor.vision.camera import Intrinsics

_SHIFT = 4  # fillConvexPoly sub-pixel bits: vertices at 1/16 pixel
_NEAR = 1e-6


@dataclass(frozen=True, eq=False)
class MeshPart:
    name: str
    vertices: np.ndarray  # (N, 3) float64, model frame
    faces: np.ndarray  # (M, 3) int64


@dataclass(eq=False)
class RigidModel:
    """Parts of one rigid object. Derived arrays are computed once and cached on the object."""

    parts: tuple[MeshPart, ...]
    name: str = "model"
    _cache: dict[str, object] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("a rigid model needs at least one mesh")
        for p in self.parts:
            if len(p.faces) == 0 or not np.isfinite(p.vertices).all():
                raise ValueError(f"mesh {p.name!r} is empty or has non-finite vertices")

    @classmethod
    def from_arrays(cls, vertices: np.ndarray, faces: np.ndarray, name: str = "model"
                    ) -> RigidModel:
        return cls((MeshPart(name, np.asarray(vertices, np.float64),
                             np.asarray(faces, np.int64)),), name)

    def subset(self, part_names: Sequence[str], name: str | None = None) -> RigidModel:
        """The model made of the named parts only (a tracking hypothesis)."""
        wanted = set(part_names)
        parts = tuple(p for p in self.parts if p.name in wanted)
        return RigidModel(parts, name or "+".join(p.name for p in parts))

    def without(self, part_name: str) -> RigidModel:
        return self.subset([p.name for p in self.parts if p.name != part_name],
                           f"{self.name}-{part_name}")

    @functools.cached_property
    def vertices(self) -> np.ndarray:
        return np.concatenate([p.vertices for p in self.parts]).astype(np.float64)

    @functools.cached_property
    def faces(self) -> np.ndarray:
        out, base = [], 0
        for p in self.parts:
            out.append(p.faces + base)
            base += len(p.vertices)
        return np.concatenate(out).astype(np.int64)

    @functools.cached_property
    def face_part(self) -> np.ndarray:
        """Part index of every face."""
        return np.concatenate([np.full(len(p.faces), i) for i, p in enumerate(self.parts)])

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        v = self.vertices[self.faces]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.where(length > 0, n / np.maximum(length, 1e-300), 0.0)

    @functools.cached_property
    def bounds(self) -> np.ndarray:
        return np.stack([self.vertices.min(0), self.vertices.max(0)])

    @property
    def centre(self) -> np.ndarray:
        return self.bounds.mean(0)

    @property
    def diameter(self) -> float:
        """Bounding-box diagonal, the object's size for relative errors and step scaling."""
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))

    @functools.cached_property
    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unique edges (E, 2), their two faces (E, 2; -1 for a border) per part."""
        f = self.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        fid = np.tile(np.arange(len(f)), 3)
        e_sorted = np.sort(e, axis=1)
        key = e_sorted[:, 0] * (len(self.vertices) + 1) + e_sorted[:, 1]
        order = np.argsort(key, kind="stable")
        key, e_sorted, fid = key[order], e_sorted[order], fid[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        uniq = e_sorted[starts]
        f0 = fid[starts]
        # the second face of an edge is the next entry with the same key, if any
        nxt = np.minimum(starts + 1, len(key) - 1)
        has2 = (nxt != starts) & (key[nxt] == key[starts])
        f1 = np.where(has2, fid[nxt], -1)
        return uniq, np.stack([f0, f1], 1), self.face_part[f0]


MaskRenderer = Callable[[RigidModel, np.ndarray, Intrinsics], np.ndarray]


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def project(k: Intrinsics, points_cam: np.ndarray) -> np.ndarray:
    z = np.maximum(points_cam[:, 2], _NEAR)
    return np.stack([k.fx * points_cam[:, 0] / z + k.cx, k.fy * points_cam[:, 1] / z + k.cy], 1)


def _front_facing(model: RigidModel, T_cam_model: np.ndarray) -> np.ndarray:
    cam_in_model = -T_cam_model[:3, :3].T @ T_cam_model[:3, 3]
    v0 = model.vertices[model.faces[:, 0]]
    return np.einsum("ij,ij->i", model.face_normals, cam_in_model - v0) > 0


def _fill(img: np.ndarray, tri_px: np.ndarray, value: int | tuple[int, ...]) -> None:
    pts = np.round(tri_px * (1 << _SHIFT)).astype(np.int32)
    for j in range(len(pts)):
        cv2.fillConvexPoly(img, pts[j], value, cv2.LINE_8, _SHIFT)


def render_mask(model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics,
                cull_back_faces: bool = True) -> np.ndarray:
    """(H, W) uint8 silhouette, 1 on the model. Back faces are culled (closed meshes)."""
    mask = np.zeros((k.height, k.width), np.uint8)
    pc = transform(T_cam_model, model.vertices)
    faces = model.faces
    if cull_back_faces:
        faces = faces[_front_facing(model, T_cam_model)]
    faces = faces[(pc[faces, 2] > _NEAR).all(1)]
    if len(faces) == 0:
        return mask
    uv = project(k, pc)
    tri = uv[faces]
    lo, hi = tri.min(1), tri.max(1)
    on_screen = (hi[:, 0] >= -1) & (lo[:, 0] <= k.width) & (hi[:, 1] >= -1) & (lo[:, 1] <= k.height)
    tri = np.clip(tri[on_screen], -4 * k.width, 4 * k.width)
    _fill(mask, tri, 1)
    return mask


def render_colour(model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics,
                  face_colours_bgr: np.ndarray, background: np.ndarray | None = None,
                  ambient: float = 0.35) -> np.ndarray:
    """Lambert-shaded colour render (light at the camera), painter's order, uint8 BGR.

    Like every fill here it covers each pixel a triangle edge touches (about half a pixel
    more than the exact projection on each side): render at 2x and area-downsample when the
    image is ground truth for pose accuracy.
    """
    img = (np.zeros((k.height, k.width, 3), np.uint8) if background is None
           else background.copy())
    pc = transform(T_cam_model, model.vertices)
    front = _front_facing(model, T_cam_model) & (pc[model.faces, 2] > _NEAR).all(1)
    idx = np.flatnonzero(front)
    depth = pc[model.faces[idx], 2].mean(1)
    idx = idx[np.argsort(-depth)]  # far first
    n_cam = model.face_normals[idx] @ T_cam_model[:3, :3].T
    centres = pc[model.faces[idx]].mean(1)
    view = -centres / np.linalg.norm(centres, axis=1, keepdims=True)
    shade = ambient + (1 - ambient) * np.clip(np.einsum("ij,ij->i", n_cam, view), 0, 1)
    cols = np.clip(face_colours_bgr[idx] * shade[:, None], 0, 255)
    uv = project(k, pc)
    pts = np.round(uv[model.faces[idx]] * (1 << _SHIFT)).astype(np.int32)
    for p, c in zip(pts, cols, strict=True):
        cv2.fillConvexPoly(img, p, tuple(float(x) for x in c), cv2.LINE_AA, _SHIFT)
    return img


def render_part_ids(model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics) -> np.ndarray:
    """(H, W) int32 image of part index + 1 (0 = background), painter's order per face."""
    img = np.zeros((k.height, k.width), np.int32)
    pc = transform(T_cam_model, model.vertices)
    front = _front_facing(model, T_cam_model) & (pc[model.faces, 2] > _NEAR).all(1)
    idx = np.flatnonzero(front)
    idx = idx[np.argsort(-pc[model.faces[idx], 2].mean(1))]
    uv = project(k, pc)
    pts = np.round(uv[model.faces[idx]] * (1 << _SHIFT)).astype(np.int32)
    for p, part in zip(pts, model.face_part[idx], strict=True):
        cv2.fillConvexPoly(img, p, int(part) + 1, cv2.LINE_8, _SHIFT)
    return img


@dataclass(frozen=True)
class ContourSamples:
    """Points on the projected outer contour: model-frame 3D points and 2D outward normals."""

    points_model: np.ndarray  # (N, 3)
    centres_px: np.ndarray  # (N, 2) projection at the pose they were sampled at
    normals_px: np.ndarray  # (N, 2) unit, pointing from the object into the background
    mask: np.ndarray  # the silhouette they were checked against
    # (N,) how far the silhouette runs on unbroken on both sides of each point along its
    # normal, the shorter side, in pixels (capped at CONTINUOUS_CAP_PX); None: not known
    continuous_px: np.ndarray | None = None


def sample_contour(model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics, n_points: int,
                   renderer: MaskRenderer = render_mask, mask: np.ndarray | None = None,
                   rng_offset: float = 0.5) -> ContourSamples:
    """About ``n_points`` samples spread evenly along the silhouette's outer contour.

    Candidates lie on silhouette edges (one adjacent face towards the camera, one away, or a
    mesh border), spaced evenly by projected length; a candidate is kept when the silhouette
    mask is empty just outside it and full just inside, which removes edges hidden behind
    other parts and edges inside the silhouette.
    """
    if mask is None:
        mask = renderer(model, T_cam_model, k)
    edges, ef, _ = model.edges
    front = _front_facing(model, T_cam_model)
    f0 = front[ef[:, 0]]
    f1 = np.where(ef[:, 1] >= 0, front[np.maximum(ef[:, 1], 0)], ~f0)
    sil = edges[f0 != f1]
    empty = ContourSamples(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 2)), mask,
                           np.zeros(0))
    if len(sil) == 0:
        return empty
    pc = transform(T_cam_model, model.vertices)
    a, b = pc[sil[:, 0]], pc[sil[:, 1]]
    ok = (a[:, 2] > _NEAR) & (b[:, 2] > _NEAR)
    sil, a, b = sil[ok], a[ok], b[ok]
    if len(sil) == 0:
        return empty
    ua, ub = project(k, a), project(k, b)
    seg = np.linalg.norm(ub - ua, axis=1)
    cum = np.cumsum(seg)
    total = float(cum[-1])
    if total <= 1e-9:
        return empty
    # candidates on edges hidden behind other parts are dropped below; in many-part models
    # most silhouette edges are hidden, so a second pass spreads proportionally more
    kept = _contour_candidates(model, sil, ua, ub, seg, cum, total, mask, 3 * n_points,
                               rng_offset)
    if len(kept[0]) < 0.8 * n_points:
        factor = 1.3 * n_points / max(len(kept[0]), 1)
        kept = _contour_candidates(model, sil, ua, ub, seg, cum, total, mask,
                                   int(min(60, 3 * factor) * n_points), rng_offset)
    p_model, uv, n = kept
    idx: np.ndarray = np.arange(len(p_model))
    if len(idx) > n_points:
        idx = idx[np.linspace(0, len(idx) - 1, n_points).round().astype(np.int64)]
    return ContourSamples(p_model[idx], uv[idx], n[idx], mask,
                          continuous_px(mask, uv[idx], n[idx]))


CONTINUOUS_CAP_PX = 32


def continuous_px(mask: np.ndarray, uv: np.ndarray, normals: np.ndarray,
                  cap_px: int = CONTINUOUS_CAP_PX) -> np.ndarray:
    """Per contour point, how many pixels the silhouette ``mask`` stays full inward and
    empty outward along the point's normal without a break, the shorter of the two (at most
    ``cap_px``; off the image counts as empty). A correspondence line is a step model: one
    crossing, object on one side, background on the other. Where the object is thin (a
    spoiler, a strut) or a gap is narrow, a line longer than the run sees the far side's
    colours as well, and at coarse scales those pull the contour onto the wrong edge (the
    continuous distance of SRT3D / ICG's region modality)."""
    if len(uv) == 0:
        return np.zeros(0)
    steps = np.arange(1, cap_px + 1, dtype=np.float64)
    # inward (-normal) then outward (+normal), every step of every point in one lookup
    offsets = np.concatenate([-steps, steps])
    full = _mask_at(mask, uv[:, None, :] + offsets[None, :, None] * normals[:, None, :])
    broken = np.concatenate([~full[:, :cap_px], full[:, cap_px:]], 1).reshape(-1, 2, cap_px)
    # the first break (the first sample may sit on the contour's own pixel: skip it)
    broken[:, :, 0] = False
    first = np.where(broken.any(2), broken.argmax(2), cap_px)
    return first.min(1).astype(np.float64)


def _mask_at(mask: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether ``mask`` is set at the nearest pixel of each point (..., 2) in x, y; off the
    image: not set."""
    h, w = mask.shape
    x = np.round(points[..., 0]).astype(np.int64)
    y = np.round(points[..., 1]).astype(np.int64)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    full = np.zeros(x.shape, bool)
    full[inside] = mask[y[inside], x[inside]] > 0
    return full


def _contour_candidates(model: RigidModel, sil: np.ndarray, ua: np.ndarray, ub: np.ndarray,
                        seg: np.ndarray, cum: np.ndarray, total: float, mask: np.ndarray,
                        n_cand: int, rng_offset: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # (per candidate the same arithmetic as ever; both mask probes go through one lookup
    # and the 3D points are interpolated for the kept candidates only: this runs at every
    # Newton step of the tracker)
    s = (np.arange(n_cand) + rng_offset) * (total / n_cand)
    e = np.minimum(np.searchsorted(cum, s), len(seg) - 1)
    seg_e = seg[e]
    t = np.clip((s - (cum[e] - seg_e)) / np.maximum(seg_e, 1e-12), 0.0, 1.0)
    ua_e = ua[e]
    duv = ub[e] - ua_e
    uv = ua_e + t[:, None] * duv
    d = duv / np.maximum(seg_e, 1e-12)[:, None]
    n = np.stack([d[:, 1], -d[:, 0]], 1)

    h, w = mask.shape
    delta = 2.0
    full = _mask_at(mask, np.concatenate([uv + delta * n, uv - delta * n]))
    plus, minus = full[:n_cand], full[n_cand:]
    keep = plus != minus
    keep &= (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    ek, tk = e[keep], t[keep]
    va, vb = model.vertices[sil[ek, 0]], model.vertices[sil[ek, 1]]
    p_model = va + tk[:, None] * (vb - va)
    nk = n[keep]
    nk = np.where((plus & ~minus)[keep][:, None], -nk, nk)
    return p_model, uv[keep], nk


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """T_cam_world for a camera at ``eye`` looking at ``target`` (OpenCV axes: y down)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0]))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly evenly spread unit vectors (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = math.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a > 0, b > 0
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


class ModelLoadError(ValueError):
    """The model file cannot be loaded as meshes (one-line message)."""


def _part_from_trimesh(name: str, mesh: object) -> MeshPart:
    import trimesh

    assert isinstance(mesh, trimesh.Trimesh)
    mesh = mesh.copy()
    # Silhouette edges and back-face culling need outward, consistent winding; CAD exports
    # (the OpenCV box.ply among them) often mix orientations.
    trimesh.repair.fix_normals(mesh)
    return MeshPart(name, np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64))


def rigid_model_from_parts(parts: Sequence[object], name: str = "model") -> RigidModel:
    """A RigidModel from records with ``id`` (or ``name``) and a trimesh ``mesh`` attribute,
    such as the parts of ``extractor.geometry.AssemblyModel`` (ids and units kept)."""
    out = []
    for i, part in enumerate(parts):
        pid = str(getattr(part, "id", getattr(part, "name", f"part{i}")))
        out.append(_part_from_trimesh(pid, getattr(part, "mesh")))  # noqa: B009
    return RigidModel(tuple(out), name)


def load_rigid_model(path: str | object, max_faces: int = 2_000_000) -> RigidModel:
    """A PLY/OBJ/STL/GLB file, or a folder of part files, as one rigid model.

    A file is read by trimesh in its own units (one part per mesh of a scene). A folder goes
    through ``extractor.geometry.load_model``, so parts get the geometry code's ids, and its
    vertices are in metres as that loader returns them.
    """
    from pathlib import Path

    import trimesh

    p = Path(str(path))
    if not p.exists():
        raise ModelLoadError(f"model {p} does not exist")
    parts: list[MeshPart] = []
    if p.is_dir():
        try:
            from extractor.geometry import load_model
        except ImportError:
            raise ModelLoadError(f"model folder {p} needs extractor.geometry") from None
        try:
            loaded = load_model(p)
        except ValueError as exc:
            raise ModelLoadError(str(exc)) from None
        model = rigid_model_from_parts(loaded.parts, p.name)
        parts = list(model.parts)
    else:
        try:
            scene = trimesh.load(str(p), force="scene")
        except Exception as exc:  # trimesh raises many types for malformed files
            raise ModelLoadError(f"cannot load model {p}: {exc}") from None
        geoms = scene.dump() if hasattr(scene, "dump") else [scene]
        for i, g in enumerate(geoms):
            if isinstance(g, trimesh.Trimesh) and len(g.faces):
                parts.append(_part_from_trimesh(str(g.metadata.get("name", f"part{i}")), g))
    if not parts:
        raise ModelLoadError(f"model {p} holds no triangle mesh")
    if sum(len(q.faces) for q in parts) > max_faces:
        raise ModelLoadError(f"model {p} has more than {max_faces} faces")
    try:
        return RigidModel(tuple(parts), p.stem)
    except ValueError as exc:
        raise ModelLoadError(f"model {p}: {exc}") from None


class GLMaskRenderer:
    """A :data:`MaskRenderer` on the moderngl renderer of ``extractor.render`` (EGL, llvmpipe).

    One ``PartRenderer`` per (model, image size) is built on first use and kept, so hand the
    same RigidModel objects in every frame. Measured on the 2-core llvmpipe machine it is NOT
    faster (car, 15k faces: ~50 ms vs ~58 ms software; box: 13 ms vs 0.2 ms, readback bound),
    so the software fill stays the default; this exists for machines with a real GPU and to
    check the two paths against each other (the software fill is ~1-2 % larger: it covers
    every pixel an edge touches).
    """

    def __init__(self, ctx: object) -> None:
        self.ctx = ctx
        self._renderers: dict[tuple[int, int, int], tuple[RigidModel, object]] = {}

    def __call__(self, model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics) -> np.ndarray:
        from extractor.render import MeshPart as GLPart
        from extractor.render import PartRenderer

        key = (id(model), k.width, k.height)
        hit = self._renderers.get(key)
        if hit is None or hit[0] is not model:
            parts = [GLPart(p.vertices, p.faces, name=p.name, closed=True) for p in model.parts]
            hit = (model, PartRenderer(self.ctx, parts, k.width, k.height))  # type: ignore[arg-type]
            self._renderers[key] = hit
        renderer = hit[1]
        d = model.diameter
        renderer.draw(k, T_cam_model, near_m=1e-3 * d, far_m=1e4 * d)  # type: ignore[attr-defined]
        out = renderer.read(color=False, depth=False, index=True)  # type: ignore[attr-defined]
        return (out.part_index >= 0).astype(np.uint8)

    def release(self) -> None:
        for _, r in self._renderers.values():
            r.release()  # type: ignore[attr-defined]
        self._renderers.clear()


_ATLAS_VERT = """
#version 330
uniform mat4 u_mvp;
in vec3 in_pos;
void main() { gl_Position = u_mvp * vec4(in_pos, 1.0); }
"""
_ATLAS_FRAG = """
#version 330
out float f_mask;
void main() { f_mask = 1.0; }
"""


class AtlasMaskRenderer:
    """Many silhouettes drawn as tiles of one GL framebuffer and read back once per filled
    atlas.

    On llvmpipe most of a mask's cost is the read-back's synchronisation, not the drawing:
    a 160 px view costs ~0.5 ms as its own render + read (a 640x360 one ~1 ms) and a small
    fraction of that as one tile of an atlas. Rasterised like the pipeline's GL masks (no
    culling, the same pixel-centre projection and near / far planes), so a tile matches the
    per-view render up to the odd edge pixel (the tile offset changes float rounding).
    Meshes are uploaded once per part and kept until :meth:`release`.
    """

    def __init__(self, ctx: object, max_side_px: int = 4096) -> None:
        import moderngl

        assert isinstance(ctx, moderngl.Context)
        self.ctx = ctx
        self.side = min(max_side_px, int(ctx.info.get("GL_MAX_RENDERBUFFER_SIZE", max_side_px)),
                        int(ctx.info.get("GL_MAX_VIEWPORT_DIMS", (max_side_px,))[0]))
        self.prog = ctx.program(vertex_shader=_ATLAS_VERT, fragment_shader=_ATLAS_FRAG)
        self.color = ctx.renderbuffer((self.side, self.side), 1, dtype="f1")
        self.fbo = ctx.framebuffer([self.color])
        # id(part) -> (part, vbo, vao, diameter); the part is kept so its id stays unique
        self._meshes: dict[int, tuple[MeshPart, object, object, float]] = {}

    def fits(self, k: Intrinsics) -> bool:
        return k.width <= self.side and k.height <= self.side

    def _mesh(self, part: MeshPart) -> tuple[object, float]:
        hit = self._meshes.get(id(part))
        if hit is None or hit[0] is not part:
            tri = part.vertices[part.faces].reshape(-1, 3).astype(np.float32)
            vbo = self.ctx.buffer(tri.tobytes())
            vao = self.ctx.vertex_array(self.prog, [(vbo, "3f", "in_pos")])
            diam = max(float(np.linalg.norm(np.ptp(part.vertices, 0))), 1e-6)
            hit = (part, vbo, vao, diam)
            self._meshes[id(part)] = hit
        return hit[2], hit[3]

    def render(self, parts: Sequence[MeshPart], poses: Sequence[np.ndarray], k: Intrinsics,
               union: bool = False) -> np.ndarray:
        """(len(poses), len(parts), H, W) uint8 0/1: every part alone at every pose; with
        ``union``, (len(poses), H, W): all the parts together (a model's silhouette)."""
        import moderngl

        from extractor.render.projection import opengl_projection

        w, h = k.width, k.height
        if not self.fits(k):
            raise ValueError(f"{w}x{h} views do not fit a {self.side} px atlas")
        cols, rows = self.side // w, self.side // h
        per_atlas = cols * rows
        groups = [list(range(len(parts)))] if union else [[i] for i in range(len(parts))]
        out = np.zeros((len(poses), len(groups), h, w), np.uint8)
        jobs = [(v, g) for v in range(len(poses)) for g in range(len(groups))]
        meshes = []
        for part in parts:
            vao, diam = self._mesh(part)
            # the near / far planes of the pipeline's mask renderer (extractor.pipeline)
            meshes.append((vao, opengl_projection(k, 1e-3 * diam, 1e3 * diam + 10)))
        previous = self.ctx.fbo
        try:
            self.fbo.use()
            self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            mvp_u = self.prog["u_mvp"]
            for start in range(0, len(jobs), per_atlas):
                batch = jobs[start:start + per_atlas]
                used_cols = min(cols, len(batch))
                used_rows = (len(batch) + cols - 1) // cols
                # clear only what this batch uses (a full 4096 px clear costs milliseconds)
                self.ctx.viewport = (0, 0, self.side, self.side)
                self.ctx.scissor = (0, 0, used_cols * w, used_rows * h)
                self.fbo.clear(0.0)
                for i, (v, g) in enumerate(batch):
                    x0, y0 = (i % cols) * w, (i // cols) * h
                    self.ctx.viewport = (x0, y0, w, h)
                    self.ctx.scissor = (x0, y0, w, h)  # no spill into the neighbours
                    T = np.asarray(poses[v], np.float64)
                    for p in groups[g]:
                        vao, proj = meshes[p]
                        mvp_u.write((proj @ T).T.astype("f4").tobytes())  # type: ignore[union-attr]
                        vao.render(moderngl.TRIANGLES)  # type: ignore[attr-defined]
                raw = self.fbo.read(viewport=(0, 0, used_cols * w, used_rows * h),
                                    components=1, dtype="f1")
                img = np.frombuffer(raw, np.uint8).reshape(used_rows * h, used_cols * w) > 127
                tiles = img.reshape(used_rows, h, used_cols, w).transpose(0, 2, 1, 3).reshape(
                    used_rows * used_cols, h, w)
                for i, (v, g) in enumerate(batch):
                    out[v, g] = tiles[i]
        finally:
            self.ctx.scissor = None
            (previous or self.ctx.detect_framebuffer(0)).use()
        return out[:, 0] if union else out

    def __call__(self, model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics) -> np.ndarray:
        """A :data:`MaskRenderer`: one pose, drawn over its projected rectangle only (frames
        larger than the atlas go to :func:`render_mask`)."""
        if not self.fits(k):
            return render_mask(model, T_cam_model, k)
        return self.render_models(model.parts, [T_cam_model], k)[0]

    def render_models(self, parts: Sequence[MeshPart], poses: Sequence[np.ndarray],
                      k: Intrinsics, margin_px: int = 3) -> list[np.ndarray]:
        """(H, W) uint8 0/1 silhouettes of all ``parts`` together at each pose.

        Only the rectangle around each pose's projected vertices is drawn (shelf-packed as
        tiles; the object is usually a small share of the frame, and drawing, clearing and
        reading back cost per pixel), then pasted into an empty frame.
        """
        import moderngl

        from extractor.render.projection import opengl_projection

        verts = np.concatenate([p.vertices for p in parts])
        boxes: list[tuple[int, int, int, int]] = []
        for T in poses:
            pc = transform(np.asarray(T, np.float64), verts)
            if (pc[:, 2] <= _NEAR).any():
                boxes.append((0, 0, k.width, k.height))  # crosses the camera plane: all of it
                continue
            uv = project(k, pc)
            lo = np.floor(uv.min(0)).astype(np.int64) - margin_px
            hi = np.ceil(uv.max(0)).astype(np.int64) + margin_px + 1
            x0, y0 = max(0, int(lo[0])), max(0, int(lo[1]))
            x1, y1 = min(k.width, int(hi[0])), min(k.height, int(hi[1]))
            boxes.append((x0, y0, max(0, x1 - x0), max(0, y1 - y0)))
        out = [np.zeros((k.height, k.width), np.uint8) for _ in poses]
        meshes = [self._mesh(p) for p in parts]
        # shelf packing: left to right in rows as tall as their tallest tile
        placed: list[list[tuple[int, int, int]]] = [[]]  # per atlas: (pose, ax, ay)
        ax = ay = row_h = 0
        for i, (_, _, w, h) in enumerate(boxes):
            if w == 0 or h == 0:
                continue
            if ax + w > self.side:
                ax, ay, row_h = 0, ay + row_h, 0
            if ay + h > self.side:
                placed.append([])
                ax = ay = row_h = 0
            placed[-1].append((i, ax, ay))
            ax += w
            row_h = max(row_h, h)
        previous = self.ctx.fbo
        try:
            self.fbo.use()
            self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            mvp_u = self.prog["u_mvp"]
            for batch in placed:
                if not batch:
                    continue
                used_w = max(ax_ + boxes[i][2] for i, ax_, _ in batch)
                used_h = max(ay_ + boxes[i][3] for i, _, ay_ in batch)
                self.ctx.viewport = (0, 0, self.side, self.side)
                self.ctx.scissor = (0, 0, used_w, used_h)
                self.fbo.clear(0.0)
                for i, ax_, ay_ in batch:
                    x0, y0, w, h = boxes[i]
                    crop = Intrinsics(k.fx, k.fy, k.cx - x0, k.cy - y0, w, h)
                    self.ctx.viewport = (ax_, ay_, w, h)
                    self.ctx.scissor = (ax_, ay_, w, h)
                    T = np.asarray(poses[i], np.float64)
                    for vao, diam in meshes:
                        # the near / far planes of the pipeline's mask renderer
                        proj = opengl_projection(crop, 1e-3 * diam, 1e3 * diam + 10)
                        mvp_u.write((proj @ T).T.astype("f4").tobytes())  # type: ignore[union-attr]
                        vao.render(moderngl.TRIANGLES)  # type: ignore[attr-defined]
                raw = self.fbo.read(viewport=(0, 0, used_w, used_h), components=1, dtype="f1")
                img = np.frombuffer(raw, np.uint8).reshape(used_h, used_w)
                for i, ax_, ay_ in batch:
                    x0, y0, w, h = boxes[i]
                    out[i][y0:y0 + h, x0:x0 + w] = img[ay_:ay_ + h, ax_:ax_ + w] > 127
        finally:
            self.ctx.scissor = None
            (previous or self.ctx.detect_framebuffer(0)).use()
        return out

    def release(self) -> None:
        if self.ctx.fbo is self.fbo:
            self.ctx.detect_framebuffer(0).use()
        for _, vbo, vao, _ in self._meshes.values():
            vao.release()  # type: ignore[attr-defined]
            vbo.release()  # type: ignore[attr-defined]
        self._meshes.clear()
        for o in (self.fbo, self.color, self.prog):
            o.release()
