"""Synthetic assembly videos with ground truth, made by filming a simulated DISASSEMBLY backwards.

What the video shows: a person's hand assembling the model on a table, as a real tutorial is
filmed: the empty table first, then the hand brings each part in from outside the frame, puts
it in place along its arrival direction and leaves; the finished object stays alone at the
end. The extractor reads videos backwards, so it sees the disassembly we simulated.

How it is made: the simulation runs the removal plan forwards in simulation frames
j = 0..T-1 (j = 0: assembled); video frame f shows simulation frame j = T-1-f. Every frame is
a pure function of j (camera, light, hand, part offsets, noise seeded by f), so frames are
rendered directly in video order and nothing is buffered.

Outputs in DIR (all frame numbers are VIDEO frames, 0-based, as the video plays forwards):
- ``video.mp4`` (mp4v), ``intrinsics.json`` (fx, fy, cx, cy, width, height);
- ``truth.json``: ``removal_order`` (part ids, the order a disassembly removes them, i.e.
  the reverse of ``assembly_order``); ``removals`` (one per part in removal order: ``part``,
  ``direction``/``distance_m`` of the removal in the model frame, ``removal_frame`` = the
  first video frame in which the part sits in its assembled pose, the frame before it
  showing the part lifted off its seat, so reading backwards it is the last frame before the
  part leaves contact; ``hand_frames`` = [first, last] video frames of the hand's action on
  it; ``tool``: whether the hand used a screwdriver); ``steps`` in assembly order as the
  extractor's ``--sequence-json`` writes them
  (``parts``, ``frames`` = [first, last] of the action); ``poses`` (world-to-camera 4x4 per
  video frame, OpenCV axes, world = the model frame); ``cuts`` (first video frame of each new
  shot); the settings used;
- ``truth_frames.npz`` (no pickle): ``hand_masks``, ``tool_masks`` (the screwdriver the hand
  uses on small parts), ``object_masks`` (visible object pixels)
  and ``footprints`` (the object's silhouette ignoring the hand: what a tracker projects) as
  ``np.packbits(mask, axis=-1)`` of shape (T, H, ceil(W/8)) (``unpack_masks`` restores them),
  ``part_pixels`` (T, P) visible pixels of each part, ``part_in_place`` (T, P) bool,
  ``part_offset_m`` (T, P, 3) each part's translation from its assembled pose, ``part_ids``
  (P,), ``T_cam_world`` (T, 4, 4).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import moderngl
import numpy as np
import trimesh

from extractor.render import CameraIntrinsics, Light, MeshPart, PartRenderer
from extractor.synth import textures
from extractor.synth.hand import HandModel, ToolModel, hand_frame, tool_frame
from extractor.synth.model import SynthInputError, SynthPart, load_parts, removal_plan
from extractor.synth.post import CameraEffects, PostPass
from extractor.synth.script import (
    CAMERAS,
    DIFFICULTIES,
    UP,
    Script,
    StepTiming,
    build_script,
    smooth01,
)

TRUTH_FORMAT = "stepmirror.synth.truth/1"


@dataclass(frozen=True)
class SynthSettings:
    seed: int = 0
    difficulty: str = "medium"
    width: int = 640
    height: int = 360
    fps: float = 30.0
    fov_x_deg: float = 62.0
    plan: str = "auto"  # where the removal order comes from, see model.removal_plan
    camera: str = "drift"  # "drift" around one framing, or "follow" each step (script.py)
    # film only the plan's last this many assembly steps (the disassembly's first): the rest
    # of the object stays assembled all through; a short video of a large model. 0: all
    last_steps: int = 0


@dataclass
class SynthResult:
    out_dir: Path
    n_frames: int
    removal_order: list[str]
    seconds: float


def unpack_masks(packed: np.ndarray, width: int) -> np.ndarray:
    """Inverse of the packbits layout of truth_frames.npz: (..., ceil(W/8)) -> (..., W) bool."""
    return np.unpackbits(packed, axis=-1, count=width).astype(bool)


def _box_part(lo: tuple[float, float, float], hi: tuple[float, float, float], tex: np.ndarray,
              scale_m: float, name: str, closed: bool) -> MeshPart:
    box = trimesh.creation.box(bounds=np.array([lo, hi]))
    return MeshPart(np.asarray(box.vertices), np.asarray(box.faces), (0.6, 0.6, 0.6),
                    texture=tex, texture_scale_m=scale_m, name=name, closed=closed)


class _Scene:
    """Renderer parts: the model's parts, then the hand's segments, then table and room."""

    def __init__(self, ctx: moderngl.Context, parts: list[SynthPart], script: Script,
                 rng: np.random.Generator, k: CameraIntrinsics) -> None:
        mesh_parts = []
        for p in parts:
            tex = textures.part_texture(rng, p.color_rgb)
            solid = trimesh.Trimesh(p.vertices, p.faces, process=False).is_volume
            mesh_parts.append(MeshPart(p.vertices, p.faces, p.color_rgb, texture=tex,
                                       texture_scale_m=0.02 if p.small else 0.06, name=p.id,
                                       closed=bool(solid)))
        base_tone = textures.SKIN_TONES[int(rng.integers(0, len(textures.SKIN_TONES)))]
        tone = _tuple3(np.asarray(base_tone) * rng.uniform(0.96, 1.04))
        self.hand = HandModel.build(tone, textures.skin_texture(rng, tone),
                                    scale=rng.uniform(0.93, 1.07))
        c, y0 = script.center_w, script.table_y
        table_tex = textures.wood_texture(rng) if rng.random() < 0.7 else \
            textures.mat_texture(rng)
        table = _box_part((c[0] - 0.8, y0 - 0.03, c[2] - 0.6),
                          (c[0] + 0.8, y0 - 0.0004, c[2] + 0.6), table_tex, 0.6, "table", True)
        room = _box_part((c[0] - 2.0, y0 - 0.8, c[2] - 2.0), (c[0] + 2.0, y0 + 1.6, c[2] + 2.0),
                         textures.wall_texture(rng), 0.7, "room", False)
        handles = [(0.80, 0.12, 0.10), (0.95, 0.78, 0.10), (0.12, 0.30, 0.80), (0.1, 0.1, 0.1)]
        self.tool = ToolModel.build(handles[int(rng.integers(0, len(handles)))])
        self.n_model = len(mesh_parts)
        self.n_hand = len(self.hand.parts)
        self.n_tool = len(self.tool.parts)
        all_parts = mesh_parts + self.hand.parts + self.tool.parts + [table, room]
        self.all_parts = all_parts
        self.renderer = PartRenderer(ctx, all_parts, k.width, k.height, texture_size=256)
        self.post = PostPass(ctx, k.width, k.height)

    def release(self) -> None:
        self.post.release()
        self.renderer.release()


def _cam_point_to_world(T_cw: np.ndarray, p_c: np.ndarray) -> np.ndarray:
    return T_cw[:3, :3].T @ (p_c - T_cw[:3, 3])


def _offscreen_point(T_cw: np.ndarray, k: CameraIntrinsics, depth_m: float) -> np.ndarray:
    """A point beyond the bottom-right corner of the view, where the arm comes from."""
    x = 1.25 * depth_m * (k.width - k.cx) / k.fx
    y = 1.25 * depth_m * (k.height - k.cy) / k.fy
    return _cam_point_to_world(T_cw, np.array([x, y, depth_m]))


def _near_side_arm(st: StepTiming, script: Script, T_cw: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shoulder, entry, exit) of an author who films the part's side and reaches in from
    the image side the part is on, level with the object, rather than across the object
    from beside the lens: the arm comes from outside the object's outline."""
    c, r = script.center_w, script.radius_m
    eye = -T_cw[:3, :3].T @ T_cw[:3, 3]
    flat = np.array([1.0, 0.0, 1.0])
    to_cam = (eye - c) * flat
    to_cam /= max(float(np.linalg.norm(to_cam)), 1e-9)
    right = T_cw[0, :3] * flat  # the camera's x axis in the world, on the table
    right /= max(float(np.linalg.norm(right)), 1e-9)
    sign = 1.0 if float((st.grasp_w - c) @ right) >= 0.0 else -1.0
    d = sign * right + 0.35 * to_cam
    d /= float(np.linalg.norm(d))
    shoulder = c + 3.0 * r * d + UP * 0.8 * r
    away = c + 6.0 * r * d + UP * 1.0 * r
    return shoulder, away, away


