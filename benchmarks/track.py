"""Tracking throughput: the region tracker on the real box clip and on a synthetic sequence.

    .venv/bin/python benchmarks/track.py [--shared ../shared] [--frames N]

Prints frames per second of tracking alone (registration and decoding excluded; histogram
updates included), per sequence, next to a naive baseline measured in the same run: the same
tracker computing the colour posterior of EVERY pixel of the frame at every Newton step
(the full-image per-pixel formulation) instead of only the pixels on the correspondence
lines. Also prints the synthetic sequence's pose error against its ground truth.
A third sequence tracks the 34-part toy car (15k faces) of assets/: one hypothesis and five
(the assembly plus four "without part k" models, as the extraction pipeline runs them), with
the cached contour views against the direct per-step silhouette rendering as baseline.
Goal: >= 30 fps at 640x360 on a 2-core machine.

``--car-video DIR`` (a ``stepmirror synth`` folder of the car) runs instead the backward
pass of the extractor (extractor.pipeline.sequence) from ``--from-frame`` to the last frame,
records the inputs of its hot spots, and replays them on the code of ``--baseline-rev`` (loaded
from git into this process) and on the current code, interleaved, medians of ``--reps``:
the tracker's track_step (every hypothesis of every frame), the part colour models' update,
the GL silhouette masks (the pass's poses, random part subsets, frame size) and the
per-part index image (the baseline is extractor.render.PartRenderer, which the pass used
before render.part_index.PartIndexRenderer). Printed: ms per call, ratio new/baseline, and
whether every output is bit-identical.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
import types
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from extractor.vision.camera import Intrinsics  # noqa: E402
from extractor.vision.registration import Registrar, rotation_error_deg  # noqa: E402
from extractor.vision.silhouette import (  # noqa: E402
    ContourSamples,
    load_rigid_model,
    render_colour,
    render_mask,
)
from extractor.vision.tracker import RegionTracker, TrackerSettings, colour_bins  # noqa: E402
from extractor.vision.video import FrameStore  # noqa: E402
from tests.vision.rigid_scenes import K_640, background, frame, pose_at, toy_model  # noqa: E402


class FullImageTracker(RegionTracker):
    """Baseline: per-pixel posteriors of the whole frame each step, then read on the lines."""

    def _line_codes(self, frame_bgr: np.ndarray, exclusion: np.ndarray | None,
                    cs: ContourSamples, offsets_px: np.ndarray) -> np.ndarray:
        # the per-pixel posterior image of the whole frame, at every step and hypothesis
        self.posterior = self.histograms.p_fg[colour_bins(frame_bgr, self.histograms.bits)]
        return super()._line_codes(frame_bgr, exclusion, cs, offsets_px)


def run_sequence(tracker: RegionTracker, frames: list[np.ndarray], model, pose0: np.ndarray
                 ) -> tuple[float, list[np.ndarray], list[float]]:
    pose = pose0
    poses, confs = [], []
    t0 = time.perf_counter()
    for f in frames:
        r = tracker.track_step(f, [model], pose)[0]
        pose = r.pose
        poses.append(pose)
        confs.append(r.confidence)
    return len(frames) / (time.perf_counter() - t0), poses, confs


def bench(name: str, k: Intrinsics, frames: list[np.ndarray], model, first: np.ndarray,
          pose0: np.ndarray, mask0: np.ndarray) -> list[np.ndarray]:
    fast = RegionTracker(k)
    fast.init_histograms(first, mask0)
    fps, poses, confs = run_sequence(fast, frames, model, pose0)
    naive = FullImageTracker(k)
    naive.init_histograms(first, mask0)
    fps_naive, _, _ = run_sequence(naive, frames, model, pose0)
    print(f"{name}: {len(frames)} frames at {k.width}x{k.height}: {fps:.1f} fps "
          f"({1000 / fps:.1f} ms/frame); full-image baseline {fps_naive:.1f} fps; "
          f"ratio {fps / fps_naive:.2f}x; confidence median {np.median(confs):.2f} "
          f"min {np.min(confs):.2f}")
    return poses


def bench_car(path: Path, n: int, rng: np.random.Generator) -> None:
    car = load_rigid_model(path)
    cols = rng.uniform(40, 230, (len(car.parts), 3))[car.face_part]
    bg = background(rng)
    k2 = K_640.scaled(1280, 720)
    big_bg = cv2.resize(bg, (1280, 720), interpolation=cv2.INTER_NEAREST)
    truth = [pose_at(car.diameter * 2.2, 0.5 + 0.8 * i / n, 0.5 + 0.3 * i / n, 0.1,
                     target=car.centre) for i in range(n + 1)]
    frames = [cv2.resize(render_colour(car, T, k2, cols, background=big_bg), (640, 360),
                         interpolation=cv2.INTER_AREA) for T in truth]
    hyps = [car] + [car.without(p.name) for p in car.parts[:4]]
    for n_h in (1, 5):
        fps = {}
        for source in ("views", "direct"):
            tr = RegionTracker(K_640, TrackerSettings(contour_source=source))
            tr.init_histograms(frames[0], render_mask(car, truth[0], K_640))
            pose = truth[0]
            t0 = time.perf_counter()
            m = n if source == "views" or n_h == 1 else max(3, n // 10)  # direct is slow
            for f in frames[1:m + 1]:
                pose = tr.track_step(f, hyps[:n_h], pose)[0].pose
            fps[source] = m / (time.perf_counter() - t0)
        print(f"toy car ({len(car.parts)} parts, {len(car.faces)} faces), {n_h} hypothes"
              f"{'i' if n_h == 1 else 'e'}s: {fps['views']:.1f} fps with cached contour views "
              f"(first visits of a direction included); direct per-step rendering "
              f"{fps['direct']:.2f} fps; ratio {fps['views'] / fps['direct']:.1f}x")


def baseline_module(rev: str, path: str) -> types.ModuleType:
    """``path`` (a module file of this repository) as of ``rev``, as a separate module."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True,
                         capture_output=True, text=True).stdout
    name = "_baseline_" + path[:-3].replace("/", "_")
    mod = types.ModuleType(name)
    sys.modules[name] = mod  # dataclasses look their module up
    exec(compile(src, f"{rev}:{path}", "exec"), mod.__dict__)
    return mod


