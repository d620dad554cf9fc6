"""Silhouette masks and part-index images on the GPU for the backward pass.

The vision code takes any ``MaskRenderer`` (model, pose, intrinsics -> uint8 mask). Its
software rasteriser fills each triangle from Python, which is fine for a box and slow for a
34-part car with tens of thousands of triangles; :class:`GLMaskRenderer` draws the parts of
a subset of the full model and renders any intrinsics up to a maximum size through the
viewport. :class:`PartIndexRenderer` draws only the part-index image of
``extractor.render.PartRenderer`` (the per-part footprints of the removal evidence).

Why they are fast on llvmpipe (measured on the 34-part car, 15k faces): most of a render's
cost is vertex processing, which llvmpipe does on the calling thread, and the fragment
shader. Both draw INDEXED meshes (7.5k unique vertices instead of a 45k-vertex triangle
soup: each vertex is shaded once), only the runs of parts that are shown (hidden parts
used to be drawn and clipped); a mask needs no depth test (coverage is the union of
the triangles whatever their depth), and of a closed part only one side (see
``GLMaskRenderer.__call__``). Every vertex gets the same clip position from the same
shader arithmetic as before and the triangles come in the same order, so the images are the
same, pixel for pixel (tests/vision/test_gl_masks.py checks it against the previous way).
"""

from __future__ import annotations

from collections.abc import Sequence

import moderngl
import numpy as np

from extractor.render.projection import IntrinsicsLike, opengl_projection
from extractor.render.renderer import MeshPart as RenderPart
from extractor.render.renderer import RenderOutput, part_poses
from extractor.vision.camera import Intrinsics
from extractor.vision.silhouette import RigidModel, render_mask

_VERT = """
#version 330
uniform mat4 u_mvp;
in vec3 in_pos;
void main() {
    gl_Position = u_mvp * vec4(in_pos, 1.0);
}
"""
_FRAG = """
#version 330
out float f_mask;
void main() { f_mask = 1.0; }
"""


def _runs(shown: Sequence[bool]) -> list[tuple[int, int]]:
    """[start, stop) of every run of consecutive shown parts."""
    out: list[tuple[int, int]] = []
    start = -1
    for i, s in enumerate([*shown, False]):
        if s and start < 0:
            start = i
        elif not s and start >= 0:
            out.append((start, i))
            start = -1
    return out