def _step_state(st: StepTiming, j: int, script: Script, k: CameraIntrinsics
                ) -> tuple[np.ndarray, np.ndarray | None, float, np.ndarray]:
    """(part offset, grasp point or None when the hand is away, curl, shoulder) at frame j."""
    r = st.removal
    d = np.asarray(r.direction)
    T_in = script.camera_pose(st.reach0)
    if script.arm == "side":
        shoulder, entry, exit_ = _near_side_arm(st, script, T_in)
    else:
        dist = script.shot_at(st.reach0).distance_m
        shoulder = _cam_point_to_world(T_in, np.array([0.30, 0.30, 0.05]))
        entry = _offscreen_point(T_in, k, 0.6 * dist)
        exit_ = _offscreen_point(script.camera_pose(st.end), k, 0.6 * dist)
    g0 = st.grasp_w
    zero = np.zeros(3)
    if j < st.grip0:
        u = smooth01((j - st.reach0) / max(st.grip0 - st.reach0, 1))
        g = entry + (g0 - entry) * u + UP * 0.06 * np.sin(np.pi * u)
        return zero, g, 0.1 + 0.15 * u, shoulder
    if j < st.pull0:
        u = smooth01((j - st.grip0 + 1) / max(st.pull0 - st.grip0, 1))
        return zero, g0, 0.25 + 0.5 * u, shoulder
    if j < st.carry0:
        u = smooth01((j - st.pull0 + 1) / max(st.carry0 - st.pull0, 1))
        off = d * r.distance_m * max(u, 1e-3)
        return off, g0 + off, 0.75, shoulder
    u = smooth01((j - st.carry0 + 1) / max(st.end - st.carry0, 1))
    clear = d * r.distance_m
    off = clear + (exit_ - (g0 + clear)) * u
    return off, g0 + off, 0.75, shoulder


