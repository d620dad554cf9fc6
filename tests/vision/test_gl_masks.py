"""The GPU mask renderer agrees with the software silhouette for whole models and subsets."""

from __future__ import annotations

import numpy as np
import trimesh

from extractor.pipeline.gl_masks import GLMaskRenderer
from extractor.vision.camera import Intrinsics
from extractor.vision.silhouette import MeshPart, RigidModel, mask_iou, render_mask


def _model() -> RigidModel:
    a = trimesh.creation.box(extents=(0.1, 0.04, 0.06))
    b = trimesh.creation.icosphere(radius=0.03)
    b.apply_translation((0.07, 0.02, 0.0))
    return RigidModel((MeshPart("box", a.vertices, a.faces), MeshPart("ball", b.vertices, b.faces)))


def _pose(rx: float, ry: float, z: float) -> np.ndarray:
    R = trimesh.transformations.euler_matrix(rx, ry, 0.0)
    R[:3, 3] = (0.01, -0.005, z)
    return R


def test_gl_masks_match_software_masks(gl) -> None:  # type: ignore[no-untyped-def]
    model = _model()
    r = GLMaskRenderer(gl, model, max_px=800)
    try:
        for k in (Intrinsics(500, 500, 319.5, 179.5, 640, 360), Intrinsics(300, 300, 100, 90,
                                                                             201, 181)):
            for rx, ry in ((0.3, 0.2), (1.2, -0.7), (2.5, 2.0)):
                T = _pose(rx, ry, 0.4)
                for sub in (model, model.subset(["ball"]), model.subset(["box"])):
                    gpu = r(sub, T, k)
                    cpu = render_mask(sub, T, k)
                    assert gpu.shape == (k.height, k.width)
                    # the software fill covers every pixel an edge touches, GL only pixel
                    # centres inside: ~2 % apart at these sizes, same place
                    assert mask_iou(gpu, cpu) > 0.93
                    assert gpu.sum() > 100
                    assert np.abs(np.argwhere(gpu).mean(0) - np.argwhere(cpu).mean(0)).max() < 0.5
    finally:
        r.release()


# -- the indexed renderers draw exactly what the triangle-soup renderers drew -----------------

_SOUP_VERT = """
#version 330
uniform mat4 u_mvp;
uniform sampler2D u_visible;
in vec3 in_pos;
in float in_part;
void main() {
    float v = texelFetch(u_visible, ivec2(int(in_part + 0.5), 0), 0).r;
    gl_Position = v > 0.5 ? u_mvp * vec4(in_pos, 1.0) : vec4(0.0, 0.0, 2.0, 1.0);
}
"""
_SOUP_FRAG = """
#version 330
out float f_mask;
void main() { f_mask = 1.0; }
"""


def _soup_mask(gl, full: RigidModel, sub: RigidModel, T: np.ndarray,  # type: ignore[no-untyped-def]
               k: Intrinsics) -> np.ndarray:
    """The mask renderer as it was: every part's triangle soup drawn, hidden parts sent
    outside the clip volume by the vertex shader, depth-tested."""
    import moderngl

    from extractor.render.projection import opengl_projection

    soup = np.vstack([np.hstack([p.vertices[p.faces].reshape(-1, 3),
                                 np.full((3 * len(p.faces), 1), float(i))])
                      for i, p in enumerate(full.parts)]).astype(np.float32)
    prog = gl.program(vertex_shader=_SOUP_VERT, fragment_shader=_SOUP_FRAG)
    vbo = gl.buffer(soup.tobytes())
    vao = gl.vertex_array(prog, [(vbo, "3f 1f", "in_pos", "in_part")])
    shown = {p.name for p in sub.parts}
    vis = np.array([255 if p.name in shown else 0 for p in full.parts], np.uint8)
    tex = gl.texture((len(full.parts), 1), 1, vis.tobytes(), dtype="f1")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    color = gl.renderbuffer((k.width, k.height), 1, dtype="f1")
    depth = gl.depth_renderbuffer((k.width, k.height))
    fbo = gl.framebuffer([color], depth)
    try:
        proj = opengl_projection(k, 1e-3 * max(sub.diameter, 1e-6), 1e3 * sub.diameter + 10)
        prog["u_mvp"].write((proj @ T).T.astype("f4").tobytes())  # type: ignore[union-attr]
        fbo.use()
        fbo.clear(0.0, depth=1.0)
        gl.enable(moderngl.DEPTH_TEST)
        gl.disable(moderngl.CULL_FACE)
        tex.use(0)
        vao.render(moderngl.TRIANGLES)
        raw = fbo.read(components=1, dtype="f1")
        return (np.frombuffer(raw, np.uint8).reshape(k.height, k.width) > 127).astype(np.uint8)
    finally:
        gl.detect_framebuffer(0).use()
        for o in (fbo, depth, color, tex, vao, vbo, prog):
            o.release()


