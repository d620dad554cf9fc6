"""Silhouette masks on the GPU for the backward pass.

The vision code takes any ``MaskRenderer`` (model, pose, intrinsics -> uint8 mask). Its
software rasteriser fills each triangle from Python, which is fine for a box and slow for a
34-part car with tens of thousands of triangles; :class:`GLMaskRenderer` draws the parts of
a subset of the full model and renders any intrinsics up to a maximum size through the
viewport. (The part-index image of the removal evidence is extractor.render.part_index's.)

Why it is fast on llvmpipe (measured on the 34-part car, 15k faces): most of a render's
cost is vertex processing, which llvmpipe does on the calling thread, and the fragment
shader. It draws INDEXED meshes (7.5k unique vertices instead of a 45k-vertex triangle
soup: each vertex is shaded once), only the runs of parts that are shown (hidden parts
used to be drawn and clipped); a mask needs no depth test (coverage is the union of
the triangles whatever their depth), and of a closed part only one side (see
``GLMaskRenderer.__call__``). Every vertex gets the same clip position from the same
shader arithmetic as before and the triangles come in the same order, so the images are the
same, pixel for pixel (tests/vision/test_gl_masks.py checks it against the previous way).
"""

from __future__ import annotations

import moderngl
import numpy as np

from extractor.render.part_index import indexed_mesh, shown_runs
from extractor.render.projection import opengl_projection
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
        verts, idx, self._first = indexed_mesh([p.vertices for p in full.parts],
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
                             for a, b in shown_runs((shown & c).tolist())]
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
