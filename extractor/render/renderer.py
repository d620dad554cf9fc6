"""One-pass multi-part renderer: colour, linear depth and part index via MRT, read as numpy.

All parts share one vertex buffer and are drawn with ONE draw call: every vertex carries its
part index, and a small float texture (the "part table", one row per part) holds each part's
camera-from-part pose, base colour, texture layer and flags. Posing 50 parts therefore costs
one 8xP texture upload per frame, not 50 uniform updates and draws, which is what keeps
llvmpipe fast.

Outputs per render (OpenCV image layout, row 0 at the top):
- ``color``: (H, W, 3) uint8 RGB, lambert + ambient of one directional light;
- ``depth_m``: (H, W) float32, camera z in metres (0 where nothing was drawn);
- ``part_index``: (H, W) int16, index into the parts list (-1 where nothing was drawn).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import moderngl
import numpy as np

from extractor.render.projection import IntrinsicsLike, opengl_projection

_TABLE_WIDTH = 8  # texels per part row: 3 pose rows, colour, flags, 3 spare

TEX_NONE, TEX_UV, TEX_TRIPLANAR = 0, 1, 2

# a vertex's part p, its pose rows r0..r2 (table row p, texels 0-2) and its homogeneous
# model position ph: every shader that must put a part's pixels exactly where PartRenderer
# does (part_index.py) starts from these lines
POSE_FETCH_GLSL = """
    int p = int(in_part + 0.5);
    vec4 r0 = texelFetch(u_table, ivec2(0, p), 0);
    vec4 r1 = texelFetch(u_table, ivec2(1, p), 0);
    vec4 r2 = texelFetch(u_table, ivec2(2, p), 0);
    vec4 ph = vec4(in_pos, 1.0);"""

_VERTEX = """
#version 330
uniform mat4 u_proj;
uniform sampler2D u_table;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
in float in_part;
out vec3 v_pos_cam;
out vec3 v_normal_cam;
out vec3 v_pos_part;
out vec3 v_normal_part;
out vec2 v_uv;
flat out int v_part;
flat out vec4 v_base;
flat out vec4 v_flags;
void main() {""" + POSE_FETCH_GLSL + """
    vec4 flags = texelFetch(u_table, ivec2(4, p), 0);
    v_pos_cam = vec3(dot(r0, ph), dot(r1, ph), dot(r2, ph));
    v_normal_cam = vec3(dot(r0.xyz, in_normal), dot(r1.xyz, in_normal), dot(r2.xyz, in_normal));
    v_pos_part = in_pos;
    v_normal_part = in_normal;
    v_uv = in_uv;
    v_part = p;
    v_base = texelFetch(u_table, ivec2(3, p), 0);
    v_flags = flags;
    // hidden parts: every vertex outside the far plane, so the whole triangle is clipped
    gl_Position = flags.x > 0.5 ? u_proj * vec4(v_pos_cam, 1.0) : vec4(0.0, 0.0, 2.0, 1.0);
}
"""

_FRAGMENT = """
#version 330
uniform sampler2DArray u_textures;
uniform vec3 u_light_dir;     // camera frame, towards the light
uniform vec3 u_light_rgb;
uniform vec3 u_ambient_rgb;
in vec3 v_pos_cam;
in vec3 v_normal_cam;
in vec3 v_pos_part;
in vec3 v_normal_part;
in vec2 v_uv;
flat in int v_part;
flat in vec4 v_base;
flat in vec4 v_flags;
layout(location = 0) out vec4 f_color;
layout(location = 1) out vec2 f_depth_index;
void main() {
    // branch-free on purpose: llvmpipe runs both sides of a divergent branch, and
    // derivatives inside one are very slow (measured 2.3x on a full-screen part)
    vec4 base = v_base;    // rgb, texture layer
    vec4 flags = v_flags;  // visible, flat, tex mode, tex scale
    vec3 n_flat = cross(dFdx(v_pos_cam), dFdy(v_pos_cam));
    vec3 n = normalize(mix(v_normal_cam, n_flat, flags.y));
    n = dot(n, v_pos_cam) > 0.0 ? -n : n;  // two-sided: face the camera
    // triplanar coordinates in the part frame: the texture repeats every flags.w metres
    vec3 an = abs(v_normal_part);
    float use_x = step(an.y, an.x) * step(an.z, an.x);
    float use_y = (1.0 - use_x) * step(an.z, an.y);
    vec2 st = use_x * v_pos_part.yz + use_y * v_pos_part.xz
            + (1.0 - use_x - use_y) * v_pos_part.xy;
    float tri = step(1.5, flags.z);
    vec2 coord = mix(v_uv, st / flags.w, tri);
    vec3 tex = texture(u_textures, vec3(coord, max(base.w, 0.0))).rgb;
    vec3 albedo = mix(base.rgb, tex, step(0.5, flags.z));
    float lambert = max(dot(n, u_light_dir), 0.0);
    f_color = vec4(albedo * (u_ambient_rgb + lambert * u_light_rgb), 1.0);
    f_depth_index = vec2(v_pos_cam.z, float(v_part + 1));
}
"""


@dataclass
class MeshPart:
    """One rigid part in its own frame. ``normals=None`` renders it flat-shaded.

    ``texture`` (H, W, 3 uint8 RGB) is used through ``uv`` when given, else triplanar in the
    part frame with one repeat every ``texture_scale_m`` metres.
    """

    vertices: np.ndarray
    faces: np.ndarray
    color_rgb: tuple[float, float, float] = (0.7, 0.7, 0.7)
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    texture_scale_m: float = 0.05
    name: str = ""
    # a closed, outward-wound solid seen from outside: its back faces may be culled, which
    # halves llvmpipe's per-triangle setup (the dominant cost for CAD meshes)
    closed: bool = False


@dataclass(frozen=True)
class Light:
    direction_cam: tuple[float, float, float] = (-0.3, -0.6, -0.75)  # towards the light
    color_rgb: tuple[float, float, float] = (0.75, 0.75, 0.75)
    ambient_rgb: tuple[float, float, float] = (0.35, 0.35, 0.35)


@dataclass
class RenderOutput:
    color: np.ndarray | None = None
    depth_m: np.ndarray | None = None
    part_index: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)


def uniform(prog: moderngl.Program, name: str) -> moderngl.Uniform:
    """A program's uniform, typed (moderngl's ``prog[name]`` is a union of member kinds)."""
    member = prog[name]
    if not isinstance(member, moderngl.Uniform):
        raise KeyError(f"{name} is not a uniform of this program")
    return member


def part_poses(k: IntrinsicsLike, size: tuple[int, int], n_parts: int,
               T_cam_part: np.ndarray, T_part_offsets: np.ndarray | None = None) -> np.ndarray:
    """The (P, 4, 4) camera-from-part poses a ``draw`` call asks for: ``T_cam_part`` as
    (P, 4, 4), or one (4, 4) camera-from-model pose combined with ``T_part_offsets`` (P, 4,
    4) model-from-part (identity if None). Checks that ``k`` is the renderer's ``size``."""
    if (k.width, k.height) != tuple(size):
        raise ValueError(f"intrinsics are {k.width}x{k.height}, renderer is "
                         f"{size[0]}x{size[1]}")
    T = np.asarray(T_cam_part, np.float64)
    if T.shape == (4, 4):
        T = T[None] if T_part_offsets is None else T @ np.asarray(T_part_offsets)
        if T.shape[0] == 1:
            T = np.repeat(T, n_parts, axis=0)
    if T.shape != (n_parts, 4, 4):
        raise ValueError(f"expected {n_parts} poses, got array of shape {T.shape}")
    return T


