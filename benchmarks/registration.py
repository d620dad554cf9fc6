"""Registration benchmark: the pipeline's first-pose call, current code vs a baseline revision.

    .venv/bin/python benchmarks/registration.py [--reps 5] [--baseline-rev 9dcfc96]

A synthetic video of the four-part test model (tests/pipeline/synth_small, seed 11, easy,
15 fps) is generated in a temporary folder; its last frame is registered the way the pipeline
does it (extractor.pipeline.register.register_first with the pipeline's GL mask renderer and
the truth hand mask as exclusion). The baseline is ``extractor/vision/registration.py`` as of
``--baseline-rev``, loaded from git into this same process, so both run on the same machine
load, interleaved; figures are medians of ``--reps`` runs.

Printed per variant: the first call of a fresh Registrar (it builds the view bank, as once per
video) and a second call on the same Registrar (a re-registration), CPU and wall seconds of
the whole register_first and wall seconds inside Registrar.register (the rest is
register_first's own work: the colour mask, the turned candidates and their scores), the
ratio new/old, and how far the new pose is from the baseline's (rotation degrees, translation
relative to the model's diameter). Then one tracker refine (5 Newton steps, one silhouette
each) with the pipeline's GL masks vs silhouette.AtlasMaskRenderer as the tracker's renderer
(drawn over the object's rectangle only), interleaved medians, and how far their poses differ.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import moderngl
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from extractor.geometry.model import load_model  # noqa: E402
from extractor.pipeline import register as pipeline_register  # noqa: E402
from extractor.pipeline.colours import part_colours  # noqa: E402
from extractor.pipeline.gl_masks import GLMaskRenderer  # noqa: E402
from extractor.pipeline.run import ExtractOptions  # noqa: E402
from extractor.render.renderer import MeshPart, PartRenderer  # noqa: E402
from extractor.synth.generate import SynthSettings, generate, unpack_masks  # noqa: E402
from extractor.vision import registration as current  # noqa: E402
from extractor.vision.camera import load_intrinsics  # noqa: E402
from extractor.vision.silhouette import rigid_model_from_parts  # noqa: E402
from extractor.vision.tracker import RegionTracker, TrackerSettings  # noqa: E402
from extractor.vision.video import FrameStore  # noqa: E402
from tests.pipeline.synth_small import make_small_model  # noqa: E402


def baseline_module(rev: str) -> types.ModuleType:
    src = subprocess.run(["git", "-C", str(ROOT), "show",
                          f"{rev}:extractor/vision/registration.py"],
                         check=True, capture_output=True, text=True).stdout
    spec = importlib.util.spec_from_loader("_registration_baseline", loader=None)
    assert spec is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[mod.__name__] = mod  # dataclasses look their module up
    exec(compile(src, f"{rev}:registration.py", "exec"), mod.__dict__)
    return mod


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a[:3, :3] @ b[:3, :3].T) - 1) / 2
    return math.degrees(math.acos(float(np.clip(c, -1, 1))))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--baseline-rev", default="9dcfc96")
    args = ap.parse_args()
    variants = {"old": baseline_module(args.baseline_rev), "new": current}

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        model_path = make_small_model(root / "small.glb")
        video_dir = root / "v"
        print("generating the synthetic video ...", file=sys.stderr)
        generate(model_path, video_dir, SynthSettings(seed=11, difficulty="easy", fps=15.0))
        store = FrameStore(video_dir / "video.mp4", work_width=ExtractOptions().work_width)
        info = store.info
        frame = store[info.frame_count - 1]
        store.close()
        truth = np.load(video_dir / "truth_frames.npz")
        hand_full = unpack_masks(truth["hand_masks"][info.frame_count - 1], info.width)
        import cv2

        hands = cv2.resize(hand_full.astype(np.uint8), (info.work_width, info.work_height),
                           interpolation=cv2.INTER_NEAREST) > 0
        k = load_intrinsics(video_dir / "intrinsics.json").scaled(info.work_width,
                                                                   info.work_height)
        model = load_model(model_path)
        colours = part_colours(model_path, list(model.ids))

    ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    rigid = rigid_model_from_parts(model.parts, "assembly")
    masks = GLMaskRenderer(ctx, rigid)
    renderer = PartRenderer(ctx, [MeshPart(p.vertices, p.faces,
                                           colours.get(p.name, (0.6, 0.6, 0.6)), name=p.name)
                                  for p in rigid.parts], k.width, k.height)
    visible = np.ones(len(rigid.parts), bool)
    cols = [colours[p] for p in sorted(colours)]

    def run(mod: types.ModuleType) -> tuple[list[float], np.ndarray]:
        pipeline_register.grabcut_mask = mod.grabcut_mask
        tracker = RegionTracker(k, TrackerSettings(), masks)
        registrar = mod.Registrar(k, renderer=masks)
        inside = [0.0]
        register = registrar.register

        def timed(*a: object, **kw: object) -> object:
            w0 = time.perf_counter()
            try:
                return register(*a, **kw)
            finally:
                inside[0] += time.perf_counter() - w0

        registrar.register = timed
        out = []
        pose = np.eye(4)
        for _ in range(2):  # first call builds the bank; the second is a re-registration
            c0, w0 = time.process_time(), time.perf_counter()
            inside[0] = 0.0
            pose = pipeline_register.register_first(frame, rigid, registrar, tracker, renderer,
                                                    k, visible, cols, exclusion=hands).pose
            out += [time.process_time() - c0, time.perf_counter() - w0, inside[0]]
        if hasattr(registrar, "release"):
            registrar.release()
        return out, pose

    times: dict[str, list[list[float]]] = {v: [] for v in variants}
    poses: dict[str, np.ndarray] = {}
    run(variants["new"])  # warm-up: GL programs, imports
    for r in range(args.reps):
        order = list(variants) if r % 2 == 0 else list(variants)[::-1]
        for name in order:
            t, poses[name] = run(variants[name])
            times[name].append(t)
    pipeline_register.grabcut_mask = current.grabcut_mask

    # the tracker's refine (5 Newton steps, a silhouette each) with the pipeline's GL masks
    # vs the atlas drawn over the object's rectangle only (silhouette.AtlasMaskRenderer)
    from extractor.vision.silhouette import AtlasMaskRenderer

    atlas = AtlasMaskRenderer(ctx, max_side_px=2048)
    start = poses["new"].copy()
    start[:3, 3] += 0.02 * rigid.diameter
    refine_t: dict[str, list[float]] = {"pipeline GL masks": [], "cropped atlas": []}
    ends: dict[str, np.ndarray] = {}
    pair = (("pipeline GL masks", masks), ("cropped atlas", atlas))
    for r in range(max(3, args.reps)):
        for name, rend in pair if r % 2 == 0 else pair[::-1]:
            tr = RegionTracker(k, TrackerSettings(), rend)
            tr.init_histograms(frame, rend(rigid, poses["new"], k), hands)
            w0 = time.perf_counter()
            for _ in range(10):
                ends[name] = tr.refine(frame, rigid, start, hands).pose
            refine_t[name].append((time.perf_counter() - w0) / 10)
    atlas.release()
    masks.release()
    renderer.release()
    ctx.release()

    labels = ["first call CPU s", "first call wall s", "  in Registrar.register s",
              "re-registration CPU s", "re-registration wall s", "  in Registrar.register s"]
    med = {v: [statistics.median(t[i] for t in times[v]) for i in range(len(labels))]
           for v in variants}
    print(f"registration of the last frame ({info.work_width}x{info.work_height}), "
          f"{args.reps} interleaved reps, medians; baseline = {args.baseline_rev}")
    for i, lab in enumerate(labels):
        print(f"  {lab:24s} old {med['old'][i]:6.3f}  new {med['new'][i]:6.3f}  "
              f"ratio new/old {med['new'][i] / med['old'][i]:.2f}")
    d_rot = angle_deg(poses["new"], poses["old"])
    d_t = float(np.linalg.norm(poses["new"][:3, 3] - poses["old"][:3, 3])) / rigid.diameter
    print(f"  pose new vs old: {d_rot:.2f} deg, translation {100 * d_t:.2f} % of the diameter")
    a, b = (statistics.median(v) for v in refine_t.values())
    e = ends["cropped atlas"], ends["pipeline GL masks"]
    print(f"tracker refine (one call), pipeline GL masks {1e3 * a:.1f} ms, cropped atlas "
          f"{1e3 * b:.1f} ms: ratio {b / a:.2f}; poses {angle_deg(*e):.3f} deg apart")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
