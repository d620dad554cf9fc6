"""The whole extraction on synthetic videos with known truth (issues 7 and 8).

    .venv/bin/python benchmarks/extract.py [--car-dir DIR | --car-seeds 1 2 3 7] [--no-car]
                                           [--held-out 13 14] [--seeds 11 12] [--keep DIR]

Per video (the four-part model of tests/pipeline at several seeds and difficulties, and the
34-part toy car of assets/; the tests use seed 5, so the seeds reported here were never
tuned on): sequence accuracy (share of truth steps whose parts sit at the same position),
Kendall tau over the parts' step positions, median removal-frame error, median and 90th
percentile rotation error (degrees) and median translation error (share of the object's
diagonal) over the frames where the object stands in place, registration IoU against the
truth footprint of the last frame, tracking + removal detection in frames per second at the
working resolution (registration and hand-model fits excluded; shown too), label extraction
in frames per second, texture baking time, the time of every stage and the total as a
multiple of the video's duration.

Baseline measured in the same run: decoding the video alone (frames per second of
FrameStore), so the throughputs are also printed as a ratio to plain decoding.
Goals: every step right on the car, >= 95 % of steps over the suite, IoU >= 0.9,
tracking >= 30 fps at 640x360, labels >= 60 fps, total faster than real time.

Seeds whose failures were looked into stop being a fair measure of what the extractor does
on videos it has never seen. ``--held-out`` car seeds are reported on their own line after
the suite's (the notes of each session say which seeds were diagnosed on): the figure that
says how the extractor generalises.

Every stage is also printed as a multiple of the video's duration (``stages_over_duration``:
a stage over 1.0 alone keeps the whole run slower than real time), and after the suite a table
of each stage's share of the total. ``--breakdown`` adds the time inside the stages spent in
the pieces that dominate them (registration, hand-model fits and segmentation, tracking
steps, pose renders, texture baking, package writing), measured by wrapping those functions
in this process (no source is changed; a piece that is renamed is reported missing).
``--bake`` times texture baking on each video's true poses against the plain reference
implementation kept here (same process, interleaved), with the largest relative difference
of their texel weights and the texels only one of them saw.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from extractor.geometry.model import load_model  # noqa: E402
from extractor.output.texture import TextureBaker, unwrap_part  # noqa: E402
from extractor.pipeline.evaluate import Truth, score  # noqa: E402
from extractor.pipeline.run import ExtractOptions, extract  # noqa: E402
from extractor.render.renderer import MeshPart, PartRenderer  # noqa: E402
from extractor.synth.generate import SynthSettings, generate, unpack_masks  # noqa: E402
from extractor.vision.camera import Intrinsics, load_intrinsics  # noqa: E402
from extractor.vision.silhouette import (  # noqa: E402
    mask_iou,
    render_mask,
    rigid_model_from_parts,
)
from extractor.vision.video import FrameStore  # noqa: E402
from tests.pipeline.synth_small import make_small_model  # noqa: E402

CAR = ROOT / "assets" / "toy_car" / "toy_car.glb"


def _decode_fps(video: Path) -> float:
    t = time.perf_counter()
    with FrameStore(video) as store:
        n = store.info.frame_count
    return n / max(time.perf_counter() - t, 1e-9)


class Breakdown:
    """Time spent in named functions, by wrapping them for the length of one extraction."""

    # (module, attribute path, label), patched where the caller looks the name up; the hand
    # segmenter is counted separately while the backward pass runs and after it (labels and
    # texture segment the frames they use again). Some pieces run on worker threads beside
    # the main one, so their times overlap others' and the stages': the pass's hand
    # segmentation (pipeline.hands.HandsAhead), texture add_view and inpaint (beside the
    # labels) and unwrap (during the pass)
    TARGETS = (
        ("extractor.pipeline.sequence", "SequenceExtractor._register_now", "registration"),
        ("extractor.pipeline.sequence", "SequenceExtractor._fit_hands", "hand-model fits"),
        ("extractor.pipeline.hands", "VideoHands.__call__", "hand segmentation"),
        ("extractor.vision.tracker", "RegionTracker.track_step", "tracker steps"),
        ("extractor.pipeline.sequence", "SequenceExtractor._render_ids", "pass: part renders"),
        ("extractor.pipeline.run", "_PoseRenderer.render", "outputs: pose renders"),
        ("extractor.pipeline.run", "cut_label_clip", "labels: cut_label_clip"),
        ("extractor.output.texture", "TextureBaker.add_view", "texture: add_view"),
        ("extractor.output.texture", "TextureBaker.finish", "texture: inpaint"),
        ("extractor.pipeline.run", "unwrap_part", "texture: unwrap"),
        ("extractor.output.package", "model_glb", "package: model GLB"),
        ("extractor.pipeline.run", "write_tutorial", "package: write"),
    )

    def __init__(self) -> None:
        self.s: dict[str, float] = {}
        self.n: dict[str, int] = {}
        self.missing: list[str] = []
        self._undo: list[tuple[object, str, object]] = []
        self._in_pass = False

    def __enter__(self) -> Breakdown:
        import importlib

        for mod_name, path, label in self.TARGETS:
            try:
                owner: object = importlib.import_module(mod_name)
                *outer, attr = path.split(".")
                for part in outer:
                    owner = getattr(owner, part)
                fn = getattr(owner, attr)
            except (ImportError, AttributeError):
                self.missing.append(f"{mod_name}.{path}")
                continue
            self._undo.append((owner, attr, fn))
            setattr(owner, attr, self._wrap(fn, label))
        import extractor.pipeline.sequence as sq

        run = sq.SequenceExtractor.run
        self._undo.append((sq.SequenceExtractor, "run", run))

        def in_pass(*a: object, **kw: object) -> object:
            self._in_pass = True
            try:
                return run(*a, **kw)  # type: ignore[arg-type]
            finally:
                self._in_pass = False
        setattr(sq.SequenceExtractor, "run", in_pass)  # noqa: B010
        return self

    def _wrap(self, fn: object, label: str) -> object:
        def timed(*a: object, **kw: object) -> object:
            key = label
            if label == "hand segmentation":
                key += " (pass)" if self._in_pass else " (labels, texture)"
            t = time.perf_counter()
            try:
                return fn(*a, **kw)  # type: ignore[operator]
            finally:
                self.s[key] = self.s.get(key, 0.0) + time.perf_counter() - t
                self.n[key] = self.n.get(key, 0) + 1
        return timed

    def __exit__(self, *exc: object) -> None:
        for owner, attr, fn in reversed(self._undo):
            setattr(owner, attr, fn)

    def rows(self, duration_s: float) -> dict[str, dict[str, float]]:
        return {k: {"s": round(v, 3), "calls": self.n[k],
                    "ms_each": round(1e3 * v / max(self.n[k], 1), 2),
                    "over_duration": round(v / max(duration_s, 1e-9), 3)}
                for k, v in sorted(self.s.items(), key=lambda kv: -kv[1])}


def run_one(name: str, model_path: Path, video_dir: Path, out_dir: Path,
            breakdown: bool = False) -> dict[str, object]:
    video = video_dir / "video.mp4"
    base_fps = _decode_fps(video)
    out = out_dir / f"{name}.smtut"
    bd = Breakdown()
    t0 = time.perf_counter()
    if breakdown:
        with bd:
            rep = extract(video, model_path, out, ExtractOptions(
                intrinsics=video_dir / "intrinsics.json", quiet=True))
    else:
        rep = extract(video, model_path, out, ExtractOptions(
            intrinsics=video_dir / "intrinsics.json", quiet=True))
    wall = time.perf_counter() - t0
    seq = rep.sequence
    assert seq is not None
    truth = Truth.load(video_dir)
    model = load_model(model_path)
    rigid = rigid_model_from_parts(model.parts, "assembly")
    diag = float(np.linalg.norm(np.ptp(rigid.bounds, axis=0)))
    sc = score(seq, truth, rigid.centre, diag)
    tj = json.loads((video_dir / "truth.json").read_text())
    last = truth.n_frames - 1
    frames = np.load(video_dir / "truth_frames.npz")
    key = "footprints" if "footprints" in frames else "object_masks"
    k = load_intrinsics(video_dir / "intrinsics.json")
    iou = mask_iou(render_mask(rigid, seq.poses[last], k), unpack_masks(frames[key][last],
                                                                         tj["width"]))
    t = rep.timings_s
    track_s = t.get("track + detect", 0.0)
    n = len(seq.poses)
    pure = max(track_s - seq.register_s, 1e-9)
    dur = max(rep.video_duration_s, 1e-9)
    out_row: dict[str, object] = {
        "video": name, "frames": truth.n_frames, "steps": len(truth.steps),
        "exact": sc.exact, "step_accuracy": round(sc.step_accuracy, 3),
        "kendall_tau": round(sc.kendall_tau, 3),
        "median_removal_error_frames": sc.median_removal_error_frames,
        "median_rotation_error_deg": round(sc.median_rotation_error_deg, 2),
        "p90_rotation_error_deg": round(sc.p90_rotation_error_deg, 2),
        "median_translation_error_share": round(sc.median_translation_error_share, 4),
        "registration_iou": round(iou, 3), "registrations": seq.registrations,
        "track_detect_fps": round(n / pure, 1),
        "track_detect_fps_with_registration": round(n / max(track_s, 1e-9), 1),
        "decode_fps_baseline": round(base_fps, 1),
        "track_vs_decode": round((n / pure) / base_fps, 3),
        "label_fps": round(rep.label_frames / max(t.get("labels", 0.0), 1e-9), 1),
        "texture_s": round(t.get("texture", 0.0), 2),
        "stages_s": {kk: round(v, 2) for kk, v in t.items()},
        "stages_over_duration": {kk: round(v / dur, 3) for kk, v in t.items()},
        "registration_and_hand_fits_s": round(seq.register_s, 2),
        "video_duration_s": round(rep.video_duration_s, 2),
        "total_over_duration": round(wall / dur, 2),
        "got": [list(s.parts) for s in seq.steps], "want": truth.steps,
    }
    if breakdown:
        out_row["breakdown"] = bd.rows(dur)
        if bd.missing:
            out_row["breakdown_missing"] = bd.missing
    return out_row


def _reference_add_view(baker: TextureBaker, rgb: np.ndarray, k: Intrinsics, T: np.ndarray,
                        depth_m: np.ndarray, exclude: np.ndarray, present: list[bool]) -> None:
    """The plain definition of one view's votes (the baker before it was tuned): every texel
    projected in camera axes, kept in the image, on the depth and off the hand, weighed by
    cos^2 of its view angle."""
    from extractor.output.texture import MIN_COS

    h, w = depth_m.shape
    R, t = T[:3, :3], T[:3, 3]
    img = rgb.astype(np.float64)
    for i, part in enumerate(baker.parts):
        if not present[i]:
            continue
        pc = part.texel_pos @ R.T + t
        z = pc[:, 2]
        ok = z > 1e-6
        zs = np.where(ok, z, 1)
        ui = np.round(np.where(ok, k.fx * pc[:, 0] / zs + k.cx, -1)).astype(np.int64)
        vi = np.round(np.where(ok, k.fy * pc[:, 1] / zs + k.cy, -1)).astype(np.int64)
        ok &= (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        idx = np.flatnonzero(ok)
        uu, vv = ui[idx], vi[idx]
        d = depth_m[vv, uu]
        keep = (d > 0) & (np.abs(d - z[idx]) < 0.004 + 0.01 * z[idx]) & ~exclude[vv, uu]
        n_cam = part.texel_normal[idx] @ R.T
        view = -pc[idx] / np.linalg.norm(pc[idx], axis=1, keepdims=True)
        cos = np.abs((n_cam * view).sum(1))
        keep &= cos > MIN_COS
        idx, uu, vv, cos = idx[keep], uu[keep], vv[keep], cos[keep]
        baker._acc[i][idx] += img[vv, uu] * (cos * cos)[:, None]
        baker._w[i][idx] += cos * cos


def bake_vs_reference(model_path: Path, video_dir: Path, n_views: int = 24,
                      repeats: int = 3) -> dict[str, object]:
    """Texture baking on the TRUE poses, part presence and hand masks of ``n_views`` frames:
    the baker's time per view against the plain reference in the same process (interleaved,
    best of ``repeats``), and the largest difference of their texel weights."""
    import cv2
    import moderngl

    truth = json.loads((video_dir / "truth.json").read_text())
    frames = np.load(video_dir / "truth_frames.npz")
    k = load_intrinsics(video_dir / "intrinsics.json")
    model = load_model(model_path)
    order = [str(p) for p in frames["part_ids"]]
    ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    views = []
    try:
        r = PartRenderer(ctx, [MeshPart(np.asarray(p.mesh.vertices), np.asarray(p.mesh.faces),
                                        name=p.id) for p in model.parts], k.width, k.height)
        with FrameStore(video_dir / "video.mp4") as store:
            for f in np.linspace(0, truth["n_frames"] - 1, n_views).astype(int):
                T = np.asarray(truth["poses"][f], float)
                present = [bool(frames["part_in_place"][f, order.index(p.id)])
                           for p in model.parts]
                out = r.render(k, T, visible=np.array(present))
                assert out.depth_m is not None
                views.append((cv2.cvtColor(store[f], cv2.COLOR_BGR2RGB), T, out.depth_m,
                              unpack_masks(frames["hand_masks"][f], truth["width"]), present))
        r.release()
    finally:
        ctx.release()
    t0 = time.perf_counter()
    parts = [unwrap_part(p.id, p.mesh, (0.5, 0.5, 0.5), 256) for p in model.parts]
    unwrap_s = time.perf_counter() - t0
    best = {"baker": float("inf"), "reference": float("inf")}
    bakers: dict[str, TextureBaker] = {}
    for _ in range(repeats):
        for name in best:
            b = TextureBaker(parts)
            t0 = time.perf_counter()
            for rgb, T, depth, hand, present in views:
                if name == "baker":
                    b.add_view(rgb, k, T, depth, exclude=hand, present=present)
                else:
                    _reference_add_view(b, rgb, k, T, depth, hand, present)
            best[name] = min(best[name], time.perf_counter() - t0)
            bakers[name] = b
    t0 = time.perf_counter()
    bakers["baker"].finish()
    finish_s = time.perf_counter() - t0
    # relative: the true poses in truth.json are rotations to ~1e-7 only, and the baker's
    # model-frame view angle takes R as a rotation, so the weights agree to about that
    dw = max(float((np.abs(a - c) / np.maximum(c, 1e-12)).max())
             for a, c in zip(bakers["baker"]._w, bakers["reference"]._w, strict=True))
    flips = sum(int(((a > 0) != (c > 0)).sum())
                for a, c in zip(bakers["baker"]._w, bakers["reference"]._w, strict=True))
    return {"video": video_dir.name, "views": n_views,
            "texels": sum(len(p.texel_pos) for p in parts),
            "unwrap_s": round(unwrap_s, 3),
            "add_view_ms": round(1e3 * best["baker"] / n_views, 2),
            "reference_add_view_ms": round(1e3 * best["reference"] / n_views, 2),
            "add_view_vs_reference": round(best["baker"] / best["reference"], 3),
            "inpaint_s": round(finish_s, 3), "max_relative_weight_difference": float(f"{dw:.2g}"),
            "texels_seen_by_one_only": flips}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[11, 12])
    ap.add_argument("--car-dir", type=Path, help="an existing synth video of the car")
    ap.add_argument("--car-seed", type=int, default=1)
    ap.add_argument("--car-seeds", type=int, nargs="*",
                    help="several car videos, e.g. 1 2 3 7 (--car-seed's one by default); "
                         "seed 1 is the bundled sample's, the others were never tuned on "
                         "unless the notes say so")
    ap.add_argument("--held-out", type=int, nargs="*", default=[],
                    help="car seeds never diagnosed on, reported on their own line")
    ap.add_argument("--no-car", action="store_true")
    ap.add_argument("--keep", type=Path, help="keep videos and packages here")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time the pieces inside the stages (see the module docstring)")
    ap.add_argument("--bake", action="store_true",
                    help="also time texture baking on the true poses of each video against "
                         "the plain reference implementation, in the same process")
    args = ap.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="stepmirror-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    small = make_small_model(root / "small.glb")
    runs: list[tuple[str, Path, Path]] = []
    for seed in args.seeds:
        for diff in ("easy", "medium"):
            d = root / f"small-{diff}-{seed}"
            if not (d / "truth.json").is_file():
                generate(small, d, SynthSettings(seed=seed, difficulty=diff))
            runs.append((d.name, small, d))
    car_dirs = [] if args.no_car else (
        [args.car_dir] if args.car_dir else
        [root / f"car-follow-{s}" for s in (args.car_seeds or [args.car_seed])])
    held_out = [] if args.no_car else [root / f"car-follow-{s}" for s in args.held_out]
    car_dirs += [d for d in held_out if d not in car_dirs]
    for d in car_dirs:
        if not (d / "truth.json").is_file():
            # filmed like the bundled sample: in the author's order (parts.json), so the
            # truth's steps are the author's, by a camera that turns to show each step
            seed = int(d.name.rsplit("-", 1)[1])
            generate(CAR, d, SynthSettings(seed=seed, difficulty="easy", plan="stated",
                                           camera="follow"))
        runs.append((f"car-{d.name}", CAR, d))
    results = []
    for name, model_path, d in runs:
        r = run_one(name, model_path, d, root, args.breakdown)
        results.append(r)
        print(json.dumps({k: v for k, v in r.items() if k not in ("got", "want", "breakdown")}),
              flush=True)
        if "breakdown" in r:
            for piece, row in r["breakdown"].items():  # type: ignore[attr-defined]
                print(f"    {piece:<34} {row['s']:7.2f} s  {row['calls']:5d} x "
                      f"{row['ms_each']:7.2f} ms  = {row['over_duration']:.3f}x duration",
                      flush=True)
        if args.bake:
            print("  bake: " + json.dumps(bake_vs_reference(model_path, d)), flush=True)
        if not r["exact"]:
            print(f"  got  {r['got']}\n  want {r['want']}", flush=True)
    held = {f"car-{d.name}" for d in held_out}
    _summary("suite", [r for r in results if r["video"] not in held])
    _summary("held-out", [r for r in results if r["video"] in held])
    _stage_table(results)
    return 0


def _summary(title: str, results: list[dict[str, object]]) -> None:
    """One line: the share of steps in the right position over ``results``' videos."""
    if not results:
        return
    sizes = [len(r["want"]) for r in results]  # type: ignore[arg-type]
    steps = sum(sizes)
    accs = [float(r["step_accuracy"]) for r in results]  # type: ignore[arg-type]
    right = float(np.dot(accs, sizes))
    print(f"{title}: {right / max(steps, 1):.1%} of {steps} steps in the right position; "
          f"{sum(bool(r['exact']) for r in results)}/{len(results)} videos exact; "
          f"median Kendall tau {np.median([r['kendall_tau'] for r in results]):.3f}")


