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
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import cv2
import moderngl
import numpy as np
from scipy import ndimage

from extractor.geometry.graph import AssemblyGraph
from extractor.geometry.model import AssemblyModel
from extractor.output.labels import Circle, mask_stats
from extractor.pipeline.colours import colour_agreement
from extractor.pipeline.fall_time import fall_frame, free_from, place_by_fall, retime_late
from extractor.pipeline.gl_masks import GLMaskRenderer, PartIndexRenderer
from extractor.pipeline.hands import HandsAhead, fit_schedule
from extractor.pipeline.part_colours import PartColourModels, colour_bins, may_learn
from extractor.pipeline.recovered import (
    RecoveredSequence,
    RecoveredStep,
    TrackingLostError,
    assemble_steps,
    merge_by_plan,
    removal_onset,
)
from extractor.pipeline.regions import bboxes_px, grounded_blockers, hand_near_box, hands_near
from extractor.pipeline.register import FirstPose, register_first
from extractor.render.renderer import Light, MeshPart, PartRenderer
from extractor.vision.camera import Intrinsics
from extractor.vision.inference import infer_hidden_removals, is_free
from extractor.vision.registration import Registrar, RegistrationError
from extractor.vision.removal import (
    PartObservation,
    RemovalDetector,
    RemovalSettings,
    Verdict,
)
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
    # removal relative to each part's own level: P(O_k) of its first informative frames
    # (while it is surely present) is its reference; it is removed below
    # min(t_removed, removal_share * reference), and a reference under min_reference means
    # its colours cannot tell it from its surroundings: it is inferred like a small part
    reference_frames: int = 12
    # a part's colour model learns only in frames where its P(O_k) is at least
    # min(t_track, learn_share * reference); 0: every part learns in every confident frame
    learn_share: float = 0.8
    removal_share: float = 0.5
    min_reference: float = 0.25
    # a part is judged gone only in frames with no hand within this many pixels (or the
    # part's own size, if larger) of its box; negative: hands near do not matter
    hand_clear_px: int = 24
    # a hand within this many pixels (a tool's length; or the part's size, if larger) of a
    # part's box is a visit to it: the fall of a part's evidence counts only next to one
    touch_px: int = 64
    hand_fit_frames: int = 16
    hand_fit_span: int = 60  # frames before the last one used for the first hand fit
    hand_refit_every: int = 240
    register_rect: tuple[int, int, int, int] | None = None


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
        # only the part index is read: the index-only renderer (gl_masks.py), the same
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
        if self.trace is not None:
            self.trace(-1, {"~register": f"colours new {a_new:.3f} tracked {a_old:.3f}"})
        if a_new > a_old + 0.02:
            return new
        model = self._model_of(frozenset(present))
        self.tracker.init_histograms(img, self.masks(model, current, self.k), hands)
        return current

    # -- per-part evidence ---------------------------------------------------------------
    def _part_stats(self, part_index: np.ndarray, bins: np.ndarray, hands: np.ndarray
                    ) -> dict[int, tuple[int, bool, bool, float, float,
                                         tuple[int, int, int, int]]]:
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
        out: dict[int, tuple[int, bool, bool, float, float, tuple[int, int, int, int]]] = {}
        # every part's bounding box in one pass (label p + 1 is part p; -1 = nothing)
        slices = ndimage.find_objects(part_index.astype(np.int32) + 1, max_label=n_parts)
        for p in np.flatnonzero(count):
            sy, sx = slices[p]
            box = (int(sy.start), int(sy.stop) - 1, int(sx.start), int(sx.stop) - 1)
            big = bool(box[1] - box[0] + 1 >= need and box[3] - box[2] + 1 >= need)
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
        s = self.settings
        rs = s.removal
        present = set(self.ids)
        undetectable: set[str] = set()
        slivers: set[str] = set()  # big enough to judge, too thin to hold others back
        detector = RemovalDetector(rs)
        last = n_frames - 1
        plan = getattr(self.hands, "plan_fits", None)
        if plan is not None:  # the hand fits' frames, known now: their motion done ahead
            plan(fit_schedule(n_frames, s.hand_fit_frames, s.hand_fit_span,
                              s.hand_refit_every), frame)
        img = frame(last)
        # The last frame shows the finished object; hands are not known yet (the hand model
        # is fitted from the registered footprint), so nothing is excluded here.
        none = np.zeros(img.shape[:2], bool)
        try:
            pose = self._register(img, present, none)
        except RegistrationError as exc:
            raise RegistrationError(f"{exc} (in the last frame, where the object should be "
                                    f"assembled)") from None
        poses: dict[int, np.ndarray] = {last: pose}
        confs: dict[int, float] = {}
        hand_stats: dict[int, tuple[int, Circle | None]] = {}
        # hands: fitted on frames near the end with the registered footprint, then refitted
        # from the tracked poses as the pass goes on
        near_end = [int(f) for f in np.unique(np.linspace(max(0, last - s.hand_fit_span),
                                                          last, s.hand_fit_frames).round())]
        self._fit_hands(frame, near_end, {f: pose for f in near_end}, present)
        events: list[tuple[str, int, list[list[str]]]] = []  # (part, frame, inferred steps)
        evidence: dict[str, list[tuple[int, float]]] = {}  # part -> (frame, P(O_k)) read
        fall_of: dict[str, int] = {}  # inferred part -> the frame its evidence fell
        late: dict[str, int] = {}  # detected part -> the much earlier frame its evidence fell
        touches: dict[str, list[int]] = {}  # part -> frames a hand was over its box
        overlap = {pid: 0.0 for pid in self.ids}
        overlap_t = dict(overlap)  # overlap-weighted sum of the pass's frame counter
        history: dict[str, list[tuple[int, float, float]]] = {}  # (frame, P(O_k), level)
        seen_big: set[str] = set()
        reference: dict[str, list[float]] = {pid: [] for pid in self.ids}
        # the first P(O_k) values of every part with pixels (judged or not): the level its
        # colour model keeps learning near (part_colours.may_learn)
        early: dict[str, list[float]] = {pid: [] for pid in self.ids}
        colourless: set[str] = set()  # cannot be told from its surroundings by colour
        suspects: set[str] = set()
        touched: set[str] = set()  # judged parts with hand pixels on their footprint
        beaten: dict[str, list[int]] = {}  # part -> [first frame, frames] its hypothesis won
        won: dict[str, list[int]] = {}  # part -> [first frame, frames] it gave the pose
        handled = 0.0  # the largest touched part's share of the object's footprint
        held_parts: set[str] = set()  # the large touched parts when the current hold began
        touched_share: dict[str, float] = {}
        hold_run = 0
        low_run = 0
        good = 0.85  # running confidence of well-tracked frames
        last_try = -s.register_every
        registrations = 1
        slow = self.tracker.settings
        fast = replace(slow, scales_px=s.confident_scales_px)
        full_model = self._model_of(frozenset(present))
        footprint = self.masks(full_model, pose, self.k).astype(bool)
        ahead = HandsAhead(self._segment_hands, frame)  # the next frame's hands, segmented
        for done, i in enumerate(range(last, -1, -1)):
            if not present:
                break
            got = ahead.take(i)
            img = frame(i) if got is None else got[0]
            if s.hand_refit_every and done and done % s.hand_refit_every == 0:
                seen = sorted(poses)
                pick = [seen[j] for j in np.unique(np.linspace(
                    0, len(seen) - 1, s.hand_fit_frames).round().astype(int))]
                self._fit_hands(frame, pick, poses, present)
            if got is None:
                hands = self._segment_hands(img, footprint)
                hand_stats[i] = mask_stats(hands)  # the labels' action mask and hand circle
            else:
                hands, hand_stats[i] = got[1], got[2]
            full = self._model_of(frozenset(present))
            # what holds parts back: the parts that can be judged (a small or hidden part
            # would be seen leaving only through the graph); free: what could leave now,
            # among those and the slivers, which are judged but hold nothing back
            holding_back = present - undetectable - colourless
            free = {p for p in holding_back | (slivers & present)
                    if is_free(p, holding_back, self.blockers)}
            hyps = [full]
            if s.hypotheses and len(present) > 1:
                # every frame: the parts that look gone and those a hand is on (a part only
                # leaves in a hand; lifting a large one drags the full model's contour along)
                cands = sorted((suspects | touched | set(beaten) | set(won)) & free)
                if done % max(s.hypothesis_every, 1) == 0:
                    cands = sorted(free)
                hyps += [self._model_of(frozenset(present - {p})) for p in cands]
            else:
                cands = []
            prev = pose
            results = self.tracker.track_step(img, hyps, pose, exclusion=hands)
            best = max(range(len(results)), key=lambda j: results[j].confidence)
            # A model without part p that explains the outline clearly better than the whole
            # assembly, frame after frame, says p has gone (a wheel hub whose colours say
            # little): the second kind of evidence, counted like Eq. 1's
            for j, p in enumerate(cands, start=1):
                if results[j].confidence >= results[0].confidence + s.hypothesis_evidence:
                    beaten.setdefault(p, [i, 0])[1] += 1
                else:
                    beaten.pop(p, None)
            # ... and the outline can also say a part is there: without it the model fits
            # clearly worse (a thin grille looks gone where a missing bumper drags the
            # whole model's pose a few pixels off); its colours are not trusted then
            outline_present = {p for j, p in enumerate(cands, start=1)
                               if results[j].confidence <= results[0].confidence
                               - s.hypothesis_margin}
            if self.trace is not None:
                self.trace(i, {"~hyps": " ".join(
                    f"{'full' if j == 0 else cands[j - 1]}={r.confidence:.2f}"
                    for j, r in enumerate(results))})
            # prefer the full assembly unless a hypothesis is clearly better
            if results[0].confidence >= results[best].confidence - s.hypothesis_margin:
                best = 0
            winner = cands[best - 1] if best > 0 else None
            pose, conf = results[best].pose, float(results[best].confidence)
            holding = False
            if conf < s.confident:
                # a hand over much of the outline can pull the contour away; the camera moves
                # slowly, so the previous pose is kept when it explains the frame better ...
                held = self.tracker.confidence(img, full, prev, hands)
                # ... and while a hand moves a large part nothing explains the frame well (the
                # part is neither in its seat nor gone): the camera pose is held until the
                # part has left or is back, instead of following the part's contour
                # ... the hold lasts while the handled part is still thought present (in the
                # hand, it moves with the hand, not with the camera); once it has been seen
                # gone, while the hand is still over the object (carrying the part across
                # it) or the held pose explains the frame at least as well as the update
                in_hand = bool(held_parts & present)
                holding = (handled >= s.handled_share_hold or (hold_run > 0 and (
                    in_hand or held >= conf or hands_near(hands, footprint) > 0.02))) \
                    and hold_run < s.hold_max_frames
                if holding and hold_run == 0:  # the large part(s) being moved
                    held_parts = {q for q, sh in touched_share.items()
                                  if sh >= s.handled_share_hold} or \
                        {max(touched_share, key=touched_share.__getitem__)}
                if held > conf + s.hold_margin or holding:
                    pose, conf = prev, held
                    winner = None
            hold_run = hold_run + 1 if holding else 0
            if conf > s.confident:
                good = 0.9 * good + 0.1 * conf
            if holding:
                low_run = 0  # a held pose under a moving part is not a lost track
            elif conf < max(s.lost_confidence, s.lost_share * good):
                low_run += 1
                if low_run >= s.lost_frames and done - last_try >= s.register_every:
                    last_try = done
                    tracked = pose
                    pose = self._reregister(img, present, hands, tracked)
                    if pose is not tracked:
                        registrations += 1
                    low_run = 0
            else:
                low_run = 0
            poses[i], confs[i] = pose.copy(), conf
            self.tracker.settings = fast if conf > s.confident else slow
            part_index = self._render_ids(pose, present)
            d = s.stats_downscale
            small_hands = hands[::d, ::d][:part_index.shape[0], :part_index.shape[1]]
            footprint = cv2.resize((part_index >= 0).astype(np.uint8), (img.shape[1],
                                   img.shape[0]), interpolation=cv2.INTER_NEAREST) > 0
            if i > 0 and not (s.hand_refit_every and (done + 1) % s.hand_refit_every == 0):
                ahead.start(i - 1, footprint)  # beside the rest of this frame (no refit next)
            small = cv2.resize(img, (self.ks.width, self.ks.height),
                               interpolation=cv2.INTER_NEAREST)
            bins = colour_bins(small, self.colours.bits)
            stats = self._part_stats(part_index, bins, small_hands)
            # hands' overlap with every present part's footprint, for ordering inferences
            if hand_stats[i][0]:
                pids = list(present)
                sel = [self.index[p] for p in pids]
                for pid, box in zip(pids, bboxes_px(self.k, pose, self.part_lo[sel],
                                                    self.part_hi[sel]), strict=True):
                    if box is not None:
                        x0, y0, x1, y1 = box
                        cover = float(hands[y0:y1, x0:x1].mean())
                        overlap[pid] += cover
                        # a visit: a hand on or next to the box (the hand holding the
                        # screwdriver that takes a taillight out is a tool's length away)
                        m = max(s.touch_px, x1 - x0, y1 - y0)
                        if cover > 0 or hands[max(0, y0 - m):y1 + m,
                                              max(0, x0 - m):x1 + m].any():
                            tl = touches.setdefault(pid, [])
                            tl.append(i)
                            if len(tl) > 2000:  # bounded: the last ~minute of visits
                                del tl[:1000]
                            if self.trace is not None:
                                self.trace(i, {"~touch": pid})
                        overlap_t[pid] += cover * done
                        if self.trace is not None and cover > 0:
                            self.trace(i, {"~cover": f"{pid}={cover:.2f}"})
            observations: dict[str, PartObservation] = {}
            why: dict[str, str] = {}  # for self.trace: why each part was or was not judged
            tracing = self.trace is not None
            touched_now: set[str] = set()
            below_uncounted: set[str] = set()  # look gone, not counted (hands near, outline)
            colour_present: set[str] = set()  # judged, and its colours say it is there
            for pid in sorted(present):
                st = stats.get(self.index[pid])
                if st is None:
                    why[pid] = "unseen"
                    undetectable.add(pid)
                    slivers.discard(pid)
                    continue
                n_px, big, solid, share, p_o, box = st
                if (1.0 - share) * n_px >= 4 and self.colours.learned[self.index[pid]]:
                    # a clock for inferred and late-judged parts (fall_time.py), read once
                    # its colours are known (before, P(O_k) is 0 whatever is there)
                    ev = evidence.setdefault(pid, [])
                    ev.append((i, p_o))
                    if len(early[pid]) < s.reference_frames:
                        early[pid].append(p_o)
                    if len(ev) > 4000:  # bounded: its early level and the last ~2 minutes
                        del ev[50:1050]
                why[pid] = f"{p_o:+.2f} px{n_px} hand{share:.2f}" if tracing else ""
                if big:
                    seen_big.add(pid)
                    # a sliver (a taillight, an axle seen end-on) is judged, but does not hold
                    # a large part back: in the frames it is judged at all, it flickers in
                    # and out of its 25x25 box
                    if solid:
                        undetectable.discard(pid)
                        slivers.discard(pid)
                    else:
                        undetectable.add(pid)
                        slivers.add(pid)
                    if share > 0.0:
                        touched_now.add(pid)
                else:
                    undetectable.add(pid)
                    slivers.discard(pid)
                    why[pid] += " small"
                    continue
                if share > rs.max_hand_share or not big:
                    why[pid] += " hidden" if big else " small"
                    continue
                if not solid and conf < rs.t_track:
                    # a sliver is a few pixels wide: a pose that is not sure of itself misses
                    # it by its whole width, which reads like the part has gone
                    why[pid] += " sliver"
                    continue
                if not self.colours.learned[self.index[pid]]:
                    # hidden until now (under a shell that just left): nothing to compare
                    # with until a confident frame has taught its colours
                    why[pid] += " unlearned"
                    continue
                ref = reference[pid]
                if len(ref) < s.reference_frames:
                    # the part is known present (nothing can leave before it is judged):
                    # its own P(O_k) sets the level removal is measured against
                    ref.append(p_o)
                    if len(ref) == s.reference_frames and \
                            float(np.median(ref)) < s.min_reference:
                        colourless.add(pid)  # like a small part: inferred from the graph
                    why[pid] += " ref"
                    continue
                if pid in colourless or pid not in free:
                    why[pid] += " colourless" if pid in colourless else " blocked"
                    continue
                level = min(rs.t_removed, s.removal_share * float(np.median(ref)))
                if p_o >= s.colour_veto_share * float(np.median(ref)):
                    colour_present.add(pid)
                verdict = Verdict.BELOW if p_o < level else Verdict.PRESENT
                hist = history.setdefault(pid, [])
                hist.append((i, p_o, level))
                if len(hist) > 64:
                    del hist[:32]
                if verdict is Verdict.BELOW and pid in outline_present:
                    why[pid] += " outline"
                    below_uncounted.add(pid)
                    continue
                if verdict is Verdict.BELOW and s.hand_clear_px >= 0 and hand_near_box(
                        small_hands, box, s.hand_clear_px // s.stats_downscale):
                    # a part leaves in a hand, and what the hand carries past other parts
                    # hides them (a bumper carried across the grille): "gone" counts only
                    # once the hands are clear of the part; the onset is still found in
                    # the history, and the part stays a suspect for the hypotheses
                    why[pid] += " near"
                    below_uncounted.add(pid)
                    continue
                observations[pid] = PartObservation(verdict, p_o, n_px, share)
            suspects = {p for p, o in observations.items() if o.verdict is Verdict.BELOW} | \
                below_uncounted
            if conf > rs.t_track or not self.colours.learned.any():
                # a part learns its colours only while it surely is there (may_learn)
                learn = []
                for p in present - suspects:
                    st = stats.get(self.index[p])
                    if st is None or may_learn(st[4], reference[p] or early[p],
                                               t_track=rs.t_track, share=s.learn_share,
                                               frames=s.reference_frames):
                        learn.append(self.index[p])
                self.colours.update(bins, part_index, self._region(part_index),
                                    np.array(learn, int), small_hands)
            touched = touched_now & free  # only a removable part can be moving away
            total_px = sum(st[0] for st in stats.values())
            touched_share = {p: stats[self.index[p]][0] / total_px for p in touched} \
                if total_px else {}
            handled = max(touched_share.values(), default=0.0)
            if self.trace is not None:
                for p, o in observations.items():
                    why[p] += " BELOW" if o.verdict is Verdict.BELOW else " judged"
                self.trace(i, why)
            # the model without p was the best explanation of the frame, frame after
            # frame, with p not under a hand (a hand over a part's outline can make the
            # model without it fit better for a while): p has gone even where neither its
            # colours (a bumper's seat showing a chassis nearly its colour) nor the outline
            # alone pass their thresholds
            for p in list(won):
                if p != winner:
                    won.pop(p)
            if winner is not None:
                st = stats.get(self.index[winner])
                if st is None or st[3] <= rs.max_hand_share:
                    won.setdefault(winner, [i, 0])[1] += 1
            # ... unless its own colours say, clearly, that it is there (a battery whose
            # outline a slightly wrong pose explains better without it)
            for p in colour_present:
                won.pop(p, None)
                beaten.pop(p, None)
            gone_by_outline = [(p, first) for p, (first, n) in won.items()
                               if n >= s.hypothesis_wins and p in present]
            gone_by_outline += [(p, first) for p, (first, n) in beaten.items()
                               if n >= rs.frames_below and p in present]
            for p, _ in gone_by_outline:
                beaten.pop(p, None)
                won.pop(p, None)
            for pid, at in detector.update(i, observations) + gone_by_outline:
                if pid not in present:
                    continue
                if reference[pid]:
                    at = removal_onset(history.get(pid, []), at, float(np.median(reference[pid])))
                hidden = undetectable | colourless
                if s.fall_timing:
                    # seen leaving long after its own evidence fell (too small to judge
                    # until the camera turned): it left at the fall, once it could
                    fell = fall_frame(evidence.get(pid, []), touches=touches.get(pid, []))
                    bound = free_from(pid, events, self.blockers, hidden)
                    if fell is not None and bound is not None:
                        fell = min(fell, bound)
                    if fell is not None and fell > at + s.late_fall_frames:
                        late[pid] = fell
                inferred = infer_hidden_removals(
                    pid, present, self.blockers, overlap,
                    detectable=frozenset(seen_big - hidden),
                    hand_time={p: overlap_t[p] / overlap[p] for p in overlap if overlap[p]})
                gone = {p for st in inferred for p in st}
                # ... only those never seen large enough to judge: a hub seen in its tyre
                # leaves in its own time, and taking it with the tyre would hand its pixels
                # to the axle behind it (which then looks gone when the hub goes)
                mates = sorted(q for q in self.step_of.get(pid, frozenset())
                               if q in present and q != pid and q not in gone and q in hidden
                               and q not in seen_big)
                if mates:
                    inferred.append(mates)
                    gone |= set(mates)
                events.append((pid, at, inferred))
                if s.fall_timing:
                    for q in gone:
                        fell = fall_frame(evidence.get(q, []), touches=touches.get(q, []))
                        if fell is not None:
                            fall_of[q] = fell
                present -= gone | {pid}
                undetectable -= gone
                colourless -= gone
                for p in gone | {pid}:
                    detector.forget(p)
                overlap = {p: 0.0 for p in self.ids}
                overlap_t = dict(overlap)
                suspects.discard(pid)
                st = stats.get(self.index[pid])
                if present and st is not None and total_px and \
                        st[0] / total_px >= s.handled_share_hold:
                    # a large part has gone: the object's colours are not what they were
                    # (a red shell over a dark chassis); the contour models start again
                    rest_model = self._model_of(frozenset(present))
                    self.tracker.init_histograms(img, self.masks(rest_model, pose, self.k),
                                                 hands)
                    # parts it hid (seats under a shell) were judged on the few pixels that
                    # showed through, and the light on what is left changed (the shell's
                    # shadow is gone): every colour model and reference level starts again
                    for q in present:
                        self.colours.learned[self.index[q]] = False
                        reference[q] = []
                        early[q] = []
                        evidence[q] = []
                        colourless.discard(q)
            if progress is not None:
                progress(done + 1, n_frames)
        ahead.close()
        # Frames before the first part arrived show no object: the camera pose is carried on
        # from the last tracked frame with confidence 0 (the poses cover every frame).
        for f in range(min(poses) - 1, -1, -1):
            poses[f], confs[f] = poses[f + 1].copy(), 0.0
        # Whatever is still there at the first frame was placed before the video began (or
        # was never seen leaving): the video says nothing of when, so the steps (the
        # author's, else the planner's) place it among what was seen, one step per group.
        order = {p: i for i, g in enumerate(self.step_groups) for p in g}
        rest: list[list[str]] = []
        for p in sorted(present, key=lambda q: (order.get(q, len(order)), self.ids.index(q))):
            if rest and order.get(p, -1) == order.get(rest[-1][0], -2):
                rest[-1].append(p)
            else:
                rest.append([p])
        events, alone = place_by_fall(retime_late(events, late), fall_of)
        seq = assemble_steps(events, rest, n_frames, alone, order if order else None)
        removal_frames = {p: f + 1 for p, f, _ in events}
        for _, f, inferred in events:
            for group in inferred:
                for q in group:
                    removal_frames.setdefault(q, f + 1)
        never_judged = set(self.ids) - seen_big
        return RecoveredSequence(seq, poses, confs, removal_frames, never_judged | colourless,
                                 registrations, self.register_s, hand_stats)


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