class PartRenderer:
    """Renders ``parts`` at ``width`` x ``height`` into an offscreen MRT framebuffer."""

    def __init__(self, ctx: moderngl.Context, parts: Sequence[MeshPart], width: int, height: int,
                 texture_size: int = 256) -> None:
        if not parts:
            raise ValueError("nothing to render: no parts")
        self.ctx = ctx
        self.width, self.height = int(width), int(height)
        self.n_parts = len(parts)
        self.prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        self._table = np.zeros((self.n_parts, _TABLE_WIDTH, 4), np.float32)
        self._table[:, 4, 0] = 1.0
        self._table[:, 4, 3] = 1.0  # texture scale: never 0 (the shader divides by it)
        self._tex_array = self._build_textures(parts, texture_size)
        vertices, self._n_closed = self._build_vertices(parts)
        self._n_vertices = len(vertices)
        self.vbo = ctx.buffer(vertices.tobytes())
        self.vao = ctx.vertex_array(
            self.prog, [(self.vbo, "3f 3f 2f 1f", "in_pos", "in_normal", "in_uv", "in_part")])
        self.table_tex = ctx.texture((_TABLE_WIDTH, self.n_parts), 4, dtype="f4")
        self.table_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.color_tex = ctx.texture((self.width, self.height), 4)
        self.depth_index_tex = ctx.texture((self.width, self.height), 2, dtype="f4")
        self.depth_index_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.depth_rb = ctx.depth_renderbuffer((self.width, self.height))
        self.fbo = ctx.framebuffer([self.color_tex, self.depth_index_tex], self.depth_rb)
        uniform(self.prog, "u_table").value = 0
        uniform(self.prog, "u_textures").value = 1

    # -- construction --------------------------------------------------------------------
    def _build_vertices(self, parts: Sequence[MeshPart]) -> tuple[np.ndarray, int]:
        """Interleaved triangle soup: closed parts first (drawn culled), then the others."""
        chunks: list[np.ndarray] = []
        open_chunks: list[np.ndarray] = []
        for i, part in enumerate(parts):
            v = np.asarray(part.vertices, np.float32).reshape(-1, 3)
            f = np.asarray(part.faces, np.int64).reshape(-1, 3)
            if len(f) and (f.min() < 0 or f.max() >= len(v)):
                raise ValueError(f"part {i} ({part.name!r}): face index out of range")
            if not np.isfinite(v).all():
                raise ValueError(f"part {i} ({part.name!r}): non-finite vertices")
            flat = part.normals is None
            self._table[i, 4, 1] = 1.0 if flat else 0.0
            normals = (np.zeros_like(v) if flat
                       else np.asarray(part.normals, np.float32).reshape(-1, 3))
            if flat and part.texture is not None and part.uv is None:
                # triplanar mapping needs a face normal per vertex in the part frame
                tri = v[f]
                fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                v_out = tri.reshape(-1, 3)
                n_out = np.repeat(fn, 3, axis=0)
                uv_out = np.zeros((len(v_out), 2), np.float32)
            else:
                uv = (np.zeros((len(v), 2), np.float32) if part.uv is None
                      else np.asarray(part.uv, np.float32).reshape(-1, 2))
                v_out, n_out, uv_out = v[f].reshape(-1, 3), normals[f].reshape(-1, 3), \
                    uv[f].reshape(-1, 2)
            idx = np.full((len(v_out), 1), float(i), np.float32)
            soup = np.hstack([v_out, n_out, uv_out, idx]).astype(np.float32)
            (chunks if part.closed else open_chunks).append(soup)
        n_closed = sum(len(c) for c in chunks)
        return np.vstack(chunks + open_chunks), n_closed

    def _build_textures(self, parts: Sequence[MeshPart], size: int
                        ) -> moderngl.TextureArray:
        layers: list[np.ndarray] = []
        for i, part in enumerate(parts):
            self._table[i, 3, :3] = part.color_rgb
            self._table[i, 3, 3] = -1.0
            if part.texture is None:
                continue
            img = np.asarray(part.texture)
            if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                raise ValueError(f"part {i}: texture must be (H, W, 3) uint8 RGB")
            if img.shape[:2] != (size, size):
                img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
            self._table[i, 3, 3] = float(len(layers))
            self._table[i, 4, 2] = TEX_UV if part.uv is not None else TEX_TRIPLANAR
            self._table[i, 4, 3] = max(float(part.texture_scale_m), 1e-6)
            layers.append(img)
        if not layers:
            layers.append(np.zeros((size, size, 3), np.uint8))
        stack = np.ascontiguousarray(np.stack(layers))
        tex = self.ctx.texture_array((size, size, len(layers)), 3, stack.tobytes())
        tex.build_mipmaps()
        tex.filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)  # bilinear: cheaper
        tex.repeat_x = tex.repeat_y = True
        return tex

    # -- per frame -----------------------------------------------------------------------
    def set_colors(self, colors_rgb: np.ndarray) -> None:
        """(P, 3) base colours 0..1 (used by parts without a texture)."""
        self._table[:, 3, :3] = np.asarray(colors_rgb, np.float32).reshape(self.n_parts, 3)

    def draw(self, k: IntrinsicsLike, T_cam_part: np.ndarray, *,
             T_part_offsets: np.ndarray | None = None, visible: np.ndarray | None = None,
             light: Light | None = None, near_m: float = 0.01, far_m: float = 100.0,
             clear: bool = True) -> None:
        """Render into the internal framebuffer (use ``read`` or ``color_tex`` afterwards).

        ``clear=False`` draws over the previous frame with its depth kept, so a scene can be
        drawn in layers (read one layer's index image, then add the rest, each part once).

        ``T_cam_part``: (P, 4, 4) camera-from-part poses, or one (4, 4) camera-from-model
        pose combined with ``T_part_offsets`` (P, 4, 4) model-from-part (identity if None).
        """
        T = part_poses(k, (self.width, self.height), self.n_parts, T_cam_part,
                       T_part_offsets)
        self._table[:, 0:3, :] = T[:, 0:3, :]
        self._table[:, 4, 0] = 1.0 if visible is None else np.asarray(visible, bool)
        self.table_tex.write(self._table.tobytes())
        light = light or Light()
        d = np.asarray(light.direction_cam, np.float64)
        uniform(self.prog, "u_light_dir").value = tuple(d / max(float(np.linalg.norm(d)), 1e-12))
        uniform(self.prog, "u_light_rgb").value = tuple(light.color_rgb)
        uniform(self.prog, "u_ambient_rgb").value = tuple(light.ambient_rgb)
        proj = opengl_projection(k, near_m, far_m)
        uniform(self.prog, "u_proj").write(proj.T.astype("f4").tobytes())  # GL is column-major
        self.fbo.use()
        if clear:
            self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.table_tex.use(0)
        self._tex_array.use(1)
        if self._n_closed:
            # our projection keeps image rows top-down, which mirrors the winding: an outward
            # counter-clockwise face appears clockwise in window coordinates
            self.ctx.front_face = "cw"
            self.ctx.enable(moderngl.CULL_FACE)
            self.vao.render(moderngl.TRIANGLES, vertices=self._n_closed)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.front_face = "ccw"
        if self._n_vertices > self._n_closed:
            self.vao.render(moderngl.TRIANGLES, vertices=self._n_vertices - self._n_closed,
                            first=self._n_closed)

    def read(self, color: bool = True, depth: bool = True, index: bool = True) -> RenderOutput:
        out = RenderOutput()
        h, w = self.height, self.width
        if color:
            buf = self.fbo.read(components=3, attachment=0)
            out.color = np.frombuffer(buf, np.uint8).reshape(h, w, 3)
        if depth or index:
            di = np.frombuffer(self.fbo.read(components=2, attachment=1, dtype="f4"),
                               np.float32).reshape(h, w, 2)
            if depth:
                out.depth_m = di[:, :, 0].copy()
            if index:
                out.part_index = di[:, :, 1].astype(np.int16) - 1
        return out

    def render(self, k: IntrinsicsLike, T_cam_part: np.ndarray, **kwargs: object
               ) -> RenderOutput:
        """``draw`` then ``read`` everything."""
        self.draw(k, T_cam_part, **kwargs)  # type: ignore[arg-type]
        return self.read()

    def release(self) -> None:
        if self.ctx.fbo is self.fbo:
            # moderngl rebinds "the current framebuffer" when it creates the next one: it must
            # not be this released one (GL_INVALID_OPERATION otherwise)
            self.ctx.detect_framebuffer(0).use()
        for obj in (self.fbo, self.depth_rb, self.depth_index_tex, self.color_tex,
                    self.table_tex, self._tex_array, self.vao, self.vbo, self.prog):
            obj.release()