def _stage_table(results: list[dict[str, object]]) -> None:
    """Which stages dominate: each stage's mean share of the total and multiple of the
    video's duration over the videos run, and the floor the other stages leave."""
    if not results:
        return
    names: list[str] = []
    for r in results:
        names += [k for k in r["stages_s"] if k not in names]  # type: ignore[attr-defined]
    print(f"  {'stage':<16} {'share of total':>14} {'x duration':>11}")
    for k in names:
        share = np.mean([r["stages_s"].get(k, 0.0) /  # type: ignore[attr-defined]
                         max(sum(r["stages_s"].values()), 1e-9)  # type: ignore[attr-defined]
                         for r in results])
        over = np.mean([r["stages_over_duration"].get(k, 0.0)  # type: ignore[attr-defined]
                        for r in results])
        print(f"  {k:<16} {share:>13.1%} {over:>10.3f}x")
    total = np.mean([float(r["total_over_duration"]) for r in results])  # type: ignore[arg-type]
    outputs = ("labels", "texture", "package")
    floor = np.mean([sum(v for k, v in r["stages_over_duration"].items()  # type: ignore[attr-defined]
                         if k not in outputs) for r in results])
    print(f"  total {total:.2f}x the video's duration; without labels, texture and package "
          f"(the other stages alone) {floor:.2f}x")


if __name__ == "__main__":
    raise SystemExit(main())
