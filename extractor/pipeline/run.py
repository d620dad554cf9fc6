"""The whole extraction: video + model -> sequence -> labels -> texture -> package.

Stages (each with a progress bar and a time in the summary): load the model and compute the
assembly graph and plan; decode the video once at the working resolution; the backward pass
(sequence.py); one circular label clip per step; the video texture; the package.
"""

from __future__ import annotations

import json
import re
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import moderngl
import numpy as np

from extractor.geometry.graph import AssemblyGraph, build_graph
from extractor.geometry.model import AssemblyModel, load_model
from extractor.geometry.names import MAX_PARTS_JSON_BYTES, parts_json_of, read_bounded
from extractor.geometry.plan import SMALL_SHARE, Plan, plan_disassembly
from extractor.output.clips import LabelClip, cut_label_clip
from extractor.output.package import (
    LabelOutput,
    PartOutput,
    StepOutput,
    fov_y_deg,
    texture_mean_rgb,
    write_tutorial,
)
from extractor.output.texture import TextureBaker, UnwrappedPart, unwrap_part
from extractor.pipeline.animation import main_motion, step_animations
from extractor.pipeline.colours import part_colours
from extractor.pipeline.hands import VideoHands, default_hand_segmenter
from extractor.pipeline.regions import project_boxes
from extractor.pipeline.sequence import (
    RecoveredSequence,
    SequenceExtractor,
    SequenceSettings,
    merge_by_plan,
    stderr_progress,
)
from extractor.render.part_index import PartIndexRenderer
from extractor.render.renderer import Light, MeshPart, PartRenderer
from extractor.vision.camera import Intrinsics, load_intrinsics
from extractor.vision.video import DEFAULT_WORK_WIDTH, FrameStore
from player.package import SourceVideo

EXTRACTOR_VERSION = "0.1.0"
_RIM = np.ones((5, 5), np.uint8)


@dataclass(frozen=True)
class ExtractOptions:
    intrinsics: Path | None = None
    hfov_deg: float = 60.0  # used without --intrinsics
    work_width: int = DEFAULT_WORK_WIDTH
    sequence: SequenceSettings = field(default_factory=SequenceSettings)
    texture_px: int = 256
    texture_views: int = 24
    label_px: int = 256
    title: str | None = None
    debug_video: Path | None = None
    quiet: bool = False


@dataclass
class ExtractReport:
    package: Path | None
    sequence: RecoveredSequence | None
    timings_s: dict[str, float]
    video_duration_s: float = 0.0
    label_frames: int = 0
    notes: list[str] = field(default_factory=list)
    label_clips: list[LabelClip | None] = field(default_factory=list)  # one per step
    textures: dict[str, tuple[UnwrappedPart, np.ndarray]] = field(default_factory=dict)
    texture_views: list[int] = field(default_factory=list)  # frames baked into the texture

    def summary(self) -> str:
        total = sum(self.timings_s.values())
        rows = [f"  {k:<14} {v:8.2f} s" for k, v in self.timings_s.items()]
        ratio = total / self.video_duration_s if self.video_duration_s else float("nan")
        rows.append(f"  {'total':<14} {total:8.2f} s  ({ratio:.2f}x the video's duration)")
        return "\n".join(rows)


@contextmanager
def _stage(report: ExtractReport, name: str) -> Iterator[None]:
    t = time.perf_counter()
    try:
        yield
    finally:
        report.timings_s[name] = report.timings_s.get(name, 0.0) + time.perf_counter() - t


def _title_of(names: list[str]) -> str:
    bases = {re.sub(r"[\s_-]*\d+$", "", n) for n in names}
    if len(names) > 1 and len(bases) == 1:
        return f"Add {len(names)} x {bases.pop()}"
    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    return f"Add {shown}"


