"""Registration on synthetic frames with known poses, and on the real OpenCV box clip."""

from __future__ import annotations

import numpy as np
import pytest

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