def _indexed(vertices: Sequence[np.ndarray], faces: Sequence[np.ndarray]
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All parts' vertices (float32), their faces as one uint32 index list, and the index
    offset of each part's first face (P + 1 entries)."""
    verts, idx, first = [], [], [0]
    base = 0
    for v, f in zip(vertices, faces, strict=True):
        v = np.asarray(v, np.float32).reshape(-1, 3)
        f = np.asarray(f, np.int64).reshape(-1, 3)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError("face index out of range")
        verts.append(v)
        idx.append((f + base).astype(np.uint32).ravel())
        base += len(v)
        first.append(first[-1] + 3 * len(f))
    return (np.concatenate(verts), np.concatenate(idx) if idx else np.zeros(0, np.uint32),
            np.asarray(first, np.int64))


def _closed(faces: np.ndarray) -> bool:
    """Every edge of the mesh is walked once in each direction by its two faces: a closed,
    consistently wound surface (either way round), no border, no edge of three faces."""
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    if len(f) == 0 or (f[:, 0] == f[:, 1]).any() or (f[:, 1] == f[:, 2]).any() \
            or (f[:, 2] == f[:, 0]).any():
        return False
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = int(f.max()) + 1
    fwd = np.sort(a * n + b)
    if (fwd[1:] == fwd[:-1]).any():  # a directed edge twice: inconsistent or non-manifold
        return False
    return bool(np.array_equal(fwd, np.sort(b * n + a)))


class GLMaskRenderer:
    """A ``MaskRenderer`` for subsets (by part name) of one full model."""

    def __init__(self, ctx: moderngl.Context, full: RigidModel, max_px: int = 2048) -> None:
        self.ctx = ctx
        self.names = [p.name for p in full.parts]
        self.index = {n: i for i, n in enumerate(self.names)}
        verts, idx, self._first = _indexed([p.vertices for p in full.parts],
                                           [p.faces for p in full.parts])
        self.prog = ctx.program(vertex_shader=_VERT, fragment_shader=_FRAG)
        self.vbo = ctx.buffer(verts.tobytes())
        self.ibo = ctx.buffer(idx.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "3f", "in_pos")],
                                    index_buffer=self.ibo, index_element_size=4)
        self.max_px = max_px
        self.color = ctx.renderbuffer((max_px, max_px), 1, dtype="f1")
        self.fbo = ctx.framebuffer([self.color])
        self._closed = np.array([_closed(p.faces) for p in full.parts], bool)
        self._runs_key: tuple[str, ...] | None = None
        # (first index, count) runs of shown parts: closed ones, then the others
        self._runs: tuple[list[tuple[int, int]], list[tuple[int, int]]] = ([], [])

    def __call__(self, model: RigidModel, T_cam_model: np.ndarray, k: Intrinsics) -> np.ndarray:
        if (k.width > self.max_px or k.height > self.max_px
                or any(p.name not in self.index for p in model.parts)):
            return render_mask(model, T_cam_model, k)
        key = tuple(p.name for p in model.parts)
        if key != self._runs_key:
            shown = np.zeros(len(self.names), bool)
            shown[[self.index[n] for n in key]] = True
            closed, rest = ([(int(self._first[a]), int(self._first[b] - self._first[a]))
                             for a, b in _runs((shown & c).tolist())]
                            for c in (self._closed, ~self._closed))
            self._runs = (closed, rest)
            self._runs_key = key
        near, far = 1e-3 * max(model.diameter, 1e-6), 1e3 * model.diameter + 10
        proj = opengl_projection(k, near, far)
        mvp = proj @ np.asarray(T_cam_model, np.float64)
        self.prog["u_mvp"].write(mvp.T.astype("f4").tobytes())  # type: ignore[union-attr]
        self.fbo.use()
        self.ctx.viewport = (0, 0, k.width, k.height)
        self.ctx.scissor = (0, 0, k.width, k.height)
        self.fbo.clear(0.0)
        self.ctx.scissor = None
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        # A closed, consistently wound part covers the same pixels with its faces towards
        # the camera as with all of them (a ray through a pixel that crosses the surface
        # crosses it both ways; a silhouette edge's two faces lie on the same side of it, so
        # the fill rule treats an edge pixel alike for both): back faces are culled, half the
        # rasterisation, whenever nothing is clipped by the near or far plane (the model's
        # bounding sphere lies between them).
        z = float(np.asarray(T_cam_model, np.float64)[2, :3] @ model.centre + T_cam_model[2, 3])
        r = 0.5 * model.diameter
        closed, rest = self._runs
        if not (z - r > 2.0 * near and z + r < 0.5 * far):
            closed, rest = [], sorted(closed + rest)
        for runs, cull in ((closed, True), (rest, False)):
            if not runs:
                continue
            if cull:
                self.ctx.front_face = "ccw"  # outward faces look clockwise: the far side is kept
                self.ctx.enable(moderngl.CULL_FACE)
            else:
                self.ctx.disable(moderngl.CULL_FACE)
            for first, count in runs:
                self.vao.render(moderngl.TRIANGLES, vertices=count, first=first)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.enable(moderngl.DEPTH_TEST)  # the GL state the earlier version left behind
        raw = self.fbo.read(viewport=(0, 0, k.width, k.height), components=1, dtype="f1")
        # GL rows start at the bottom; the projection keeps OpenCV's y down, so the image
        # comes out with row 0 at the top as in extractor.render (see its projection docs)
        return (np.frombuffer(raw, np.uint8).reshape(k.height, k.width) > 127).astype(np.uint8)

    def release(self) -> None:
        if self.ctx.fbo is self.fbo:
            # moderngl binds "the current framebuffer" again when it makes the next one: it
            # must not be this released one (GL_INVALID_OPERATION otherwise)
            self.ctx.detect_framebuffer(0).use()
        for o in (self.fbo, self.color, self.vao, self.ibo, self.vbo, self.prog):
            o.release()


# The part-index image of PartRenderer: its vertex shader's position arithmetic, verbatim
# (the same clip positions, so the same pixels), and a fragment shader that only writes the
# index (PartRenderer's shades, textures and takes derivatives for its colour output).
_INDEX_VERT = """
#version 330
uniform mat4 u_proj;
uniform sampler2D u_table;
in vec3 in_pos;
in float in_part;
flat out int v_part;
void main() {
    int p = int(in_part + 0.5);
    vec4 r0 = texelFetch(u_table, ivec2(0, p), 0);
    vec4 r1 = texelFetch(u_table, ivec2(1, p), 0);
    vec4 r2 = texelFetch(u_table, ivec2(2, p), 0);
    vec4 ph = vec4(in_pos, 1.0);
    vec3 v_pos_cam = vec3(dot(r0, ph), dot(r1, ph), dot(r2, ph));
    v_part = p;
    gl_Position = u_proj * vec4(v_pos_cam, 1.0);
}
"""
_INDEX_FRAG = """
#version 330
flat in int v_part;
out float f_index;
void main() { f_index = float(v_part + 1); }
"""