class _PoseRenderer:
    """Part index and depth renders of the model at tracked poses (labels, texture)."""

    def __init__(self, ctx: moderngl.Context, model: AssemblyModel, k: Intrinsics) -> None:
        self.ids = list(model.ids)
        self.k = k
        meshes = [MeshPart(np.asarray(p.mesh.vertices), np.asarray(p.mesh.faces), name=p.id)
                  for p in model.parts]
        self.r = PartRenderer(ctx, meshes, k.width, k.height)
        # the labels read only the part index: the same pixels at about a third of the time
        # on llvmpipe (render.part_index.PartIndexRenderer)
        self.index_r = PartIndexRenderer(ctx, meshes, k.width, k.height)
        # each part's bounding box (model frame, from the GL vertices), for ``covering``
        self._slot = {p: i for i, p in enumerate(self.ids)}
        verts = [np.asarray(m.vertices, np.float32).reshape(-1, 3).astype(np.float64)
                 for m in meshes]
        self._lo = np.stack([v.min(0) if len(v) else np.zeros(3) for v in verts])
        self._hi = np.stack([v.max(0) if len(v) else np.zeros(3) for v in verts])

    def render(self, pose: np.ndarray, visible: set[str]) -> tuple[np.ndarray, np.ndarray]:
        self.r.draw(self.k, pose, visible=np.array([p in visible for p in self.ids]),
                    light=Light())
        out = self.r.read(color=False, depth=True, index=True)
        assert out.part_index is not None and out.depth_m is not None
        return out.part_index, out.depth_m

    def index(self, pose: np.ndarray, visible: set[str]) -> np.ndarray:
        """The part index image alone (-1 where nothing is drawn)."""
        self.index_r.draw(self.k, pose, visible=np.array([p in visible for p in self.ids]))
        out = self.index_r.read()
        assert out.part_index is not None
        return out.part_index

    def covering(self, pose: np.ndarray, shown: set[str], target: set[str]) -> set[str]:
        """The parts of ``shown`` that can cover a pixel of a ``target`` part at ``pose``:
        those whose projected bounding box (2 px wider than the fill rule reaches) meets
        the targets'. At the targets' pixels an index render of only these equals one of
        all of ``shown`` (a pixel shows the nearest part drawn there, and a part draws only
        inside its projected box), at a fraction of the vertex work. All of ``shown`` when a
        box corner is not in front of the camera (its projection would not bound the part).
        """
        order = sorted(shown, key=self._slot.__getitem__)
        is_target = np.array([p in target for p in order])
        if not is_target.any():
            return set(shown)
        T = np.asarray(pose, np.float64)
        rows = [self._slot[p] for p in order]
        u0, v0, u1, v1, behind = project_boxes(self.k, T, self._lo[rows], self._hi[rows])
        if not np.isfinite(T).all() or behind.any():
            return set(shown)
        u0, u1, v0, v1 = u0 - 2.0, u1 + 2.0, v0 - 2.0, v1 + 2.0
        t_u0, t_u1 = u0[is_target].min(), u1[is_target].max()
        t_v0, t_v1 = v0[is_target].min(), v1[is_target].max()
        meets = (u0 <= t_u1) & (u1 >= t_u0) & (v0 <= t_v1) & (v1 >= t_v0)
        return {p for p, m in zip(order, meets, strict=True) if m}

    def release(self) -> None:
        self.r.release()
        self.index_r.release()


def _placed_at(seq: RecoveredSequence) -> dict[str, int]:
    """Forward frame from which each part sits in place. The parts already there when the
    first seen step begins (frames (0, 0)) arrived at the latest when that step ended."""
    out: dict[str, int] = {}
    for n, s in enumerate(seq.steps):
        end = s.frames[1]
        if s.frames == (0, 0) and n + 1 < len(seq.steps):
            end = seq.steps[n + 1].frames[1]
        for p in s.parts:
            out[p] = end
    return out


def _hands_at(hands: VideoHands, store: FrameStore, seq: RecoveredSequence,
              renderer: _PoseRenderer, f: int) -> np.ndarray:
    """The hand mask of frame ``f``, told where the whole object projects (the hand model
    needs it: inside, skin competes with the object's colours, not the table's)."""
    pose = seq.poses.get(f)
    if pose is None:
        return hands(store[f])
    idx, _ = renderer.render(pose, set(renderer.ids))
    return hands(store[f], idx >= 0)


def _step_groups(model_path: Path, plan: Plan, ids: set[str]) -> list[tuple[str, ...]]:
    """Which parts form one tutorial step: the author's steps in a parts.json beside the
    model when it states them for every part, else the planner's steps."""
    try:
        raw = read_bounded(parts_json_of(model_path))
        if len(raw) <= MAX_PARTS_JSON_BYTES:
            doc = json.loads(raw)
            groups = [tuple(str(p) for p in st.get("parts", [])) for st in doc.get("steps", [])
                      if isinstance(st, dict)]
            if {p for g in groups for p in g} == ids:
                return groups
    except (OSError, ValueError, AttributeError, TypeError, RecursionError):
        pass  # no or an unreadable parts.json only loses the author's grouping
    return [st.parts for st in plan.steps]


