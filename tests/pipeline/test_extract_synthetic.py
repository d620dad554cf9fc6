"""The whole extraction on a synthetic video with known truth (issues 7 and 8).

One video of a four-part model (15 fps, about 8 s, made in a temporary folder in ~12 s) and
one extraction (~20 s) are shared by every test here. Seed 5 is the test seed; the benchmark
(benchmarks/extract.py) reports other seeds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from extractor.geometry.model import load_model
from extractor.pipeline.evaluate import Truth, score
from extractor.pipeline.run import ExtractOptions, ExtractReport, extract
from extractor.synth.generate import SynthSettings, generate, unpack_masks
from extractor.vision.camera import load_intrinsics
from extractor.vision.silhouette import mask_iou, render_mask, rigid_model_from_parts
from extractor.vision.video import FrameStore
from tests.pipeline.synth_small import make_small_model

pytestmark = pytest.mark.slow

SEED = 5


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("pipeline")
    model = make_small_model(root / "small.glb")
    video_dir = root / "v"
    generate(model, video_dir, SynthSettings(seed=SEED, difficulty="easy", fps=15.0))
    return root, model, video_dir


@pytest.fixture(scope="module")
def extraction(synthetic: tuple[Path, Path, Path]) -> tuple[ExtractReport, Path, Path]:
    root, model, video_dir = synthetic
    out = root / "out.smtut"
    seq_json = root / "seq.json"
    report = extract(video_dir / "video.mp4", model, out,
                     ExtractOptions(intrinsics=video_dir / "intrinsics.json", quiet=True,
                                    texture_views=12), seq_json)
    return report, out, seq_json


def _truth(video_dir: Path) -> Truth:
    return Truth.load(video_dir)


def test_exact_sequence_with_the_inferred_pin(synthetic, extraction) -> None:
    _, _, video_dir = synthetic
    report, _, seq_json = extraction
    truth = _truth(video_dir)
    seq = report.sequence
    assert seq is not None
    assert [sorted(s.parts) for s in seq.steps] == [sorted(s) for s in truth.steps]
    pin = [s for s in seq.steps if "pin" in s.parts]
    assert pin[0].inferred == ("pin",)  # too small to see leave: inferred from the graph
    assert all(not s.inferred for s in seq.steps if "pin" not in s.parts)
    data = json.loads(seq_json.read_text())
    assert [s["parts"] for s in data["steps"]] == [list(s.parts) for s in seq.steps]
    assert len(data["poses"]) == truth.n_frames
    assert np.asarray(data["poses"][0]["T_cam_model"]).shape == (4, 4)


def test_removal_frames_and_poses_close_to_truth(synthetic, extraction) -> None:
    _root, model_path, video_dir = synthetic
    report, _, _ = extraction
    seq = report.sequence
    assert seq is not None
    truth = _truth(video_dir)
    seen = [s.parts[0] for s in seq.steps if not s.inferred and s.frames != (0, 0)]
    errors = [abs(seq.removal_frames[p] - truth.removal_frame[p]) for p in seen]
    assert len(errors) >= 2
    assert max(errors) <= 8, errors  # frames at 15 fps
    # the base, the last part, is seen leaving too: while the hand carries it the camera
    # pose is held, instead of following the base off the table as if the camera moved
    assert "base" in seen
    model = load_model(model_path)
    rigid = rigid_model_from_parts(model.parts, "assembly")
    diag = float(np.linalg.norm(np.ptp(rigid.bounds, axis=0)))
    sc = score(seq, truth, rigid.centre, diag)
    assert sc.median_rotation_error_deg < 3.0, sc
    assert sc.median_translation_error_share < 0.02, sc


def test_registration_overlaps_the_truth_silhouette(synthetic, extraction) -> None:
    _, model_path, video_dir = synthetic
    report, _, _ = extraction
    seq = report.sequence
    assert seq is not None
    truth = json.loads((video_dir / "truth.json").read_text())
    last = truth["n_frames"] - 1
    k = load_intrinsics(video_dir / "intrinsics.json")
    rigid = rigid_model_from_parts(load_model(model_path).parts, "assembly")
    frames = np.load(video_dir / "truth_frames.npz")
    key = "footprints" if "footprints" in frames else "object_masks"
    want = unpack_masks(frames[key][last], truth["width"])
    got = render_mask(rigid, seq.poses[last], k)
    assert mask_iou(got, want) >= 0.9


def test_labels_keep_part_and_hand_inside(extraction) -> None:
    report, _, _ = extraction
    clips = [c for c in report.label_clips if c is not None]
    assert clips
    for c in clips:
        assert c.containment_share() >= 0.95
        assert c.path.is_file()


def test_texture_colours_match_the_video(synthetic, extraction, gl) -> None:
    """The baked texture against one baked from the same frames with the TRUE poses, part
    presence and hand masks: what the extractor's own poses and hand masks cost. The mean
    colour of each part's texels seen by both is within 12 (8-bit) for every part seen
    leaving (not the inferred pin); no black texel anywhere."""
    import cv2

    from extractor.output.texture import TextureBaker
    from extractor.render.renderer import MeshPart, PartRenderer

    _, model_path, video_dir = synthetic
    report, _, _ = extraction
    truth = json.loads((video_dir / "truth.json").read_text())
    frames = np.load(video_dir / "truth_frames.npz")
    k = load_intrinsics(video_dir / "intrinsics.json")
    model = load_model(model_path)
    order = [str(p) for p in frames["part_ids"]]
    assert report.textures and report.texture_views
    for _, tex in report.textures.values():
        assert (tex.max(axis=2) > 0).all()  # inpainted: no black texels
    ids = [p.id for p in model.parts if p.id in report.textures]
    unwrapped = [report.textures[p][0] for p in ids]
    baker = TextureBaker(unwrapped)
    lut = np.array([ids.index(p.id) if p.id in ids else -2 for p in model.parts])
    r = PartRenderer(gl, [MeshPart(np.asarray(p.mesh.vertices), np.asarray(p.mesh.faces),
                                   name=p.id) for p in model.parts], k.width, k.height)
    try:
        with FrameStore(video_dir / "video.mp4") as store:
            for f in report.texture_views:
                T = np.asarray(truth["poses"][f])
                present = np.array([bool(frames["part_in_place"][f, order.index(p.id)])
                                    for p in model.parts])
                out = r.render(k, T, visible=present)
                assert out.depth_m is not None and out.part_index is not None
                # the render numbers the model's parts; the baker, the textured ones
                own = np.where(out.part_index >= 0, lut[np.maximum(out.part_index, 0)], -1)
                baker.add_view(cv2.cvtColor(store[f], cv2.COLOR_BGR2RGB), k, T, out.depth_m,
                               exclude=unpack_masks(frames["hand_masks"][f], truth["width"]),
                               present=[bool(present[model.index(p)]) for p in ids],
                               part_index=own)
    finally:
        r.release()
    want = baker.finish()
    seq = report.sequence
    assert seq is not None
    # parts too small to see leave (inferred) are a few pixels across: a pixel of pose error
    # is their whole width, so only the parts the video shows are held to the bound
    small = {p for s in seq.steps for p in s.inferred}
    checked = 0
    for pid, u, ref, w in zip(ids, unwrapped, want, baker._w, strict=True):
        seen = w > 0
        if seen.sum() < 200 or pid in small:
            continue
        rc = u.texel_rc[seen]
        got = report.textures[pid][1][rc[:, 0], rc[:, 1]].astype(np.float64).mean(0)
        exp = ref[rc[:, 0], rc[:, 1]].astype(np.float64).mean(0)
        assert np.abs(got - exp).max() < 12.0, (pid, got, exp)
        checked += 1
    assert checked >= 3


def test_package_validates_and_renders_each_step(extraction) -> None:
    from player.package.validate import validate_package
    from player.render.offscreen import render_screenshot

    report, out, _ = extraction
    seq = report.sequence
    assert seq is not None
    validate_package(out)
    from player.package import open_package
    with open_package(out) as pkg:
        used = pkg.manifest.extractor.settings
    # the settings used, every one of the backward pass's; no path of the author's machine
    assert used["sequence"]["learn_share"] == ExtractOptions().sequence.learn_share
    assert used["intrinsics"] == "intrinsics.json"
    for step in range(1, len(seq.steps) + 1):
        img = render_screenshot(out, step, size=(320, 180))
        assert img.shape == (180, 320, 3)
        assert img.std() > 1.0  # something was drawn