class PartIndexRenderer:
    """``PartRenderer``'s part-index output alone, several times cheaper on llvmpipe.

    The same construction and ``draw`` / ``read`` calls as ``extractor.render.PartRenderer``
    (colours, lights and textures are accepted and ignored); ``read`` returns only
    ``part_index`` (H, W) int16, -1 where nothing was drawn, equal to PartRenderer's.
    """

    def __init__(self, ctx: moderngl.Context, parts: Sequence[RenderPart], width: int,
                 height: int) -> None:
        if not parts:
            raise ValueError("nothing to render: no parts")
        self.ctx = ctx
        self.width, self.height = int(width), int(height)
        self.n_parts = len(parts)
        # PartRenderer draws its closed parts first (back faces culled), then the others
        order = [i for i, p in enumerate(parts) if p.closed] + \
            [i for i, p in enumerate(parts) if not p.closed]
        self._order = order
        self._n_closed = sum(1 for p in parts if p.closed)
        verts, idx, self._first = _indexed([parts[i].vertices for i in order],
                                           [parts[i].faces for i in order])
        part_col = np.concatenate([np.full(len(np.asarray(parts[i].vertices).reshape(-1, 3)),
                                           float(i), np.float32) for i in order])
        data = np.hstack([verts, part_col[:, None]]).astype(np.float32)
        self.prog = ctx.program(vertex_shader=_INDEX_VERT, fragment_shader=_INDEX_FRAG)
        self.vbo = ctx.buffer(data.tobytes())
        self.ibo = ctx.buffer(idx.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "3f 1f", "in_pos", "in_part")],
                                    index_buffer=self.ibo, index_element_size=4)
        self._table = np.zeros((self.n_parts, 3, 4), np.float32)
        self.table_tex = ctx.texture((3, self.n_parts), 4, dtype="f4")
        self.table_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.index_rb = ctx.renderbuffer((self.width, self.height), 1, dtype="f4")
        self.depth_rb = ctx.depth_renderbuffer((self.width, self.height))
        self.fbo = ctx.framebuffer([self.index_rb], self.depth_rb)
        u = self.prog["u_table"]
        assert isinstance(u, moderngl.Uniform)
        u.value = 0

    def draw(self, k: IntrinsicsLike, T_cam_part: np.ndarray, *,
             T_part_offsets: np.ndarray | None = None, visible: np.ndarray | None = None,
             light: object = None, near_m: float = 0.01, far_m: float = 100.0,
             clear: bool = True) -> None:
        """As ``PartRenderer.draw`` (``light`` is ignored: there is no colour)."""
        T = part_poses(k, (self.width, self.height), self.n_parts, T_cam_part,
                       T_part_offsets)
        self._table[:] = T[:, 0:3, :]
        self.table_tex.write(self._table.tobytes())
        shown = np.ones(self.n_parts, bool) if visible is None else np.asarray(visible, bool)
        shown = shown[self._order]
        proj = opengl_projection(k, near_m, far_m)
        u = self.prog["u_proj"]
        assert isinstance(u, moderngl.Uniform)
        u.write(proj.T.astype("f4").tobytes())  # GL is column-major
        self.fbo.use()
        if clear:
            self.fbo.clear(0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.table_tex.use(0)
        nc = self._n_closed
        for group, cull in ((range(0, nc), True), (range(nc, self.n_parts), False)):
            if cull:  # as PartRenderer: image rows top-down mirror the winding
                self.ctx.front_face = "cw"
                self.ctx.enable(moderngl.CULL_FACE)
            else:
                self.ctx.disable(moderngl.CULL_FACE)
                self.ctx.front_face = "ccw"
            for a, b in _runs(shown[group.start:group.stop].tolist()):
                a, b = a + group.start, b + group.start
                self.vao.render(moderngl.TRIANGLES, vertices=int(self._first[b] - self._first[a]),
                                first=int(self._first[a]))

    def read(self, color: bool = False, depth: bool = False, index: bool = True
             ) -> RenderOutput:
        if color or depth:
            raise ValueError("a PartIndexRenderer has only the part index")
        out = RenderOutput()
        if index:
            raw = self.fbo.read(components=1, dtype="f4")
            out.part_index = np.frombuffer(raw, np.float32).reshape(
                self.height, self.width).astype(np.int16) - 1
        return out

    def release(self) -> None:
        if self.ctx.fbo is self.fbo:
            self.ctx.detect_framebuffer(0).use()
        for o in (self.fbo, self.depth_rb, self.index_rb, self.table_tex, self.vao, self.ibo,
                  self.vbo, self.prog):
            o.release()
