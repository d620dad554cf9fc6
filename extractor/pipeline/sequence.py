"""Recover the assembly sequence: watch the video backwards as a disassembly.

Per frame, from the last (assembled) to the first:
1. hands and tools are segmented and excluded from everything below;
2. the region tracker refines the pose for the parts still present and for one hypothesis per
   currently removable part (the assembly without it); the most confident pose is kept;
3. the parts still present are rendered at that pose (one GL draw) to get each part's
   visible footprint; removable parts with a footprint of at least 25x25 px are judged with
   Eq. 1 (removal.py) against their own colour models, frames mostly under hands skipped;
4. a part whose confidence stays below t_removed is removed; every not-yet-removed part that
   blocks it is inferred removed just before, ordered by when the hands overlapped their
   footprints since the previous removal and grouped when the hands never reached them
   (inference.py);
5. undetectable parts (footprint under 25x25 px, or hidden, in the current view) do not block:
   the parts they hold become removable, so the screws are found when what they hold goes. A
   part that could be judged in some views and not in others is undetectable while it
   cannot be judged: it must not hold a large part's removal back for the rest of the
   video because it was once seen close up.
When tracking confidence stays low (a cut, a lost track), the model is registered again.

Here: the settings and the extractor (models, renderers, registration, per-part statistics);
one frame's steps are backward_pass.py, what the pass carries between frames pass_state.py.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import moderngl
import numpy as np
from scipy import ndimage

from extractor.geometry.graph import AssemblyGraph
from extractor.geometry.model import AssemblyModel
from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.colours import colour_agreement, nearest_turn
from extractor.pipeline.gl_masks import GLMaskRenderer
from extractor.pipeline.hands import fit_schedule
from extractor.pipeline.part_colours import PartColourModels
from extractor.pipeline.pass_state import PartStats, PassState
from extractor.pipeline.recovered import (
    RecoveredSequence,
    RecoveredStep,
    TrackingLostError,
    merge_by_plan,
)
from extractor.pipeline.regions import grounded_blockers
from extractor.pipeline.register import FirstPose, register_first
from extractor.render.part_index import PartIndexRenderer
from extractor.render.renderer import Light, MeshPart, PartRenderer
from extractor.vision.camera import Intrinsics
from extractor.vision.registration import Registrar, RegistrationError
from extractor.vision.removal import RemovalDetector, RemovalSettings
from extractor.vision.silhouette import RigidModel, rigid_model_from_parts
from extractor.vision.tracker import RegionTracker, TrackerSettings

HandSegmenter = Callable[[np.ndarray], np.ndarray]  # BGR frame -> bool mask (hands + tools)
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class SequenceSettings:
    removal: RemovalSettings = field(default_factory=RemovalSettings)
    # cached contour views (SRT3D): no silhouette render per Newton step, which on llvmpipe
    # costs a 3 ms read-back each
    tracker: TrackerSettings = field(
        default_factory=lambda: TrackerSettings(contour_source="views"))
    hypotheses: bool = True  # one tracking hypothesis per removable part ...
    hypothesis_every: int = 10  # ... every this many frames, and for suspects every frame
    lost_confidence: float = 0.15  # tracker confidence under this counts as lost ...
    lost_frames: int = 8  # ... for this many frames in a row: register again
    register_every: int = 60  # at most one re-registration attempt per this many frames
    lost_share: float = 0.6  # ... or under this share of the running good confidence
    hold_margin: float = 0.02  # the previous pose is kept when it beats the update by this
    # a pose that is not confident while a hand touches a removable part covering this share
    # of the object's silhouette is held (for at most hold_max_frames): a part that large
    # drags the contour along when it moves; a wheel or a seat does not
    handled_share_hold: float = 0.25
    hold_max_frames: int = 90
    # a part moves only in a hand: a hold lasts this many frames past the last one with a
    # hand on a held part or near the object (PassState.hold_lasts) ...
    hold_hand_gap: int = 5
    # ... and none starts while the background moves more than this many pixels (at half
    # the working size) a frame, in the median of the last three (camera_motion.py): the
    # camera is turning, the pose must follow it; a hand-held camera's shake is a pixel
    camera_moving_px: float = 2.0
    object_band_px: int = 25  # background neighbourhood around the object for colour models
    stats_downscale: int = 2
    confident: float = 0.8  # above this, the next frame gets the short Newton schedule
    confident_scales_px: tuple[int, ...] = (4, 2, 1)
    hypothesis_margin: float = 0.05  # a hypothesis must beat the full assembly by this
    # ... and by this, in frames_below evaluations in a row, to count as the part's removal
    hypothesis_evidence: float = 0.2
    # ... or, chosen as the best explanation (by hypothesis_margin) this many frames in a row
    hypothesis_wins: int = 10
    # neither counts in a frame where the part's own P(O_k) is at least this share of its
    # reference level: its colours clearly say it is there
    colour_veto_share: float = 0.75
    # an inferred part whose own (too small to judge) evidence fell is placed at that fall
    # among the detected removals, not with the removal that inferred it (fall_time.py)
    fall_timing: bool = True
    # ... and a detected part whose evidence fell more than this many frames before it was
    # seen leaving is placed at the fall (it could not be judged in between)
    late_fall_frames: int = 60
    # ... unless it was judged there (P(O_k) at or above its removal level) in at least this
    # many frames between the fall and the removal seen (PassState.judged_present)
    late_present_frames: int = 10
    # back in sight after this many frames out of it, a part's fall clock starts again
    # (PassState.note_sight: seen from elsewhere, in another light)
    sight_gap_frames: int = 30
    # step-mates (a hub and its tyre) seen going within this many frames of the first of
    # them stay together in the order (pass_state.in_reading_order)
    mates_frames: int = 90
    # removal relative to each part's own level: P(O_k) of its first informative frames
    # (while it is surely present) is its reference; it is removed below
    # min(t_removed, removal_share * reference), and a reference under min_reference means
    # its colours cannot tell it from its surroundings: it is inferred like a small part
    reference_frames: int = 12
    # ... but a part leaves only in a hand: once a hand has been on it, its first this many
    # values (if it has them) are its level, and later ones count only if it still looks there
    grasp_reference_frames: int = 3
    # a part's colour model learns only in frames where its P(O_k) is at least
    # min(t_track, learn_share * reference); 0: every part learns in every confident frame
    learn_share: float = 0.8
    removal_share: float = 0.5
    # ... and a frame counts towards a removal only with P(O_k) under this too: the seat
    # reads more like the surroundings than like the part (above it, under the level: faint)
    clear_below: float = 0.0
    min_reference: float = 0.25
    # a part is judged gone only in frames with no hand within this many pixels (or the
    # part's own size, if larger) of its box; negative: hands near do not matter
    hand_clear_px: int = 24
    # the judged frames kept per part for the onset of its removal (removal_onset)
    history_frames: int = 2000
    # a hand within this many pixels (a tool's length; or the part's size, if larger) of a
    # part's box is a visit to it: the fall of a part's evidence counts only next to one
    touch_px: int = 64
    hand_fit_frames: int = 16
    hand_fit_span: int = 60  # frames before the last one used for the first hand fit
    hand_refit_every: int = 240
    register_rect: tuple[int, int, int, int] | None = None
    # a re-registration turned more than 90 degrees from the tracked pose gives way to its
    # 180-degree turn nearest the track (refined this many rounds) unless its colours agree
    # with the frame better than that turn's by more than this (nearest_turn)
    turn_refine_rounds: int = 3
    turn_colour_margin: float = 0.02


class SequenceExtractor:
    """Runs the backward pass over frames served by ``frame(i)`` (BGR, working size).

    ``frame`` is also called from worker threads (hand masks and the hand fits' motion are
    computed ahead, pipeline.hands): it must be thread-safe, as FrameStore's reads are."""

    def __init__(self, model: AssemblyModel, graph: AssemblyGraph, k: Intrinsics,
                 ctx: moderngl.Context, hands: HandSegmenter,
                 settings: SequenceSettings | None = None,
                 colours: dict[str, tuple[float, float, float]] | None = None,
                 step_groups: list[tuple[str, ...]] | None = None) -> None:
        self.model, self.graph, self.k = model, graph, k
        # the author's (or planner's) steps: a part's undetectable step-mates (the screws of
        # a shell, driven in from below where no camera sees them) leave with it
        self.step_groups = list(step_groups or [])
        self.step_of = {p: frozenset(g) for g in self.step_groups for p in g}
        self.settings = settings or SequenceSettings()
        self.hands = hands
        self.ids = list(model.ids)
        self.index = {pid: i for i, pid in enumerate(self.ids)}
        self.rigid = rigid_model_from_parts(model.parts, "assembly")
        self.colour_of = colours or {}
        self.renderer = PartRenderer(ctx, [MeshPart(p.vertices, p.faces,
                                                    self.colour_of.get(p.name, (0.6, 0.6, 0.6)),
                                                    name=p.name)
                                           for p in self.rigid.parts], k.width, k.height)
        # per-part evidence (footprints, colour models, Eq. 1) at half resolution: a quarter
        # of the pixels to read back from GL and to histogram, the same decisions
        self.ks = k.scaled(max(1, k.width // self.settings.stats_downscale),
                           max(1, k.height // self.settings.stats_downscale))
        # only the part index is read: the index-only renderer (render/part_index.py), the same
        # pixels at about a third of PartRenderer's time on llvmpipe
        self.stats_renderer = PartIndexRenderer(
            ctx, [MeshPart(p.vertices, p.faces, name=p.name) for p in self.rigid.parts],
            self.ks.width, self.ks.height)
        self.blockers = grounded_blockers(graph, self.ids,
                                           [p.vertices for p in self.rigid.parts])
        # each part's 3D box, for the boxes the hands cover
        self.part_lo = np.stack([p.vertices.min(0) for p in self.rigid.parts])
        self.part_hi = np.stack([p.vertices.max(0) for p in self.rigid.parts])
        self.colours = PartColourModels(len(self.ids), self.settings.tracker.hist_bits)
        self.masks = GLMaskRenderer(ctx, self.rigid)
        self.tracker = RegionTracker(k, self.settings.tracker, self.masks)
        self.registrar = Registrar(k, renderer=self.masks)
        self._models: dict[frozenset[str], RigidModel] = {}
        self.last_registration: FirstPose | None = None
        self.register_s = 0.0
        # per frame: (frame, {part: why it was or was not judged}) -- for debugging decisions
        self.trace: Callable[[int, dict[str, str]], None] | None = None

    def close(self) -> None:
        self.renderer.release()
        self.stats_renderer.release()
        self.registrar.release()  # its view-bank framebuffer and meshes, before the masks'
        self.masks.release()

    # -- helpers -------------------------------------------------------------------------
    def _model_of(self, present: frozenset[str]) -> RigidModel:
        m = self._models.get(present)
        if m is None:
            m = self.rigid.subset(sorted(present), "+".join(sorted(present))[:60])
            self._models[present] = m
        return m

    def _render_ids(self, pose: np.ndarray, present: set[str]) -> np.ndarray:
        visible = np.array([pid in present for pid in self.ids])
        self.stats_renderer.draw(self.ks, pose, visible=visible, light=Light())
        out = self.stats_renderer.read(color=False, depth=False, index=True)
        assert out.part_index is not None
        return out.part_index

    def _region(self, part_index: np.ndarray) -> np.ndarray:
        obj = (part_index >= 0).astype(np.uint8)
        b = max(1, self.settings.object_band_px // self.settings.stats_downscale)
        # a square neighbourhood: separable, ~20x cheaper than a disc of the same size
        return cv2.dilate(obj, np.ones((2 * b + 1, 2 * b + 1), np.uint8)) > 0

    def _register(self, frame: np.ndarray, present: set[str], hands: np.ndarray) -> np.ndarray:
        """The first pose (register.py): the registrar's segmentation and colour-mask
        segmentations, each registered, the candidates and their 180-degree turns judged by
        the parts' colours (a car's silhouette hardly changes when turned end for end)."""
        t0 = time.perf_counter()
        try:
            return self._register_now(frame, present, hands)
        finally:
            self.register_s += time.perf_counter() - t0

    def _register_now(self, frame: np.ndarray, present: set[str], hands: np.ndarray
                      ) -> np.ndarray:
        model = self._model_of(frozenset(present))
        visible = np.array([pid in present for pid in self.ids])
        cols = [self.colour_of[p] for p in sorted(present) if p in self.colour_of]
        first = register_first(frame, model, self.registrar, self.tracker, self.renderer,
                               self.k, visible, cols, exclusion=hands,
                               rect=self.settings.register_rect)
        self.last_registration = first
        return first.pose

    def _reregister(self, img: np.ndarray, present: set[str], hands: np.ndarray,
                    current: np.ndarray) -> np.ndarray:
        """Register again; the new pose replaces the tracked one only when the parts'
        colours agree with the frame better there (a registration under a hand can be
        worse than a drifted track)."""
        try:
            new = self._register(img, present, hands)
        except (RegistrationError, cv2.error):  # GrabCut gives up on a degenerate mask
            return current
        rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        visible = np.array([pid in present for pid in self.ids])
        a_new = colour_agreement(rgb, self.renderer, self.k, new, visible, hands)
        a_old = colour_agreement(rgb, self.renderer, self.k, current, visible, hands)
        model = self._model_of(frozenset(present))
        near = nearest_turn(new, current, model.centre)
        if near is not new:
            # the registration turned the object end for end against the track (a chassis
            # whose two ends look alike): the camera turns slowly, so where the colours
            # cannot tell the two apart, the turn nearer the tracked orientation is taken
            self.tracker.init_histograms(img, self.masks(model, new, self.k), hands)
            for _ in range(self.settings.turn_refine_rounds):
                near = self.tracker.refine(img, model, near, hands).pose
            a_near = colour_agreement(rgb, self.renderer, self.k, near, visible, hands)
            if self.trace is not None:
                self.trace(-1, {"~register": f"turned {a_new:.3f} nearer the track "
                                             f"{a_near:.3f}"})
            if a_near >= a_new - self.settings.turn_colour_margin:
                new, a_new = near, a_near
        if self.trace is not None:
            self.trace(-1, {"~register": f"colours new {a_new:.3f} tracked {a_old:.3f}"})
        if a_new > a_old + 0.02:
            return new
        self.tracker.init_histograms(img, self.masks(model, current, self.k), hands)
        return current

    # -- per-part evidence ---------------------------------------------------------------
    @property
    def judged_px(self) -> float:
        """The fewest pixels (at the stats resolution) Eq. 1 judges a part on, or its fall
        clock is believed on (RemovalSettings.min_judged_fill of the 25x25 box)."""
        rs = self.settings.removal
        need = rs.min_footprint_px / self.settings.stats_downscale
        return rs.min_judged_fill * need * need

    def _part_stats(self, part_index: np.ndarray, bins: np.ndarray, hands: np.ndarray
                    ) -> dict[int, PartStats]:
        """Per visible part: (pixels, detectable footprint, solid footprint, hand share,
        P(O_k) over the footprint minus hands, bounding box y0, y1, x0, x1 inclusive), all
        parts in one pass over the object's pixels."""
        ys, xs = np.nonzero(part_index >= 0)
        if ys.size == 0:
            return {}
        idx = part_index[ys, xs].astype(np.int64)
        on_hand = hands[ys, xs]
        diff = self.colours.pf_minus_pb_at(idx, bins[ys, xs])
        n_parts = len(self.ids)
        count = np.bincount(idx, minlength=n_parts)
        hand_n = np.bincount(idx, weights=on_hand, minlength=n_parts)
        free_n = count - hand_n
        diff_sum = np.bincount(idx, weights=np.where(on_hand, 0.0, diff), minlength=n_parts)
        rs = self.settings.removal
        need = rs.min_footprint_px / self.settings.stats_downscale
        need_px = rs.min_footprint_fill * need * need
        judged_px = self.judged_px
        out: dict[int, PartStats] = {}
        # every part's bounding box in one pass (label p + 1 is part p; -1 = nothing)
        slices = ndimage.find_objects(part_index.astype(np.int32) + 1, max_label=n_parts)
        for p in np.flatnonzero(count):
            sy, sx = slices[p]
            box = (int(sy.start), int(sy.stop) - 1, int(sx.start), int(sx.stop) - 1)
            big = bool(box[1] - box[0] + 1 >= need and box[3] - box[2] + 1 >= need
                       and count[p] >= judged_px)
            share = float(hand_n[p] / count[p])
            conf = float(diff_sum[p] / free_n[p]) if free_n[p] > 0 else 0.0
            out[int(p)] = (int(count[p]), big, big and bool(count[p] >= need_px), share, conf,
                           box)
        return out

    def _fit_hands(self, frame: Callable[[int], np.ndarray], frames: list[int],
                   poses: dict[int, np.ndarray], present: set[str]) -> None:
        fit = getattr(self.hands, "fit", None)
        if fit is None:
            return
        t0 = time.perf_counter()
        model = self._model_of(frozenset(present))
        imgs, fps = [], []
        for f in frames:
            imgs.append(frame(f))
            fps.append(self.masks(model, poses[f], self.k).astype(bool) if f in poses else None)
        fit(imgs, fps)
        self.register_s += time.perf_counter() - t0

    def _segment_hands(self, img: np.ndarray, footprint: np.ndarray | None) -> np.ndarray:
        try:
            return np.asarray(self.hands(img, footprint))  # type: ignore[call-arg]
        except TypeError:  # a plain BGR -> mask callable
            return np.asarray(self.hands(img))

    # -- the pass ------------------------------------------------------------------------
    def run(self, n_frames: int, frame: Callable[[int], np.ndarray],
            progress: Progress | None = None) -> RecoveredSequence:
        """The backward pass over frames ``n_frames - 1`` down to 0 (module docstring); it
        ends early once every part has left."""
        state = self._start(n_frames, frame)
        frames = BackwardPass(self, frame, state)
        for done, i in enumerate(range(n_frames - 1, -1, -1)):
            if not state.present:
                break
            frames.step(i, done)
            if progress is not None:
                progress(done + 1, n_frames)
        frames.finish()
        frames.close()
        return state.recovered(n_frames, self.step_groups, self.ids, self.register_s,
                               self.settings.mates_frames)

    def _start(self, n_frames: int, frame: Callable[[int], np.ndarray]) -> PassState:
        """The pass's state at the last frame: the assembled object registered there, the
        hand model fitted on the frames near the end with that pose."""
        s = self.settings
        last = n_frames - 1
        plan = getattr(self.hands, "plan_fits", None)
        if plan is not None:  # the hand fits' frames, known now: their motion done ahead
            plan(fit_schedule(n_frames, s.hand_fit_frames, s.hand_fit_span,
                              s.hand_refit_every), frame)
        img = frame(last)
        present = set(self.ids)
        # The last frame shows the finished object; hands are not known yet (the hand model
        # is fitted from the registered footprint), so nothing is excluded here.
        none = np.zeros(img.shape[:2], bool)
        try:
            pose = self._register(img, present, none)
        except RegistrationError as exc:
            raise RegistrationError(f"{exc} (in the last frame, where the object should be "
                                    f"assembled)") from None
        # hands: fitted on frames near the end with the registered footprint, then refitted
        # from the tracked poses as the pass goes on (BackwardPass.read)
        near_end = [int(f) for f in np.unique(np.linspace(max(0, last - s.hand_fit_span),
                                                          last, s.hand_fit_frames).round())]
        self._fit_hands(frame, near_end, {f: pose for f in near_end}, present)
        footprint = self.masks(self._model_of(frozenset(present)), pose, self.k).astype(bool)
        return PassState.start(self.ids, pose, footprint, RemovalDetector(s.removal), last,
                               s.register_every, s.clear_below)


def stderr_progress(label: str) -> Progress:
    """A one-line bar on a terminal; a line per 10 % when stderr is a file or a pipe."""
    state = {"last": -1}
    tty = sys.stderr.isatty()

    def report(done: int, total: int) -> None:
        pct = int(100 * done / max(total, 1))
        if not tty:
            if pct // 10 != state["last"] // 10 or (done >= total and state["last"] != 100):
                state["last"] = pct
                print(f"{label}: {pct}% ({done}/{total})", file=sys.stderr, flush=True)
            return
        if pct != state["last"]:
            state["last"] = pct
            bar = "#" * (pct // 4)
            print(f"\r{label:<22} [{bar:<25}] {pct:3d}%", end="", file=sys.stderr, flush=True)
            if done >= total:
                print(file=sys.stderr)

    return report


__all__ = ["RecoveredSequence", "RecoveredStep", "SequenceExtractor", "SequenceSettings",
           "TrackingLostError", "merge_by_plan", "stderr_progress"]
