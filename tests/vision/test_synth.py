"""``stepmirror synth``: the video, its truth and their consistency, on a 3-part model."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from extractor.synth.generate import SynthSettings, generate, unpack_masks
from extractor.synth.model import SynthInputError
from tests.vision.synth_models import write_block_model

pytestmark = [pytest.mark.gl, pytest.mark.slow]

W, H = 320, 180


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory: pytest.TempPathFactory, gl_context) -> Path:  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("synth")
    model = write_block_model(root / "blocks.glb")
    out = root / "medium"
    generate(model, out, SynthSettings(seed=4, difficulty="medium", width=W, height=H),
             ctx=gl_context)
    return out


def _read_video(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(bgr)
    cap.release()
    return frames


def test_outputs_decode_and_agree(synth_dir: Path) -> None:
    truth = json.loads((synth_dir / "truth.json").read_text())
    k = json.loads((synth_dir / "intrinsics.json").read_text())
    assert {"fx", "fy", "cx", "cy", "width", "height"} <= set(k)
    assert (k["width"], k["height"]) == (W, H)
    frames = _read_video(synth_dir / "video.mp4")
    assert len(frames) == truth["n_frames"] == len(truth["poses"])
    assert frames[0].shape == (H, W, 3)
    assert sorted(truth["removal_order"]) == ["base", "block", "peg"]
    assert truth["assembly_order"] == truth["removal_order"][::-1]
    with np.load(synth_dir / "truth_frames.npz", allow_pickle=False) as z:
        assert z["hand_masks"].shape == (len(frames), H, (W + 7) // 8)
        assert list(z["part_ids"]) == ["base", "block", "peg"]


def test_removal_frames_are_where_parts_settle(synth_dir: Path) -> None:
    truth = json.loads((synth_dir / "truth.json").read_text())
    with np.load(synth_dir / "truth_frames.npz", allow_pickle=False) as z:
        in_place = z["part_in_place"]
        offsets = z["part_offset_m"]
        hands = unpack_masks(z["hand_masks"], W)
        ids = list(z["part_ids"])
    last = -1
    for rem in truth["removals"][::-1]:  # assembly order: removal frames increase
        i = ids.index(rem["part"])
        f = rem["removal_frame"]
        assert f > last
        last = f
        # the first frame in its assembled pose; the frame before shows it lifted off
        assert in_place[f, i] and not in_place[f - 1, i]
        assert in_place[f:, i].all() and np.allclose(offsets[f:, i], 0.0)
        assert np.linalg.norm(offsets[f - 1, i]) > 0
        # moved along its removal direction when just off its seat
        d = offsets[f - 1, i] / np.linalg.norm(offsets[f - 1, i])
        assert float(d @ np.asarray(rem["direction"])) > 0.99
        a, b = rem["hand_frames"]
        assert a < f <= b
        assert hands[f].any()  # the hand holds the part as it settles
    # no hand at the very end (the finished object alone) and at the start (empty table)
    assert not hands[-5:].any() and not hands[:3].any()
    assert all(s["frames"][0] <= s["frames"][1] for s in truth["steps"])


def test_poses_project_the_object_onto_its_mask(synth_dir: Path) -> None:
    truth = json.loads((synth_dir / "truth.json").read_text())
    k = json.loads((synth_dir / "intrinsics.json").read_text())
    with np.load(synth_dir / "truth_frames.npz", allow_pickle=False) as z:
        footprints = unpack_masks(z["footprints"], W)
    n = truth["n_frames"]
    centre = np.array([0.0, 0.05, 0.0, 1.0])  # inside the block: covered at the end
    hits = 0
    frames = range(n - 10, n)
    for f in frames:
        T = np.asarray(truth["poses"][f])
        pc = T @ centre
        u, v = k["fx"] * pc[0] / pc[2] + k["cx"], k["fy"] * pc[1] / pc[2] + k["cy"]
        hits += bool(footprints[f][round(v), round(u)])
    assert hits == len(frames)


def test_same_seed_same_video(synth_dir: Path, tmp_path: Path, gl_context) -> None:  # type: ignore[no-untyped-def]
    model = write_block_model(tmp_path / "blocks.glb")
    again = tmp_path / "again"
    generate(model, again, SynthSettings(seed=4, difficulty="medium", width=W, height=H),
             ctx=gl_context)
    a = json.loads((synth_dir / "truth.json").read_text())
    b = json.loads((again / "truth.json").read_text())
    assert a == b
    fa, fb = _read_video(synth_dir / "video.mp4"), _read_video(again / "video.mp4")
    assert np.array_equal(fa[len(fa) // 2], fb[len(fb) // 2])


def test_hard_has_a_cut_with_a_pose_jump(tmp_path: Path, gl_context) -> None:  # type: ignore[no-untyped-def]
    model = write_block_model(tmp_path / "blocks.glb")
    out = tmp_path / "hard"
    generate(model, out, SynthSettings(seed=2, difficulty="hard", width=160, height=96),
             ctx=gl_context)
    truth = json.loads((out / "truth.json").read_text())
    assert len(truth["cuts"]) == 1
    poses = np.asarray(truth["poses"])
    eye = np.array([-T[:3, :3].T @ T[:3, 3] for T in poses])
    step = np.linalg.norm(np.diff(eye, axis=0), axis=1)
    c = truth["cuts"][0]
    assert step[c - 1] > 5 * np.median(step)  # the jump lies between frames c-1 and c
    assert step[c - 1] == step.max()


def test_cli_rejects_a_missing_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from player.cli import main

    assert main(["synth", str(tmp_path / "nope.glb"), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "stepmirror synth:" in err and "Traceback" not in err


def test_small_parts_are_handled_with_a_screwdriver(gl_context) -> None:  # type: ignore[no-untyped-def]
    from extractor.synth.generate import SynthVideo

    car = Path(__file__).resolve().parents[2] / "assets" / "toy_car" / "toy_car.glb"
    if not car.exists():
        pytest.skip("assets/toy_car/toy_car.glb not built")
    video = SynthVideo(gl_context, car, SynthSettings(seed=5, difficulty="easy", width=W,
                                                      height=H, plan="stated"))
    try:
        with_tool = [st for st in video.script.steps if video.uses_tool(st)]
        without = [st for st in video.script.steps if not video.uses_tool(st)]
        assert with_tool and without
        seen = 0
        for st in with_tool:
            fr = video.render(video.n_frames - 1 - st.grip0)
            seen += bool(fr.tool.any())
            assert not (fr.tool & fr.hand).any()
        assert seen >= len(with_tool) // 2
        for st in without[:5]:
            assert not video.render(video.n_frames - 1 - st.grip0).tool.any()
    finally:
        video.release()


def test_the_follow_camera_shows_parts_the_drifting_camera_hides(gl_context) -> None:  # type: ignore[no-untyped-def]
    """An author turns the camera to each part's seat before the hand reaches in: with
    camera="follow" every part that is not a fastener is in view, including those the one
    framing of camera="drift" leaves behind the body (the car's front bumper and grille),
    and the camera turns only while no hand is in view."""
    from extractor.synth.generate import SynthVideo

    car = Path(__file__).resolve().parents[2] / "assets" / "toy_car" / "toy_car.glb"
    if not car.exists():
        pytest.skip("assets/toy_car/toy_car.glb not built")
    seen: dict[str, dict[str, int]] = {}
    for camera in ("drift", "follow"):
        video = SynthVideo(gl_context, car, SynthSettings(seed=1, difficulty="easy", width=W,
                                                          height=H, plan="stated",
                                                          camera=camera))
        try:
            script = video.script
            assert bool(script.camera_keys) == (camera == "follow")
            ids = [p.id for p in video.parts]
            seen[camera] = {}
            for st in script.steps:
                i = ids.index(st.removal.part_id)
                if video.parts[i].small:
                    continue
                # the last frame before the hand reaches in (video frames run backwards)
                fr = video.render(video.n_frames - 1 - st.reach0)
                assert not fr.hand.any()
                seen[camera][st.removal.part_id] = int(fr.part_pixels[i])
            turning = [j for j in range(1, script.n_frames)
                       if script._framing(j) != script._framing(j - 1)]
            for j in turning:  # no step's hand is out while the framing changes
                assert not any(st.reach0 < j < st.end for st in script.steps), j
        finally:
            video.release()
    hidden = {p for p, n in seen["drift"].items() if n < 40}
    assert hidden, seen["drift"]  # else this car does not test the follow camera
    assert min(seen["follow"].values()) >= 60, seen["follow"]


def test_last_steps_films_only_the_plans_last_assembly_steps(gl_context) -> None:  # type: ignore[no-untyped-def]
    from extractor.synth.generate import SynthVideo

    car = Path(__file__).resolve().parents[2] / "assets" / "toy_car" / "toy_car.glb"
    if not car.exists():
        pytest.skip("assets/toy_car/toy_car.glb not built")
    full = SynthVideo(gl_context, car, SynthSettings(seed=1, difficulty="easy", width=W,
                                                     height=H, plan="stated"))
    short = SynthVideo(gl_context, car, SynthSettings(seed=1, difficulty="easy", width=W,
                                                      height=H, plan="stated", last_steps=2))
    try:
        steps = sorted({r.step for r in full.plan})
        assert {r.step for r in short.plan} == set(steps[-2:])
        # the same removals, in the same order, as the full video's first ones
        assert [r.part_id for r in short.plan] == [r.part_id for r in full.plan][:len(short.plan)]
        assert short.n_frames < full.n_frames / 4
        # every part the short video leaves in place is there in its first frame
        kept = {r.part_id for r in full.plan} - {r.part_id for r in short.plan}
        first = short.render(0)
        ids = [p.id for p in short.parts]
        assert all(first.in_place[ids.index(p)] for p in kept)
    finally:
        full.release()
        short.release()
    with pytest.raises(SynthInputError):
        SynthVideo(gl_context, car, SynthSettings(last_steps=-1))
