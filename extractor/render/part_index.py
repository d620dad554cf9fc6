"""The part-index image alone: which part covers each pixel, as ``PartRenderer`` draws it.

The backward pass's per-part footprints (pipeline.sequence) and the labels' part masks read
only the part index of ``renderer.PartRenderer``; :class:`PartIndexRenderer` draws just that,
the same pixels at about a third of PartRenderer's time on llvmpipe. Most of a render's cost
there is vertex processing, done on the calling thread, and the fragment shader: this one
draws INDEXED meshes (each unique vertex shaded once, not a triangle soup), only the runs of
parts that are shown, and a fragment shader that writes the index and nothing else. The
vertex arithmetic is PartRenderer's, verbatim, and the triangles come in its order, so the
image is the same, pixel for pixel (tests/vision/test_gl_masks.py checks it). The mesh
helpers are shared with the silhouette masks (pipeline.gl_masks).
"""

from __future__ import annotations

from collections.abc import Sequence

import moderngl
import numpy as np

from extractor.render.projection import IntrinsicsLike, opengl_projection
from extractor.render.renderer import POSE_FETCH_GLSL, MeshPart, RenderOutput, part_poses


def shown_runs(shown: Sequence[bool]) -> list[tuple[int, int]]:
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


def indexed_mesh(vertices: Sequence[np.ndarray], faces: Sequence[np.ndarray]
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


# The part-index image of PartRenderer: its vertex shader's position arithmetic (the shared
# POSE_FETCH_GLSL and the same product: the same clip positions, so the same pixels), and a
# fragment shader that only writes the index (PartRenderer's shades, textures and takes
# derivatives for its colour output).
_INDEX_VERT = """
#version 330
uniform mat4 u_proj;
uniform sampler2D u_table;
in vec3 in_pos;
in float in_part;
flat out int v_part;
void main() {""" + POSE_FETCH_GLSL + """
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

    def __init__(self, ctx: moderngl.Context, parts: Sequence[MeshPart], width: int,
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
        verts, idx, self._first = indexed_mesh([parts[i].vertices for i in order],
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
            for a, b in shown_runs(shown[group.start:group.stop].tolist()):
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