def interleaved(fns: dict[str, Callable[[], object]], reps: int) -> dict[str, float]:
    """Median wall seconds of each function, run in turn ``reps`` times."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def _report(name: str, t: dict[str, float], calls: int, same: bool, unit: str = "call") -> None:
    print(f"{name}: baseline {1e3 * t['old'] / calls:.2f} ms/{unit}, current "
          f"{1e3 * t['new'] / calls:.2f} ms/{unit}, ratio {t['new'] / t['old']:.3f}; "
          f"{calls} {unit}s; outputs bit-identical: {same}")


def bench_backward_pass(video_dir: Path, start: int, rev: str, reps: int) -> None:
    import moderngl

    from extractor.geometry import load_model
    from extractor.geometry.graph import build_graph
    from extractor.pipeline import part_colours as colours_now
    from extractor.pipeline import sequence as sq
    from extractor.pipeline.colours import part_colours
    from extractor.pipeline.gl_masks import GLMaskRenderer
    from extractor.pipeline.hands import default_hand_segmenter
    from extractor.render.part_index import PartIndexRenderer
    from extractor.render.renderer import Light, PartRenderer
    from extractor.render.renderer import MeshPart as RenderPart
    from extractor.vision import tracker as tracker_now
    from extractor.vision.camera import load_intrinsics

    model_path = ROOT / "assets" / "toy_car" / "toy_car.glb"
    ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    model = load_model(model_path)
    graph = build_graph(model, ctx)
    store = FrameStore(video_dir / "video.mp4", work_width=640)
    k = load_intrinsics(video_dir / "intrinsics.json").scaled(store.info.work_width,
                                                              store.info.work_height)
    ex = sq.SequenceExtractor(model, graph, k, ctx, default_hand_segmenter(),
                              colours=part_colours(model_path, list(model.ids)))
    # record the hot spots' inputs during the pass
    steps: list[dict[str, Any]] = []
    updates: list[tuple[np.ndarray, ...]] = []
    poses: list[np.ndarray] = []
    track_step = tracker_now.RegionTracker.track_step
    update = colours_now.PartColourModels.update

    def rec_track(self: Any, frame: Any, hyps: Any, prev: Any, exclusion: Any = None,
                  learn: bool = True) -> Any:
        steps.append({"frame": frame, "hyps": [tuple(p.name for p in h.parts) for h in hyps],
                      "prev": prev.copy(), "exclusion": exclusion, "learn": learn,
                      "fg": self.histograms.fg.copy(), "bg": self.histograms.bg.copy(),
                      "settings": self.settings})
        out = track_step(self, frame, hyps, prev, exclusion, learn)
        poses.append(out[0].pose)
        return out

    def rec_update(self: Any, bins: Any, part_index: Any, region: Any, parts: Any,
                   exclude: Any = None, rate: Any = None) -> Any:
        updates.append((bins, part_index, region, np.asarray(parts), exclude))
        return update(self, bins, part_index, region, parts, exclude, rate)

    tracker_now.RegionTracker.track_step = rec_track  # type: ignore[method-assign,assignment]
    colours_now.PartColourModels.update = rec_update  # type: ignore[method-assign]
    try:
        t0 = time.perf_counter()
        seq = ex.run(store.info.frame_count - start, lambda i: store[i + start])
        wall = time.perf_counter() - t0
    finally:
        tracker_now.RegionTracker.track_step = track_step  # type: ignore[method-assign]
        colours_now.PartColourModels.update = update  # type: ignore[method-assign]
    n = len(seq.poses)
    print(f"backward pass of {video_dir} from frame {start}: {n} frames, "
          f"{n / max(wall - seq.register_s, 1e-9):.1f} fps without registration and hand "
          f"fits (this run, with recording)")

    # the tracker: every recorded frame's hypotheses from the recorded state
    mods = {"old": baseline_module(rev, "extractor/vision/tracker.py"), "new": tracker_now}
    state: dict[str, Any] = {
        v: (m, m.RegionTracker(ex.k, ex.settings.tracker, GLMaskRenderer(ctx, ex.rigid)), {})
        for v, m in mods.items()}
    results: dict[str, list[tuple[object, ...]]] = {}

    def replay(v: str) -> None:
        mod, tr, models = state[v]
        out = []
        for r in steps:
            hyps = [models.setdefault(h, ex.rigid.subset(list(h), "+".join(h)))
                    for h in r["hyps"]]
            tr.histograms = mod.ColourHistograms(tr.settings.hist_bits, r["fg"].copy(),
                                                 r["bg"].copy())
            tr.settings = r["settings"]
            res = tr.track_step(r["frame"], hyps, r["prev"], r["exclusion"], r["learn"])
            out.append(tuple(x.pose.tobytes() for x in res)
                       + tuple(x.confidence for x in res) + (tr.histograms.fg.tobytes(),))
        results[v] = out

    for v in mods:
        replay(v)  # the contour views of every hypothesis are built here, not timed below
    t = interleaved({v: partial(replay, v) for v in mods}, reps)
    _report("track_step (all hypotheses of a frame)", t, len(steps),
            results["old"] == results["new"], "frame")

    # the part colour models
    cmods = {"old": baseline_module(rev, "extractor/pipeline/part_colours.py"),
             "new": colours_now}
    cres: dict[str, object] = {}

    def learn(v: str) -> None:
        m = cmods[v].PartColourModels(len(ex.ids), ex.colours.bits)
        for u in updates:
            m.update(*u)
        cres[v] = (m.fg.tobytes(), m.bg.tobytes(), m._p_fg.tobytes())

    t = interleaved({v: partial(learn, v) for v in cmods}, reps)
    _report("part colours update", t, len(updates), cres["old"] == cres["new"])

    # GL silhouettes of the pass's poses, random subsets of the parts (as hypotheses)
    gl_old = baseline_module(rev, "extractor/pipeline/gl_masks.py")
    masks = {"old": gl_old.GLMaskRenderer(ctx, ex.rigid), "new": GLMaskRenderer(ctx, ex.rigid)}
    rng = np.random.default_rng(0)
    names = [p.name for p in ex.rigid.parts]
    subsets = [ex.rigid if j % 3 == 0 else ex.rigid.subset(
        [nm for nm, keep in zip(names, rng.random(len(names)) < 0.8, strict=True) if keep])
        for j in range(len(poses))]
    mres: dict[str, list[bytes]] = {}

    def draw_masks(v: str) -> None:
        mres[v] = [masks[v](m, T, ex.k).tobytes() for m, T in zip(subsets, poses, strict=True)]

    t = interleaved({v: partial(draw_masks, v) for v in masks}, reps)
    _report(f"GL silhouette mask {ex.k.width}x{ex.k.height}", t, len(poses),
            mres["old"] == mres["new"])

    # the per-part index image of the evidence pass, at the stats resolution
    parts = [RenderPart(p.vertices, p.faces, name=p.name) for p in ex.rigid.parts]
    ks = ex.ks
    index: dict[str, Any] = {"old": PartRenderer(ctx, parts, ks.width, ks.height),
             "new": PartIndexRenderer(ctx, parts, ks.width, ks.height)}
    visible = [rng.random(len(parts)) < (1.0 if j % 3 == 0 else 0.7) for j in range(len(poses))]
    ires: dict[str, list[bytes]] = {}

    def draw_index(v: str) -> None:
        out = []
        for T, vis in zip(poses, visible, strict=True):
            index[v].draw(ks, T, visible=vis, light=Light())
            pi = index[v].read(color=False, depth=False, index=True).part_index
            assert pi is not None
            out.append(pi.tobytes())
        ires[v] = out

    t = interleaved({v: partial(draw_index, v) for v in index}, reps)
    _report(f"part index image {ks.width}x{ks.height} (baseline: PartRenderer)", t,
            len(poses), ires["old"] == ires["new"])
    for r in list(masks.values()) + list(index.values()):
        r.release()
    ex.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--frames", type=int, default=150, help="frames per sequence")
    ap.add_argument("--car-video", type=Path,
                    help="a synth video folder of the car: benchmark the backward pass only")
    ap.add_argument("--from-frame", type=int, default=1300)
    ap.add_argument("--baseline-rev", default="185d473",
                    help="git revision of the baseline code (tracker, part colours, masks)")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    if args.car_video is not None:
        bench_backward_pass(args.car_video, args.from_frame, args.baseline_rev, args.reps)
        return 0

    # synthetic: the toy object on a textured background, known trajectory, 640x360
    rng = np.random.default_rng(11)
    model = toy_model()
    bg = background(rng)
    n = args.frames
    truth = [pose_at(45 + 4 * np.sin(3 * i / n), 0.5 + 1.5 * i / n, 0.3 + 0.5 * i / n,
                     0.2 - 0.6 * i / n, (3 * np.sin(2 * i / n), 1 - 2 * i / n, 0))
             for i in range(n + 1)]
    frames = [frame(model, T, K_640, rng, bg) for T in truth]
    poses = bench("synthetic", K_640, frames[1:], model, frames[0], truth[0],
                  render_mask(model, truth[0], K_640))
    rot = [rotation_error_deg(p, t) for p, t in zip(poses, truth[1:], strict=True)]
    trans = [float(np.linalg.norm(p[:3, 3] - t[:3, 3])) / model.diameter
             for p, t in zip(poses, truth[1:], strict=True)]
    print(f"synthetic pose error: rotation median {np.median(rot):.2f} max {np.max(rot):.2f} "
          f"deg; translation median {100 * np.median(trans):.2f} max "
          f"{100 * np.max(trans):.2f} % of size")

    car_path = ROOT / "assets" / "toy_car" / "toy_car.glb"
    if car_path.is_file():
        bench_car(car_path, min(args.frames, 60), rng)

    folder = args.shared / "real" / "opencv-box"
    if not (folder / "box.mp4").is_file():
        print(f"real clip: skipped ({folder} absent)")
        return 0
    with FrameStore(folder / "box.mp4") as store:
        box = load_rigid_model(folder / "box.ply")
        k = Intrinsics(1578.5, 1771.8, 320, 240, 640, 480).scaled(store.info.work_width,
                                                                 store.info.work_height)
        last = store[len(store) - 1]
        t0 = time.perf_counter()
        tracker = RegionTracker(k)
        reg = Registrar(k).register(last, box, rect=(290, 75, 280, 175), tracker=tracker)
        print(f"real clip: registration {time.perf_counter() - t0:.2f} s (template bank "
              f"included), silhouette IoU {reg.iou:.3f}")
        m = min(args.frames, len(store) - 1)
        real = [store[i] for i in range(len(store) - 2, len(store) - 2 - m, -1)]
        bench("real box clip (backward)", k, real, box, last, reg.pose,
              render_mask(box, reg.pose, k))
    return 0


if __name__ == "__main__":
    sys.exit(main())
