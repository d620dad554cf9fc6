"""Registration on synthetic frames with known poses, and on the real OpenCV box clip."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from extractor.vision.registration import (
    Registrar,
    RegistrationError,
    TemplateBank,
    auto_rect,
    fibonacci_sphere,
    grabcut_mask,
    normalise_mask,
)
from extractor.vision.silhouette import mask_iou, render_mask
from tests.vision.rigid_scenes import (
    K_640,
    background,
    frame,
    random_pose,
    rotation_error_deg,
    toy_model,
)


@pytest.fixture(scope="module")
def model():
    return toy_model()


@pytest.fixture(scope="module")
def registrar(model):
    reg = Registrar(K_640)
    reg.bank(model)  # built once for the module
    return reg


def test_fibonacci_sphere_covers_the_sphere_evenly() -> None:
    v = fibonacci_sphere(300)
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    # every direction of a dense random set has a lattice point within ~9 degrees
    probe = np.random.default_rng(0).normal(size=(2000, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    worst = np.degrees(np.arccos(np.clip((probe @ v.T).max(1), -1, 1))).max()
    assert worst < 9.0


def test_normalised_mask_is_invariant_to_position_and_scale() -> None:
    a = np.zeros((200, 300), np.uint8)
    a[40:80, 50:130] = 1
    b = np.zeros((200, 300), np.uint8)
    b[60:140, 120:280] = 1  # twice as large, elsewhere
    na, nb = normalise_mask(a, 32), normalise_mask(b, 32)
    assert na is not None and nb is not None
    assert np.abs(na - nb).mean() < 0.03
    turned = normalise_mask(a, 32, angle_deg=90.0)
    assert turned is not None and np.abs(turned - na).mean() > 0.1


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_registration_recovers_a_known_pose(model, registrar, seed: int) -> None:
    rng = np.random.default_rng(seed)
    truth = random_pose(rng)
    img = frame(model, truth, K_640, rng, background(rng))
    gt_mask = render_mask(model, truth, K_640)

    seg = grabcut_mask(img)  # automatic rectangle
    assert mask_iou(seg, gt_mask) >= 0.9
    cv2.randu(np.zeros((8, 8), np.uint8), 0, 255)  # move OpenCV's global random state on
    assert np.array_equal(grabcut_mask(img), seg)  # the same frame, the same mask

    reg = registrar.register(img, model)
    assert mask_iou(render_mask(model, reg.pose, K_640), gt_mask) >= 0.9
    assert rotation_error_deg(reg.pose, truth) < 5.0
    t_err = np.linalg.norm(reg.pose[:3, 3] - truth[:3, 3]) / model.diameter
    assert t_err < 0.05
    assert reg.confidence > 0.7


def test_template_bank_has_the_true_view_among_its_picks(model) -> None:
    bank = TemplateBank.build(model, n_views=120, n_inplane=24)
    rng = np.random.default_rng(7)
    truth = random_pose(rng)
    picks = bank.match(render_mask(model, truth, K_640), top_k=6)
    # the grid is coarse (about 15 degrees between views, 15 in-plane) and the object sits off
    # the optical axis; registration refines the top candidates, so one of them must be close
    assert picks[0][1] > 0.8
    assert min(rotation_error_deg(rot, truth) for rot, _ in picks) < 20.0


def test_blank_image_is_object_not_found() -> None:
    img = np.full((360, 640, 3), 128, np.uint8)
    with pytest.raises(RegistrationError, match="object not found"):
        auto_rect(img)


def test_rectangle_outside_the_frame_is_rejected() -> None:
    img = np.full((360, 640, 3), 128, np.uint8)
    with pytest.raises(RegistrationError, match="does not fit"):
        grabcut_mask(img, rect=(600, 300, 100, 100))


def test_subset_banks_reuse_the_part_views(model) -> None:
    from extractor.vision.registration import ViewMasks

    views = ViewMasks(model, n_views=40)
    no_rod = model.without("rod")
    assert views.covers(no_rod)
    # the union of the parts' silhouettes is the subset's own silhouette, view by view
    direct = ViewMasks(no_rod, n_views=40)
    # (framed for the whole model vs for the subset: equal once normalised, as templates are)
    for a, b in zip(views.union(no_rod), direct.union(no_rod), strict=True):
        na, nb = normalise_mask(a, 32), normalise_mask(b, 32)
        assert na is not None and nb is not None
        assert np.abs(na - nb).mean() < 0.05
    reg = Registrar(K_640, n_views=40)
    reg.bank(model)
    reg.bank(no_rod)
    assert len(reg._views) == 1  # one rendering pass served both


def test_atlas_views_match_per_view_gl_renders(gl, model) -> None:
    from extractor.pipeline.gl_masks import GLMaskRenderer
    from extractor.vision.registration import ViewMasks

    masks = GLMaskRenderer(gl, model, max_px=256)
    try:
        atlas = ViewMasks(model, n_views=60, renderer=masks)  # auto: the renderer has a ctx
        loop = ViewMasks(model, n_views=60, renderer=masks, atlas=False)
    finally:
        masks.release()
    a = np.unpackbits(atlas.packed, axis=-1)
    b = np.unpackbits(loop.packed, axis=-1)
    assert b.sum() > 1000
    # every part of every view: the same silhouette up to the odd edge pixel (float rounding
    # of the tile offset in the viewport transform)
    assert (a != b).sum() <= 1e-3 * b.sum()
    per_tile = b.reshape(len(b), -1, b.shape[-1]).sum(-1)
    assert (per_tile > 0).all()


def test_template_bank_is_the_per_template_normalisation(model) -> None:
    from extractor.vision.registration import ViewMasks, _rot_z

    views = ViewMasks(model, n_views=20)
    bank = TemplateBank.from_views(views, model, n_inplane=12, size_px=24)
    i = 0
    for R_view, mask in zip(views.rotations, views.union(model), strict=True):
        for j in range(12):
            a = 30.0 * j
            t = normalise_mask(mask, 24, a)
            assert t is not None
            assert np.array_equal(bank.templates[i], t.ravel())
            assert np.allclose(bank.rotations[i], _rot_z(-np.radians(a)) @ R_view)
            i += 1
    assert i == len(bank.templates)


@given(st.lists(st.tuples(st.integers(0, 39), st.integers(0, 29), st.integers(1, 12),
                          st.integers(1, 12)), max_size=4))
@settings(max_examples=60, deadline=None)
def test_bbox_is_the_extent_of_the_non_zero_pixels(boxes: list[tuple[int, int, int, int]]
                                                   ) -> None:
    from extractor.vision.registration import _bbox

    m = np.zeros((30, 40), np.uint8)
    for x, y, w, h in boxes:
        m[y:y + h, x:x + w] = 1
    ys, xs = np.nonzero(m)
    want = None if len(xs) == 0 else (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    assert _bbox(m) == want
    assert _bbox(m.astype(bool)) == want


def test_pose_memo_renders_each_pose_once_and_hands_out_read_only_masks(model) -> None:
    from extractor.vision.registration import _PoseMemo

    calls = []

    def counting(m, T, k):
        calls.append(T.copy())
        return render_mask(m, T, k)

    memo = _PoseMemo(counting, size=2)
    a, b = random_pose(np.random.default_rng(1)), random_pose(np.random.default_rng(2))
    first = memo(model, a, K_640)
    assert np.array_equal(first, render_mask(model, a, K_640))
    assert memo(model, a.copy(), K_640) is first and len(calls) == 1
    assert not first.flags.writeable
    memo(model, b, K_640)
    memo(model, random_pose(np.random.default_rng(3)), K_640)  # evicts a (size 2)
    memo(model, a, K_640)
    assert len(calls) == 4
    memo.prefetch(model, [a, b], K_640)  # no GL atlas: nothing drawn ahead
    assert len(calls) == 4


def test_cropped_atlas_silhouettes_match_the_gl_mask_renderer(gl, model) -> None:
    from extractor.pipeline.gl_masks import GLMaskRenderer
    from extractor.vision.silhouette import AtlasMaskRenderer

    rng = np.random.default_rng(4)
    poses = [random_pose(rng) for _ in range(5)]
    edge = poses[0].copy()
    edge[0, 3] += 0.55 * edge[2, 3]  # partly outside the frame: the crop is clipped
    poses.append(edge)
    masks = GLMaskRenderer(gl, model)
    atlas = AtlasMaskRenderer(gl, max_side_px=1024)  # 1024: several atlases for six poses
    try:
        got = atlas.render_models(model.parts, poses, K_640)
        single = atlas(model, poses[0], K_640)  # as a MaskRenderer
        want = [masks(model, T, K_640) for T in poses]
    finally:
        atlas.release()
        masks.release()
    assert np.array_equal(single, got[0])
    for g, w in zip(got, want, strict=True):
        assert w.sum() > 500
        assert np.count_nonzero(g != w) <= 1e-3 * w.sum()
    assert want[-1][:, -1].sum() > 0  # the edge pose reaches the border


@pytest.mark.slow
def test_batched_fit_equals_the_one_by_one_fit(gl, model) -> None:
    from extractor.pipeline.gl_masks import GLMaskRenderer
    from extractor.vision.tracker import RegionTracker

    rng = np.random.default_rng(5)
    truth = random_pose(rng)
    img = frame(model, truth, K_640, rng, background(rng))
    gt_mask = render_mask(model, truth, K_640)
    masks = GLMaskRenderer(gl, model)
    try:
        out = []
        for batched in (True, False):
            reg = Registrar(K_640, renderer=masks, n_views=120, n_inplane=24)
            if not batched:
                reg._atlas = False  # no GL atlas: every rendering by the renderer, one by one
            out.append(reg.register(img, model, mask=gt_mask,
                                    tracker=RegionTracker(K_640, renderer=masks)))
            assert (reg._atlas is not False) == batched
            reg.release()
    finally:
        masks.release()
    a, b = out
    assert rotation_error_deg(a.pose, b.pose) < 0.2
    assert np.linalg.norm(a.pose[:3, 3] - b.pose[:3, 3]) < 2e-3 * model.diameter
    assert abs(a.iou - b.iou) < 2e-3