@dataclass
class SynthFrame:
    """One video frame and its truth (all (H, W) masks bool, row 0 at the top)."""

    rgb: np.ndarray  # (H, W, 3) uint8, before video compression
    hand: np.ndarray
    tool: np.ndarray  # a screwdriver held by the hand (small parts)
    object: np.ndarray  # visible object pixels
    footprint: np.ndarray  # the object's silhouette ignoring the hand (what a tracker projects)
    part_pixels: np.ndarray  # (P,) visible pixels per part
    in_place: np.ndarray  # (P,) bool
    offsets_m: np.ndarray  # (P, 3)
    T_cam_world: np.ndarray


def _check_settings(settings: SynthSettings) -> None:
    if settings.difficulty not in DIFFICULTIES:
        raise SynthInputError(f"unknown difficulty {settings.difficulty!r}")
    if not (32 <= settings.width <= 4096 and 32 <= settings.height <= 4096):
        raise SynthInputError("width and height must be between 32 and 4096 pixels")
    if not 1.0 <= settings.fps <= 240.0:
        raise SynthInputError("fps must be between 1 and 240")
    if settings.camera not in CAMERAS:
        raise SynthInputError(f"unknown camera {settings.camera!r} (one of {', '.join(CAMERAS)})")
    if settings.last_steps < 0:
        raise SynthInputError("last_steps must be 0 (all) or more")