def _parts_model() -> RigidModel:
    """Overlapping parts of many triangles: spheres through a box, a cylinder across."""
    meshes = [trimesh.creation.box(extents=(0.1, 0.04, 0.06)),
              trimesh.creation.icosphere(subdivisions=3, radius=0.03),
              trimesh.creation.icosphere(subdivisions=2, radius=0.02),
              trimesh.creation.cylinder(radius=0.008, height=0.14, sections=24),
              trimesh.creation.box(extents=(0.03, 0.05, 0.02))]
    # an open part (two faces missing: its inside shows through): drawn without culling
    meshes[4] = trimesh.Trimesh(np.asarray(meshes[4].vertices) + np.array([0.0, 0.03, -0.02]),
                                meshes[4].faces[2:],
                                process=False)
    # wound inwards (closed all the same): culling keeps its near faces, so it must not cull
    # where the near plane cuts it
    meshes[0] = trimesh.Trimesh(meshes[0].vertices, meshes[0].faces[:, ::-1], process=False)
    meshes[1].apply_translation((0.04, 0.01, 0.0))
    meshes[2].apply_translation((-0.045, -0.015, 0.02))
    meshes[3].apply_transform(trimesh.transformations.rotation_matrix(1.2, (0, 1, 0)))
    return RigidModel(tuple(MeshPart(f"p{i}", np.asarray(m.vertices, np.float64),
                                     np.asarray(m.faces, np.int64))
                            for i, m in enumerate(meshes)))


def _poses(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        T = trimesh.transformations.euler_matrix(*rng.uniform(-np.pi, np.pi, 3))
        # mostly in view, some half out of the frame, some crossing the near plane
        T[:3, 3] = (rng.uniform(-0.12, 0.12), rng.uniform(-0.07, 0.07),
                    rng.choice([rng.uniform(0.15, 0.5), rng.uniform(0.0, 0.06)], p=[0.85, 0.15]))
        out.append(T)
    return out


def test_indexed_masks_equal_the_triangle_soup_masks(gl) -> None:  # type: ignore[no-untyped-def]
    model = _parts_model()
    names = [p.name for p in model.parts]
    rng = np.random.default_rng(5)
    r = GLMaskRenderer(gl, model, max_px=700)
    drawn = 0
    try:
        inside = np.eye(4)
        inside[:3, 3] = (0.0, -0.015, -0.02)  # the camera inside the box, no other part
        for i, T in enumerate([inside, *_poses(rng, 24)]):
            k = (Intrinsics(500, 500, 319.5, 179.5, 640, 360) if i % 2 else
                 Intrinsics(420, 420, 160.0 + i, 150.0, 321 + i, 301))
            keep = rng.random(len(names)) < 0.6
            keep[i % len(names)] = True
            for sub in (model, model.subset([n for n, s in zip(names, keep, strict=True) if s])):
                got = r(sub, T, k)
                assert np.array_equal(got, _soup_mask(gl, model, sub, T, k)), (i, sub.name)
                drawn += int(got.any())
        assert drawn >= 30  # the poses show the model (not 48 empty frames)
    finally:
        r.release()


def test_part_index_renderer_equals_part_renderer(gl) -> None:  # type: ignore[no-untyped-def]
    from extractor.render.part_index import PartIndexRenderer
    from extractor.render.renderer import Light, PartRenderer
    from extractor.render.renderer import MeshPart as RenderPart

    model = _parts_model()
    # a closed part too: PartRenderer culls its back faces and draws it first
    parts = [RenderPart(p.vertices, p.faces, name=p.name, closed=(i == 1))
             for i, p in enumerate(model.parts)]
    k = Intrinsics(300, 300, 159.5, 89.5, 320, 180)
    ref, fast = PartRenderer(gl, parts, 320, 180), PartIndexRenderer(gl, parts, 320, 180)
    rng = np.random.default_rng(9)
    try:
        seen = set()
        for i, T in enumerate(_poses(rng, 30)):
            visible = rng.random(len(parts)) < 0.7 if i % 3 else None
            ref.draw(k, T, visible=visible, light=Light())
            want = ref.read(color=False, depth=False, index=True).part_index
            fast.draw(k, T, visible=visible, light=Light())
            got = fast.read(color=False, depth=False, index=True).part_index
            assert got is not None and want is not None
            assert got.dtype == want.dtype and np.array_equal(got, want), i
            seen |= set(np.unique(got).tolist())
        assert seen == {-1, 0, 1, 2, 3, 4}  # every part won some pixels somewhere
    finally:
        ref.release()
        fast.release()


def test_closed_parts_are_told_from_open_and_inconsistent_ones() -> None:
    from extractor.pipeline.gl_masks import _closed

    f = np.asarray(trimesh.creation.box().faces)
    assert _closed(f) and _closed(f[:, ::-1])  # wound either way round
    assert not _closed(f[1:])  # a hole
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert not _closed(flipped)  # one face wound against its neighbours
    assert not _closed(np.vstack([f, f[:1]]))  # an edge of three faces
