"""Texture baking on rendered views with known colours: right colours, depth test, hands
excluded, holes inpainted."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from extractor.output.texture import TextureBaker, unwrap_part
from extractor.render.projection import CameraIntrinsics
from extractor.render.renderer import Light, MeshPart, PartRenderer

FLAT = Light(color_rgb=(0.0, 0.0, 0.0), ambient_rgb=(1.0, 1.0, 1.0))  # rendered = base colour
BLUE, RED = (0.1, 0.2, 0.9), (0.9, 0.15, 0.1)


def look_at(eye: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
    """World-to-camera 4x4 (OpenCV axes) for a camera at ``eye`` looking at ``target``."""
    z = (np.zeros(3) if target is None else target) - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, -1.0, 0.0])
    x = np.cross(up, z) if abs(z[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z])
    T[:3, 3] = -T[:3, :3] @ eye
    return T


def _scene() -> list[trimesh.Trimesh]:
    a = trimesh.creation.box(extents=(0.08, 0.08, 0.02))
    a.apply_translation((0, 0, 0.045))  # a blue slab 1 cm in front (towards +z)
    b = trimesh.creation.box(extents=(0.05, 0.05, 0.05))  # a red cube behind it
    return [a, b]


def _views(n: int) -> list[np.ndarray]:
    out = []
    for i in range(n):
        az = 2 * np.pi * i / n
        el = 0.5 * np.sin(3 * az)
        eye = 0.35 * np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
        out.append(look_at(eye))
    return out


@pytest.fixture
def baked(gl):
    meshes = _scene()
    k = CameraIntrinsics.from_fov(320, 240, 45.0)
    parts = [unwrap_part("slab", meshes[0], BLUE, 64), unwrap_part("cube", meshes[1], RED, 64)]
    renderer = PartRenderer(gl, [MeshPart(m.vertices, m.faces, c) for m, c in
                                 zip(meshes, (BLUE, RED), strict=True)], k.width, k.height)
    baker = TextureBaker(parts)
    hand = np.zeros((k.height, k.width), bool)
    hand[100:140, 140:180] = True  # a square "hand" in the middle of every view
    for T in _views(16):
        out = renderer.render(k, T, light=FLAT)
        assert out.color is not None and out.depth_m is not None
        rgb = out.color.copy()
        rgb[hand] = (0, 255, 0)  # the hand is bright green; it must never reach the texture
        baker.add_view(rgb, k, T, out.depth_m, exclude=hand)
    renderer.release()
    return parts, baker


def test_colours_match_truth_and_hidden_faces_do_not_leak(baked) -> None:
    parts, baker = baked
    textures = baker.finish()
    for part, tex, truth in zip(parts, textures, (BLUE, RED), strict=True):
        texels = tex[part.texel_rc[:, 0], part.texel_rc[:, 1]].astype(float)
        err = np.abs(texels.mean(0) - np.array(truth) * 255).max()
        assert err < 12, f"{part.name}: mean colour off by {err:.1f}"
        # depth test: no texel of the red cube took the blue slab's colour and vice versa,
        # and the green hand never reached any texel
        worst = np.abs(texels - np.array(truth) * 255).max(1)
        assert np.percentile(worst, 99) < 40
        assert (texels[:, 1] > 200).sum() == 0


def test_coverage_and_no_black_holes(baked) -> None:
    _, baker = baked
    cov = baker.coverage()
    assert cov[0] > 0.7  # the slab is seen from everywhere
    assert 0.2 < cov[1] < 1.0  # the cube's face against the slab is never seen
    for tex in baker.finish():
        assert tex.max(axis=2).min() > 10, "an uncovered texel stayed black"


def test_part_never_seen_keeps_its_base_colour() -> None:
    part = unwrap_part("ghost", trimesh.creation.box(extents=(0.01, 0.01, 0.01)), RED, 32)
    tex = TextureBaker([part]).finish()[0]
    assert tuple(tex[5, 5]) == tuple(np.round(np.array(RED) * 255).astype(np.uint8))


def test_baked_texture_survives_glb_round_trip(baked) -> None:
    import io

    parts, baker = baked
    scene = trimesh.Scene()
    for part, tex in zip(parts, baker.finish(), strict=True):
        scene.add_geometry(part.to_trimesh(tex), node_name=part.name, geom_name=part.name)
    back = trimesh.load_scene(io.BytesIO(scene.export(file_type="glb")), file_type="glb")
    mesh = back.geometry["cube"]
    img = np.asarray(mesh.visual.material.baseColorTexture.convert("RGB"))
    # sample the texture at each face's centroid in uv space (v up) against the truth colour
    uv = mesh.visual.uv[mesh.faces].mean(axis=1)
    cols = np.clip((uv[:, 0] * img.shape[1]).astype(int), 0, img.shape[1] - 1)
    rows = np.clip(((1 - uv[:, 1]) * img.shape[0]).astype(int), 0, img.shape[0] - 1)
    sampled = np.median(img[rows, cols].astype(float), axis=0)
    assert np.abs(sampled - np.array(RED) * 255).max() < 30


def test_view_weights_follow_the_camera_frame_definition(gl) -> None:
    """The baker tests the view angle in the model frame with expanded per-texel constants;
    its weights must be those of the plain definition: project each texel, keep it when in
    the image, on the rendered depth and off the hand, and weigh it by cos^2 of the angle
    between its normal and the ray to the camera."""
    from extractor.output.texture import MIN_COS

    meshes = _scene()
    k = CameraIntrinsics.from_fov(320, 240, 45.0)
    parts = [unwrap_part("slab", meshes[0], BLUE, 48), unwrap_part("cube", meshes[1], RED, 48)]
    renderer = PartRenderer(gl, [MeshPart(m.vertices, m.faces, c) for m, c in
                                 zip(meshes, (BLUE, RED), strict=True)], k.width, k.height)
    baker = TextureBaker(parts)
    want = [np.zeros(len(p.texel_pos)) for p in parts]
    hand = np.zeros((k.height, k.width), bool)
    hand[90:150, 130:170] = True
    for T in _views(7):
        out = renderer.render(k, T, light=FLAT)
        assert out.color is not None and out.depth_m is not None
        baker.add_view(out.color, k, T, out.depth_m, exclude=hand)
        R, t = T[:3, :3], T[:3, 3]
        for part, w in zip(parts, want, strict=True):
            pc = part.texel_pos @ R.T + t
            z = pc[:, 2]
            u = np.round(k.fx * pc[:, 0] / z + k.cx).astype(int)
            v = np.round(k.fy * pc[:, 1] / z + k.cy).astype(int)
            inside = (z > 0) & (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height)
            for j in np.flatnonzero(inside):
                d = out.depth_m[v[j], u[j]]
                if d <= 0 or abs(d - z[j]) >= 0.004 + 0.01 * z[j] or hand[v[j], u[j]]:
                    continue
                n_cam = R @ part.texel_normal[j]
                cos = abs(float(n_cam @ (-pc[j]))) / float(np.linalg.norm(pc[j]))
                if cos > MIN_COS:
                    w[j] += cos * cos
    renderer.release()
    for got, ref in zip(baker._w, want, strict=True):
        assert ref.sum() > 0
        np.testing.assert_array_equal(got > 0, ref > 0)
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_texel_samples_lie_on_the_surface() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    part = unwrap_part("ball", mesh, BLUE, 64)
    assert len(part.texel_pos) > 0.3 * 64 * 64  # the charts cover much of the atlas
    # every sample sits on a face (the sphere's flat facets: at most the facet's sag inside)
    r = np.linalg.norm(part.texel_pos, axis=1)
    assert r.max() <= 0.03 + 1e-9 and r.min() > 0.03 * 0.95
    # and carries that face's normal: radial on a sphere, to within the facet size
    radial = part.texel_pos / r[:, None]
    assert np.abs((part.texel_normal * radial).sum(1)).min() > 0.95


@pytest.mark.parametrize("with_index", [False, True])
def test_a_surface_just_under_another_takes_its_own_colour_given_the_part_index(
        gl, with_index: bool) -> None:
    """A red plate 3 mm under a blue cover's top face (a screw head under a shell): within
    the depth tolerance, so the depth test alone paints the plate's top blue; with the
    render's part index only the cover's own texels take the pixels it shows."""
    cover = trimesh.creation.box(extents=(0.08, 0.08, 0.01))
    cover.apply_translation((0, 0, 0.005))  # top face at z = 0.01
    plate = trimesh.creation.box(extents=(0.04, 0.04, 0.004))
    plate.apply_translation((0, 0, 0.005))  # top face at z = 0.007, inside the cover
    meshes = [cover, plate]
    k = CameraIntrinsics.from_fov(320, 240, 45.0)
    parts = [unwrap_part("cover", cover, BLUE, 64), unwrap_part("plate", plate, RED, 64)]
    renderer = PartRenderer(gl, [MeshPart(m.vertices, m.faces, c) for m, c in
                                 zip(meshes, (BLUE, RED), strict=True)], k.width, k.height)
    baker = TextureBaker(parts)
    for T in [look_at(np.array([0.02 * i, 0.01, 0.3])) for i in range(-2, 3)]:
        out = renderer.render(k, T, light=FLAT)
        assert out.color is not None and out.depth_m is not None
        baker.add_view(out.color, k, T, out.depth_m,
                       part_index=out.part_index if with_index else None)
    renderer.release()
    rc = parts[1].texel_rc  # every texel of the plate
    seen = baker._w[1] > 0
    if with_index:
        assert not seen.any()  # the plate is never in front: it takes no colour at all
    else:
        tex = baker.finish()[1][rc[seen][:, 0], rc[seen][:, 1]].astype(float)
        assert seen.any() and tex[:, 2].mean() > tex[:, 0].mean()  # painted blue
