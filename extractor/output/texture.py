"""Texture the model with the video's own colours.

Each part gets an atlas (xatlas unwraps it, in a child process that is killed if it
hangs: uv_charts.py; trimesh's UV convention, v up). Every atlas texel knows the surface
point and normal it stands for. Each tracked frame then votes for the colour of the texels it
sees: a texel counts in a frame when it projects inside the image, is not under a hand or
tool, and survives a depth test against a render of all parts present (so a part hidden
behind another never takes the other's colour). Votes are weighted by how squarely the camera
sees the surface (cos^2 of the view angle) and blended over many frames. Texels no frame saw
are inpainted from their neighbours in the atlas (cv2.inpaint, Telea), and a part no frame
saw keeps its base colour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from extractor.output.uv_charts import parametrize
from extractor.render.projection import IntrinsicsLike

MIN_COS = 0.15  # grazing views smear texels across the surface: ignore them
PNG_COMPRESS_LEVEL = 4


@dataclass
class UnwrappedPart:
    """A part in the model frame with its atlas parametrisation and texel samples."""

    name: str
    vertices: np.ndarray  # (V, 3), model frame, metres
    faces: np.ndarray  # (F, 3)
    uv: np.ndarray  # (V, 2), trimesh convention (v up)
    base_rgb: tuple[float, float, float]
    size_px: int
    texel_rc: np.ndarray  # (N, 2) row, col of texels covered by a chart
    texel_pos: np.ndarray  # (N, 3) model-frame surface point of each texel
    texel_normal: np.ndarray  # (N, 3) unit normal

    def to_trimesh(self, texture_rgb: np.ndarray) -> trimesh.Trimesh:
        from PIL import Image

        image = Image.fromarray(texture_rgb)
        # trimesh writes the atlas as PNG through PIL; at zlib level 4 (PIL's documented
        # per-image encoderinfo) it encodes ~3x faster than the default 6, and smaller: our
        # video-coloured atlases favour level 4's match strategy (measured on baked atlases)
        image.encoderinfo = {"compress_level": PNG_COMPRESS_LEVEL}
        material = trimesh.visual.material.PBRMaterial(
            baseColorTexture=image, metallicFactor=0.0,
            roughnessFactor=0.8, name=self.name)
        visual = trimesh.visual.TextureVisuals(uv=self.uv, material=material)
        return trimesh.Trimesh(self.vertices, self.faces, visual=visual, process=False)


def unwrap_part(name: str, mesh: trimesh.Trimesh, base_rgb: tuple[float, float, float],
                size_px: int = 256) -> UnwrappedPart:
    """UV-unwrap ``mesh`` with xatlas and sample one surface point per covered texel."""
    vmap, faces, uv = parametrize(np.asarray(mesh.vertices, np.float32),
                                  np.asarray(mesh.faces, np.uint32))
    verts = np.asarray(mesh.vertices, np.float64)[vmap]
    faces = faces.astype(np.int64)
    s = size_px
    # Rasterise face indices in atlas space (image row 0 = v 1).
    px = np.stack([uv[:, 0] * s - 0.5, (1.0 - uv[:, 1]) * s - 0.5], 1)
    face_px = px[faces]  # (F, 3, 2)
    corners = np.round(face_px * 16).astype(np.int32)  # 4 bits of sub-pixel precision
    face_img = np.full((s, s), -1, np.int32)
    for f in range(len(faces)):
        cv2.fillConvexPoly(face_img, corners[f], f, lineType=cv2.LINE_8, shift=4)
    rows, cols = np.nonzero(face_img >= 0)
    fidx = face_img[rows, cols]
    # Barycentric coordinates of each texel centre: the per-face terms once per face, the
    # per-texel ones written out component by component (no reductions over tiny axes).
    a = face_px[:, 0]
    e0, e1 = face_px[:, 1] - a, face_px[:, 2] - a
    d00 = e0[:, 0] * e0[:, 0] + e0[:, 1] * e0[:, 1]
    d01 = e0[:, 0] * e1[:, 0] + e0[:, 1] * e1[:, 1]
    d11 = e1[:, 0] * e1[:, 0] + e1[:, 1] * e1[:, 1]
    den = d00 * d11 - d01 * d01
    den[np.abs(den) < 1e-12] = 1e-12
    ax, ay = a[fidx, 0], a[fidx, 1]
    v2x, v2y = cols - ax.astype(np.float64), rows - ay.astype(np.float64)
    d20 = v2x * e0[fidx, 0] + v2y * e0[fidx, 1]
    d21 = v2x * e1[fidx, 0] + v2y * e1[fidx, 1]
    f00, f01, f11, fden = d00[fidx], d01[fidx], d11[fidx], den[fidx]
    w1 = np.clip((f11 * d20 - f01 * d21) / fden, 0, 1)
    w2 = np.clip((f00 * d21 - f01 * d20) / fden, 0, 1)
    w0 = np.clip(1 - w1 - w2, 0, 1)
    # A texel centre just outside its face's uv triangle (the raster covers edge pixels)
    # clips to w1 + w2 > 1; renormalised, its point stays on the face instead of off the
    # surface (on a 64 px icosphere atlas 11 % of the texels were up to 19 % of the radius out)
    w_sum = w0 + w1 + w2
    w0, w1, w2 = w0 / w_sum, w1 / w_sum, w2 / w_sum
    tri = verts[faces]  # (F, 3, 3)
    pos = (w0[:, None] * tri[fidx, 0] + w1[:, None] * tri[fidx, 1]
           + w2[:, None] * tri[fidx, 2])
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-12)
    fn = fn[fidx]
    return UnwrappedPart(name=name, vertices=verts, faces=faces, uv=uv.astype(np.float64),
                         base_rgb=base_rgb, size_px=s, texel_rc=np.stack([rows, cols], 1),
                         texel_pos=pos, texel_normal=fn)


class TextureBaker:
    """Accumulates colour votes from tracked frames; ``finish`` returns one atlas per part."""

    def __init__(self, parts: Sequence[UnwrappedPart]) -> None:
        self.parts = list(parts)
        self._acc = [np.zeros((len(p.texel_pos), 3)) for p in self.parts]
        self._w = [np.zeros(len(p.texel_pos)) for p in self.parts]
        # Per-texel constants, coordinates as rows: every view is then a few element-wise
        # passes, with no BLAS call (whose worker threads spin and compete with the main
        # thread on a busy two-core machine: a (N, 3) @ (3, 3) took 10x its quiet time).
        self._pos = [np.ascontiguousarray(p.texel_pos.T, np.float64) for p in self.parts]
        self._nrm = [np.ascontiguousarray(p.texel_normal.T, np.float64) for p in self.parts]
        self._n_dot_p = [(n * q).sum(0) for n, q in zip(self._nrm, self._pos, strict=True)]
        self._p_sq = [(q * q).sum(0) for q in self._pos]
        self.views = 0

    def add_view(self, rgb: np.ndarray, k: IntrinsicsLike, T_cam_model: np.ndarray,
                 depth_m: np.ndarray, exclude: np.ndarray | None = None,
                 present: Sequence[bool] | None = None, depth_tol_m: float = 0.004,
                 part_index: np.ndarray | None = None) -> None:
        """One frame: ``rgb`` (H, W, 3) uint8, ``depth_m`` the render of every present part at
        this pose (0 = empty), ``exclude`` the hand-and-tool mask, ``present`` per part.
        ``part_index`` (H, W) int, the same render's part at each pixel (-1 = none; part i
        is this baker's i-th): a texel takes a pixel's colour only where its own part is
        the one in front. The depth test alone lets a texel within its tolerance behind
        another part's surface (a screw head under a shell, a bumper's edge tucked under
        it) take that surface's colour."""
        h, w = depth_m.shape
        R = np.asarray(T_cam_model[:3, :3], np.float64)
        t = np.asarray(T_cam_model[:3, 3], np.float64)
        e = [float(x) for x in -R.T @ t]  # the camera centre in the model frame
        e_sq = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
        min_cos_sq = MIN_COS * MIN_COS
        colours = rgb.reshape(-1, 3)
        depth = depth_m.reshape(-1)
        excl = None if exclude is None else np.asarray(exclude, bool).reshape(-1)
        owner = None if part_index is None else np.asarray(part_index).reshape(-1)
        for i in range(len(self.parts)):
            if present is not None and not present[i]:
                continue
            pos, nrm = self._pos[i], self._nrm[i]
            # The view angle first, in the model frame: cos = |n . (e - p)| / |e - p|, the
            # cosine the camera sees (abs: meshes may be wound either way). Expanded with the
            # constants n.p and |p|^2 and compared squared, it is cheap for every texel, and
            # it drops the back half of each part before the projection.
            facing = nrm[0] * e[0]
            facing += nrm[1] * e[1]
            facing += nrm[2] * e[2]
            facing -= self._n_dot_p[i]
            pe = pos[0] * e[0]
            pe += pos[1] * e[1]
            pe += pos[2] * e[2]
            dist_sq = self._p_sq[i] - 2.0 * pe
            dist_sq += e_sq
            idx = np.flatnonzero(facing * facing > min_cos_sq * dist_sq)
            if idx.size == 0:
                continue
            cos = np.abs(facing[idx]) / np.sqrt(np.maximum(dist_sq[idx], 1e-24))
            px, py, pz = pos[:, idx]
            x = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz + t[0]
            y = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz + t[1]
            z = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz + t[2]
            front = z > 1e-6
            zs = np.where(front, z, 1.0)
            ui = np.round(k.fx * x / zs + k.cx).astype(np.int64)
            vi = np.round(k.fy * y / zs + k.cy).astype(np.int64)
            ok = front & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
            lin = vi[ok] * w + ui[ok]
            sel, z, cos = np.flatnonzero(ok), z[ok], cos[ok]
            d = depth[lin]
            keep = (d > 0) & (np.abs(d - z) < depth_tol_m + 0.01 * z)
            if excl is not None:
                keep &= ~excl[lin]
            if owner is not None:
                keep &= owner[lin] == i
            lin, cos = lin[keep], cos[keep]
            idx = idx[sel[keep]]
            weight = cos * cos
            self._acc[i][idx] += colours[lin] * weight[:, None]
            self._w[i][idx] += weight
        self.views += 1

    def coverage(self) -> list[float]:
        """Share of each part's texels seen by at least one frame."""
        return [float((w > 0).mean()) if len(w) else 0.0 for w in self._w]

    def finish(self) -> list[np.ndarray]:
        """One (S, S, 3) uint8 RGB atlas per part, holes inpainted."""
        out: list[np.ndarray] = []
        for part, acc, w in zip(self.parts, self._acc, self._w, strict=True):
            s = part.size_px
            tex = np.zeros((s, s, 3), np.uint8)
            seen = w > 0
            if not seen.any():
                tex[:] = np.round(np.asarray(part.base_rgb) * 255).astype(np.uint8)
                out.append(tex)
                continue
            r, c = part.texel_rc[:, 0], part.texel_rc[:, 1]
            col = np.clip(acc[seen] / w[seen, None], 0, 255)
            tex[r[seen], c[seen]] = np.round(col).astype(np.uint8)
            known = np.zeros((s, s), np.uint8)
            known[r[seen], c[seen]] = 1
            # Inpaint everything not seen: unseen texels inside charts, and the gutter around
            # the charts so texture filtering at chart borders never reads black.
            out.append(np.asarray(cv2.inpaint(tex, (1 - known).astype(np.uint8), 3,
                                              cv2.INPAINT_TELEA), np.uint8))
        return out