class SynthVideo:
    """A prepared synthetic video: ``render(f)`` gives video frame f (any order)."""

    def __init__(self, ctx: moderngl.Context, model_path: Path, settings: SynthSettings,
                 parts: list[SynthPart] | None = None) -> None:
        _check_settings(settings)
        self.settings = settings
        self.parts = parts if parts is not None else load_parts(model_path)
        self.plan, self.plan_source = removal_plan(model_path, self.parts, settings.plan, ctx)
        if settings.last_steps:
            # the plan is in removal order: its first removals are the last assembly steps
            keep = sorted({r.step for r in self.plan}, reverse=True)[:settings.last_steps]
            self.plan = [r for r in self.plan if r.step in keep]
        rng = np.random.default_rng(settings.seed)
        self.difficulty = DIFFICULTIES[settings.difficulty]
        self.script = build_script(self.parts, self.plan, self.difficulty, rng, settings.fps,
                                   settings.camera)
        fx = 0.5 * settings.width / np.tan(np.radians(settings.fov_x_deg) / 2)
        self.k = CameraIntrinsics(float(fx), float(fx), (settings.width - 1) / 2.0,
                                  (settings.height - 1) / 2.0, settings.width, settings.height)
        self.scene = _Scene(ctx, self.parts, self.script, rng, self.k)
        self.gain_wb = rng.uniform(0.96, 1.04, size=3)
        self.n_frames = self.script.n_frames
        self._index_of = {p.id: i for i, p in enumerate(self.parts)}

    def release(self) -> None:
        self.scene.release()

    def video_to_sim(self, f: int) -> int:
        return self.n_frames - 1 - f

    def render(self, f: int) -> SynthFrame:
        sc, script, k, P = self.scene, self.script, self.k, len(self.parts)
        j = self.video_to_sim(f)
        T_cw = script.camera_pose(j)
        n_total = sc.renderer.n_parts
        hand_slice = slice(sc.n_model, sc.n_model + sc.n_hand)
        tool_slice = slice(hand_slice.stop, hand_slice.stop + sc.n_tool)
        T_w = np.repeat(np.eye(4)[None], n_total, axis=0)
        visible = np.ones(n_total, bool)
        visible[hand_slice] = False
        visible[tool_slice] = False
        in_place = np.ones(P, bool)  # a part the plan does not move (last_steps) stays
        offsets = np.zeros((P, 3))
        for st in script.steps:
            i = self._index_of[st.removal.part_id]
            in_place[i] = j < st.pull0
            if j >= st.end:
                visible[i] = False
                continue
            if j < st.reach0:
                continue
            off, grasp, curl, shoulder = _step_state(st, j, script, k)
            T_w[i, :3, 3] = off
            offsets[i] = off
            if grasp is not None:
                wobble = 0.08 * np.sin(j * 0.21 + i)
                if self.uses_tool(st):
                    # a screwdriver: its tip on the screw, the hand round its handle
                    axis = np.asarray(st.removal.direction)
                    T_w[tool_slice] = tool_frame(grasp, axis)
                    visible[tool_slice] = True
                    grasp = grasp + axis * ToolModel.grip_offset_m()
                    curl = max(curl, 0.6)
                T_wh = hand_frame(grasp, shoulder, UP, dip=0.5, roll_rad=wobble)
                T_w[hand_slice] = T_wh[None] @ sc.hand.segment_poses(curl)
                visible[hand_slice] = True
        L_w, intensity, tint = script.light(j)
        # indoor light is soft: a lamp or window plus much light bounced off walls and
        # ceiling, so shadowed sides are dimmer, not black
        light = Light(direction_cam=_tuple3(T_cw[:3, :3] @ L_w),
                      color_rgb=_tuple3(0.58 * intensity * tint),
                      ambient_rgb=_tuple3((0.36 + 0.16 * intensity) * tint))
        T_c = T_cw[None] @ T_w
        # layer 1: the object alone; its index image is the footprint a tracker projects
        model_only = visible.copy()
        model_only[sc.n_model:] = False
        sc.renderer.draw(k, T_c, visible=model_only, light=light)
        fp_idx = sc.renderer.read(color=False, depth=False, index=True).part_index
        assert fp_idx is not None
        footprint = fp_idx >= 0
        # layer 2: hand, table and room over it, depth kept (each part is drawn once)
        rest = visible.copy()
        rest[:sc.n_model] = False
        sc.renderer.draw(k, T_c, visible=rest, light=light, clear=False)
        blur = (0.0, 0.0)
        if self.difficulty.blur > 0:
            c = np.append(script.center_w, 1.0)
            a = script.camera_pose(min(j + 1, self.n_frames - 1)) @ c
            b = script.camera_pose(max(j - 1, 0)) @ c
            v = 0.5 * self.difficulty.blur * (np.array([k.fx * a[0] / a[2], k.fy * a[1] / a[2]])
                                              - np.array([k.fx * b[0] / b[2],
                                                          k.fy * b[1] / b[2]]))
            blur = (float(v[0]), float(v[1]))
        # auto exposure compensates part of a light change, as a phone camera does
        gain = self.gain_wb * (1.0 + 0.35 * (1.0 / intensity - 1.0))
        rgb = sc.post.apply(sc.renderer.color_tex, CameraEffects(
            blur_px=blur, gain_rgb=_tuple3(gain), noise_sigma=self.difficulty.noise_sigma,
            seed=float(self.settings.seed * 31 + f) * 0.618))
        idx = sc.renderer.read(color=False, depth=False, index=True).part_index
        assert idx is not None
        hand = (idx >= hand_slice.start) & (idx < hand_slice.stop)
        tool = (idx >= tool_slice.start) & (idx < tool_slice.stop)
        obj = (idx >= 0) & (idx < sc.n_model)
        counts = np.bincount(np.where(obj, idx, P).ravel(), minlength=P + 1)[:P]
        return SynthFrame(rgb, hand, tool, obj, footprint, counts.astype(np.int32), in_place,
                          offsets, T_cw)

    def uses_tool(self, st: StepTiming) -> bool:
        """Small parts that do not leave into the table are handled with a screwdriver."""
        part = self.parts[self._index_of[st.removal.part_id]]
        return part.small and float(np.asarray(st.removal.direction) @ UP) > -0.3