def _texture_views(seq: RecoveredSequence, n_views: int, t_track: float) -> list[int]:
    """Confident frames, those without hands first (the hand mask misses some skin, and a
    hand over a part would be baked into it), spread over the video."""
    good = sorted(f for f, c in seq.confidences.items() if c >= t_track)
    if len(good) < n_views:
        good = sorted(seq.confidences, key=lambda f: -seq.confidences[f])[:max(n_views, 1)]
        good.sort()
    clean = [f for f in good if seq.hand_stats.get(f, (0, None))[0] == 0]
    pool = clean if len(clean) >= n_views else good
    if not pool:
        return []
    return sorted({pool[i] for i in np.linspace(0, len(pool) - 1, min(n_views, len(pool)))
                   .astype(int)})


def extract(video: Path, model_path: Path, out: Path, opts: ExtractOptions | None = None,
            sequence_json: Path | None = None) -> ExtractReport:
    """Run everything; raises the input errors of each stage (one-line messages)."""
    opts = opts or ExtractOptions()
    report = ExtractReport(None, None, {})
    prog = _quiet_progress if opts.quiet else stderr_progress
    # the video is decoded on a worker while the model loads and its graph is built (the
    # decode needs nothing of them); "decode video" is then the part of it left to wait for
    decoder = ThreadPoolExecutor(1, thread_name_prefix="decode")
    decoding = decoder.submit(FrameStore, video, work_width=opts.work_width,
                              progress=prog("decode video"))
    decoder.shutdown(wait=False)
    ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    try:
        try:
            with _stage(report, "model + graph"):
                model = load_model(model_path)
                graph: AssemblyGraph = build_graph(model, ctx)
                # build_graph enters and leaves the context (``with ctx``), which leaves no
                # context current afterwards: make ours current again for everything below
                ctx.__enter__()
                plan: Plan = plan_disassembly(graph)
        except BaseException:
            decoding.add_done_callback(_close_store)  # the model's error is the one raised
            raise
        # the texture's charts (xatlas lets go of the GIL) are unwrapped on a worker during
        # the pass: they depend on the model alone
        # the parts' own colours: texture base and fallback (seeded by the model file)
        base = part_colours(Path(model.source) if model.source else Path(), list(model.ids))
        unwrapping = _unwrap_beside(model, opts.texture_px, base)
        with _stage(report, "decode video"):
            store = decoding.result()
        try:
            info = store.info
            report.video_duration_s = info.duration_s
            k_full = (load_intrinsics(opts.intrinsics) if opts.intrinsics else
                      Intrinsics.from_hfov(info.width, info.height, opts.hfov_deg))
            k = k_full.scaled(info.work_width, info.work_height)
            hands = default_hand_segmenter()
            with _stage(report, "track + detect"):
                colours = part_colours(model_path, list(model.ids))
                groups = _step_groups(model_path, plan, set(model.ids))
                ex = SequenceExtractor(model, graph, k, ctx, hands, opts.sequence, colours,
                                       groups)
                try:
                    seq = ex.run(info.frame_count, store.__getitem__, prog("track backwards"))
                finally:
                    ex.close()
                    hands.close()  # its worker for the pass's fits (it segments on)
            seq.steps = merge_by_plan(seq.steps, groups)
            report.sequence = seq
            if sequence_json is not None:
                sequence_json.write_text(json.dumps(seq.to_json()) + "\n")
            renderer = _PoseRenderer(ctx, model, k)
            try:
                steps, parts, textures = _outputs(model, graph, plan, seq, store, k, renderer,
                                                  opts, report, prog, hands, unwrapping,
                                                  base)
            finally:
                renderer.release()
            with _stage(report, "package"):
                report.package = write_tutorial(
                    out, tutorial_id=re.sub(r"[^A-Za-z0-9_.-]+", "-", out.stem) or "tutorial",
                    title=opts.title or model_path.stem.replace("_", " ").title(),
                    parts=parts, steps=steps, extractor_version=EXTRACTOR_VERSION,
                    settings=_settings_json(opts),
                    source_video=SourceVideo(video.name, info.width, info.height, info.fps,
                                             info.duration_s),
                    textures=textures,
                    thumbnail_rgb=cv2.cvtColor(store[info.frame_count - 1], cv2.COLOR_BGR2RGB),
                    description=f"Extracted by stepmirror from {video.name}.")
            if opts.debug_video is not None:
                with _stage(report, "debug video"):
                    _debug_video(opts.debug_video, store, seq, model, k, ctx, hands)
        finally:
            store.close()
    finally:
        ctx.release()
    return report


def _quiet_progress(label: str) -> None:
    return None


def _unwrap_beside(model: AssemblyModel, texture_px: int,
                   base: dict[str, tuple[float, float, float]]) -> Future[list[UnwrappedPart]]:
    """Every part's texture chart (output.texture.unwrap_part), computed on a worker."""
    pool = ThreadPoolExecutor(1, thread_name_prefix="unwrap")
    try:
        return pool.submit(lambda: [unwrap_part(p.id, p.mesh, base[p.id], texture_px)
                                    for p in model.parts])
    finally:
        pool.shutdown(wait=False)  # its one worker ends after this job


def _close_store(decoding: Future[FrameStore]) -> None:
    if not decoding.cancelled() and decoding.exception() is None:
        decoding.result().close()


def _settings_json(opts: ExtractOptions) -> dict[str, object]:
    s = opts.sequence
    r = s.removal
    return {"work_width": opts.work_width, "t_removed": r.t_removed, "t_track": r.t_track,
            "max_hand_share": r.max_hand_share, "min_footprint_px": r.min_footprint_px,
            "frames_below": r.frames_below, "hypotheses": s.hypotheses,
            "lost_confidence": s.lost_confidence, "texture_px": opts.texture_px,
            "texture_views": opts.texture_views, "label_px": opts.label_px,
            # the file's name, not where it was on the author's machine
            "intrinsics": opts.intrinsics.name if opts.intrinsics else f"hfov {opts.hfov_deg}",
            "sequence": asdict(s)}  # every setting of the backward pass


def _outputs(model: AssemblyModel, graph: AssemblyGraph, plan: Plan, seq: RecoveredSequence,
             store: FrameStore, k: Intrinsics, renderer: _PoseRenderer, opts: ExtractOptions,
             report: ExtractReport, prog: Callable[[str], object],
             hands: VideoHands, unwrapping: Future[list[UnwrappedPart]],
             base: dict[str, tuple[float, float, float]]
             ) -> tuple[list[StepOutput], list[PartOutput], dict[str, tuple[UnwrappedPart,
                                                                           np.ndarray]]]:
    info = store.info
    placed_at = _placed_at(seq)
    names = model.display_names
    motions = step_animations(graph, [s.parts for s in seq.steps], plan)
    steps: list[StepOutput] = []
    tmp = Path(tempfile.mkdtemp(prefix="stepmirror-clips-"))
    # the texture's views first: its atlases are baked on a worker while the labels are cut
    # (the two read the same sequence and frames, and write nothing the other reads)
    report.timings_s.setdefault("labels", 0.0)  # the summary keeps the stages' order
    pool = ThreadPoolExecutor(1, thread_name_prefix="texture-finish")
    with _stage(report, "texture"):
        views = _texture_views(seq, opts.texture_views, opts.sequence.removal.t_track)
        report.texture_views = list(views)
        unwrapped = unwrapping.result()
        baker = TextureBaker(unwrapped)
        bar = prog("texture")
        shots = []  # per view what the baker needs; the renders are GL: this thread's
        for j, f in enumerate(views):
            present = {p for p, at in placed_at.items() if at <= f}
            pidx, depth = renderer.render(seq.poses[f], present)
            img = cv2.cvtColor(store[f], cv2.COLOR_BGR2RGB)
            # a few pixels either side of every part's outline: a pose off by a pixel or two
            # would paint the table, or the neighbouring part, onto the part's rim there
            lab = pidx.astype(np.float32)
            rim = cv2.dilate(lab, _RIM) != cv2.erode(lab, _RIM)
            excl = hands(store[f], depth > 0) | rim
            shots.append((img, seq.poses[f], depth, excl,
                          [p.id in present for p in model.parts], pidx))
            if callable(bar):
                bar(j + 1, len(views))

        def bake() -> list[np.ndarray]:
            for img, pose, depth, excl, shown, pidx in shots:  # in the views' order
                baker.add_view(img, k, pose, depth, exclude=excl, present=shown,
                               part_index=pidx)
            return baker.finish()

        # the votes (numpy) and the inpainting (OpenCV) run beside the labels' renders
        finishing = pool.submit(bake)
        pool.shutdown(wait=False)  # its one worker ends after this job
    with _stage(report, "labels"):
        for n, (s, mot) in enumerate(zip(seq.steps, motions, strict=True)):
            direction, dist = main_motion(mot)
            per = {p: m for p, m in mot.items() if (tuple(round(x, 4) for x in m[0]), m[1])
                   != (direction, dist)}
            frames = [f for f in range(s.frames[0], s.frames[1] + 1) if f in seq.poses]
            label = None
            clip: LabelClip | None = None
            if len(frames) >= 2:
                before = {p for p, f in placed_at.items() if f < s.frames[1]} | set(s.parts)
                packed: dict[int, np.ndarray] = {}  # part masks, bit-packed, by frame
                ids = [model.index(p) for p in s.parts]

                def part_mask(f: int, s=s, ids=ids, packed=packed, before=before
                              ) -> np.ndarray:
                    m: np.ndarray
                    if f in packed:
                        bits = np.unpackbits(packed.pop(f), count=k.width * k.height)
                        m = bits.reshape(k.height, k.width).astype(bool)
                    else:
                        pose = seq.poses[f]
                        # only what can hide the step's parts is drawn (the same pixels
                        # of them: _PoseRenderer.covering)
                        m = np.isin(renderer.index(pose, renderer.covering(
                            pose, before, set(s.parts))), ids)
                    if not m.any():  # hidden behind earlier parts: show where it goes
                        m = renderer.index(seq.poses[f], set(s.parts)) >= 0
                    return m

                def hand_mask(f: int, ids=ids, packed=packed, before=before) -> np.ndarray:
                    # one render per frame serves the hands' footprint and the part mask
                    idx = renderer.index(seq.poses[f], before)
                    packed[f] = np.packbits(np.isin(idx, ids))
                    return hands(store[f], idx >= 0)

                # the backward pass kept every frame's hand statistics: no second
                # segmentation (it was half the label time)
                known = all(f in seq.hand_stats for f in frames)
                clip = cut_label_clip(
                    frames, part_mask, hand_mask,
                    store.__getitem__,  # BGR frames, cropped as they are
                    tmp / f"step{n + 1:02d}.mp4", info.fps, opts.label_px,
                    hand_stats=seq.hand_stats.__getitem__ if known else None, frames_bgr=True)
                if clip is not None:
                    mid = clip.frames[len(clip.frames) // 2]
                    label = LabelOutput(clip, info.fps, info.width / info.work_width,
                                        seq.poses.get(mid), fov_y_deg(k.fy, k.height),
                                        k.width / k.height)
                    report.label_frames += len(clip.frames)
            report.label_clips.append(clip)
            steps.append(StepOutput(_title_of([names[p] for p in s.parts]), s.parts, direction,
                                    dist, 1.6, per, label))
    with _stage(report, "texture"):
        atlases, coverage = finishing.result(), baker.coverage()
    diag = model.diagonal_m
    textures = {}
    parts = []
    for p, u, tex, cov in zip(model.parts, unwrapped, atlases, coverage, strict=True):
        seen = cov > 0
        if seen:
            textures[p.id] = (u, tex)
        small = p.id in seq.undetectable or float(np.linalg.norm(np.ptp(p.mesh.bounds, axis=0))) \
            < SMALL_SHARE * diag * 0.5
        if seen:
            report.textures[p.id] = (u, tex)
        parts.append(PartOutput(p.id, p.display_name, p.mesh,
                                texture_mean_rgb(u, tex) if seen else base[p.id],
                                "small" if small else "large"))
    return steps, parts, textures


def _debug_video(path: Path, store: FrameStore, seq: RecoveredSequence, model: AssemblyModel,
                 k: Intrinsics, ctx: moderngl.Context, hands: VideoHands) -> None:
    """The tracked contour, the hand mask and each decision over the video, forwards."""
    renderer = _PoseRenderer(ctx, model, k)
    placed_at = _placed_at(seq)
    events = {s.frames[1]: s for s in seq.steps}
    fourcc = int(cv2.VideoWriter_fourcc(*"mp4v"))  # type: ignore[attr-defined]
    w = cv2.VideoWriter(str(path), fourcc, store.info.fps, (k.width, k.height))
    note, note_until = "", -1
    try:
        for f in range(store.info.frame_count):
            img = store[f].copy()
            hm = _hands_at(hands, store, seq, renderer, f)
            img[hm] = (0.5 * img[hm] + (0, 0, 127)).astype(np.uint8)
            if f in seq.poses:
                present = {p for p, at in placed_at.items() if at <= f}
                idx, _ = renderer.render(seq.poses[f], present or set(model.ids))
                contours, _ = cv2.findContours((idx >= 0).astype(np.uint8), cv2.RETR_LIST,
                                               cv2.CHAIN_APPROX_SIMPLE)
                cv2.drawContours(img, contours, -1, (0, 255, 0), 1)
                c = seq.confidences.get(f, 0.0)
                cv2.putText(img, f"frame {f}  confidence {c:.2f}  parts {len(present)}",
                            (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
            if f in events:
                s = events[f]
                note = ("placed " if not s.inferred else "inferred ") + ", ".join(s.parts)
                note_until = f + int(store.info.fps)
            if f <= note_until:
                cv2.putText(img, note[:80], (8, k.height - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                            (0, 255, 255), 1)
            w.write(img)
    finally:
        w.release()
        renderer.release()