def _tuple3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def generate(model_path: Path, out_dir: Path, settings: SynthSettings,
             ctx: moderngl.Context | None = None,
             progress: Callable[[int, int], None] | None = None) -> SynthResult:
    """Render the whole video and its truth into ``out_dir`` (see the module docstring)."""
    t_start = time.perf_counter()
    _check_settings(settings)
    parts = load_parts(model_path)
    if ctx is not None:
        return _generate(ctx, parts, model_path, out_dir, settings, progress, t_start)
    try:
        own = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    except Exception as exc:
        raise SynthInputError(f"no OpenGL (EGL) context here: {exc}") from None
    try:
        return _generate(own, parts, model_path, out_dir, settings, progress, t_start)
    finally:
        own.release()


def _generate(ctx: moderngl.Context, parts: list[SynthPart], model_path: Path, out_dir: Path,
              settings: SynthSettings, progress: Callable[[int, int], None] | None,
              t_start: float) -> SynthResult:
    video = SynthVideo(ctx, model_path, settings, parts)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        n, P, H, W = video.n_frames, len(parts), settings.height, settings.width
        masks = {name: np.zeros((n, H, (W + 7) // 8), np.uint8)
                 for name in ("hand_masks", "tool_masks", "object_masks", "footprints")}
        part_pixels = np.zeros((n, P), np.int32)
        in_place = np.zeros((n, P), bool)
        offsets = np.zeros((n, P, 3), np.float32)
        poses = np.zeros((n, 4, 4))
        fourcc = cv2.VideoWriter.fourcc(*"mp4v")
        writer = cv2.VideoWriter(str(out_dir / "video.mp4"), fourcc, settings.fps, (W, H))
        if not writer.isOpened():
            raise SynthInputError(f"cannot write {out_dir / 'video.mp4'}")
        try:
            for f in range(n):
                fr = video.render(f)
                masks["hand_masks"][f] = np.packbits(fr.hand, axis=-1)
                masks["tool_masks"][f] = np.packbits(fr.tool, axis=-1)
                masks["object_masks"][f] = np.packbits(fr.object, axis=-1)
                masks["footprints"][f] = np.packbits(fr.footprint, axis=-1)
                part_pixels[f], in_place[f], offsets[f] = fr.part_pixels, fr.in_place, \
                    fr.offsets_m
                poses[f] = fr.T_cam_world
                writer.write(np.ascontiguousarray(fr.rgb[:, :, ::-1]))
                if progress is not None:
                    progress(f + 1, n)
        finally:
            writer.release()
        _write_truth(out_dir, settings, video.k, video.script, parts, poses, n,
                     video.plan_source,
                     {st.removal.part_id for st in video.script.steps if video.uses_tool(st)})
        np.savez_compressed(
            out_dir / "truth_frames.npz", hand_masks=masks["hand_masks"],
            tool_masks=masks["tool_masks"],
            object_masks=masks["object_masks"], footprints=masks["footprints"],
            part_pixels=part_pixels,
            part_in_place=in_place, part_offset_m=offsets,
            part_ids=np.array([p.id for p in parts]), T_cam_world=poses.astype(np.float32))
        return SynthResult(out_dir, n, [s.removal.part_id for s in video.script.steps],
                           time.perf_counter() - t_start)
    finally:
        video.release()


def _write_truth(out_dir: Path, settings: SynthSettings, k: CameraIntrinsics, script: Script,
                 parts: list[SynthPart], poses: np.ndarray, n_frames: int,
                 plan_source: str, tool_parts: set[str]) -> None:
    def vf(j: int) -> int:  # simulation frame -> video frame
        return n_frames - 1 - j

    removals: list[dict[str, Any]] = []
    for st in script.steps:
        r = st.removal
        removals.append({
            "part": r.part_id, "plan_step": r.step,
            "direction": [round(x, 6) for x in r.direction],
            "distance_m": round(r.distance_m, 5),
            "removal_frame": vf(st.pull0 - 1),
            "hand_frames": [vf(st.end - 1), vf(st.reach0)],
            "tool": r.part_id in tool_parts,
        })
    by_step: dict[int, list[dict[str, Any]]] = {}
    for rem in removals:
        by_step.setdefault(int(rem["plan_step"]), []).append(rem)
    steps = []
    for step_index in sorted(by_step):  # assembly order = plan step order
        group = sorted(by_step[step_index], key=lambda r: r["removal_frame"])
        steps.append({"parts": [r["part"] for r in group], "inferred": [],
                      "frames": [min(r["hand_frames"][0] for r in group),
                                 max(r["hand_frames"][1] for r in group)]})
    steps.sort(key=lambda s: s["frames"][0])
    cuts = [vf(start) + 1 for start, _ in script.shots[1:]]
    truth = {
        "format": TRUTH_FORMAT,
        "frame_numbering": "video frames, 0-based, as the video plays forwards (an assembly); "
                           "the extractor reads it backwards as a disassembly",
        "definitions": {
            "removal_frame": "first video frame in which the part sits in its assembled pose; "
                             "the frame before shows it lifted off its seat (read backwards: "
                             "the last frame before the part leaves contact)",
            "hand_frames": "[first, last] video frames in which the hand acts on the part "
                           "(reaching, holding or carrying it)",
            "steps.frames": "[first, last] video frames of the step's action, as "
                            "--sequence-json of stepmirror extract",
            "poses": "per video frame, world-to-camera 4x4, OpenCV camera axes (x right, "
                     "y down, z forward), world = the model frame, metres",
            "cuts": "first video frame of each new camera shot",
        },
        "video": "video.mp4", "n_frames": n_frames, "fps": settings.fps,
        "width": settings.width, "height": settings.height,
        "settings": asdict(settings),
        "plan_source": plan_source,
        "removal_order": [r["part"] for r in removals],
        "assembly_order": [r["part"] for r in reversed(removals)],
        "removals": removals,
        "steps": steps,
        "cuts": cuts,
        "parts": [{"id": p.id, "name": p.name, "small": p.small} for p in parts],
        "poses": [[[round(float(x), 6) for x in row] for row in T] for T in poses],
    }
    (out_dir / "truth.json").write_text(json.dumps(truth, separators=(",", ":")) + "\n")
    k.save(out_dir / "intrinsics.json")


def stderr_progress(label: str) -> Callable[[int, int], None]:
    last = [-1]

    def report(done: int, total: int) -> None:
        pct = int(100 * done / max(total, 1))
        if pct != last[0] and (pct % 5 == 0 or done == total):
            last[0] = pct
            sys.stderr.write(f"\r{label}: {pct:3d}% ({done}/{total} frames)")
            if done == total:
                sys.stderr.write("\n")
            sys.stderr.flush()

    return report
