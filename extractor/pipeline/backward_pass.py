"""One frame of the backward pass (pipeline.sequence): its steps, in the order they run.

:meth:`BackwardPass.step` reads a frame and its hands, tracks the pose (the full assembly
and one hypothesis per removable part), holds it while a hand moves a large part or
registers again when the track is lost, renders the present parts' footprints, judges each
part's evidence and applies the removals it finds. The extractor (sequence.py) holds the
models, renderers and settings; the state carried between frames is a
:class:`~extractor.pipeline.pass_state.PassState`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from extractor.output.labels import mask_stats
from extractor.pipeline.camera_motion import background_shift_px, grey_small
from extractor.pipeline.fall_time import free_from, judged_there_at, mate_fall
from extractor.pipeline.hands import HandsAhead
from extractor.pipeline.part_colours import colour_bins, may_learn
from extractor.pipeline.pass_state import FrameState, PartStats, PassState, looks_lost
from extractor.pipeline.recovered import below_since, removal_onset
from extractor.pipeline.regions import bboxes_px, hand_near_box, hands_near
from extractor.vision.inference import infer_hidden_removals
from extractor.vision.removal import PartObservation, Verdict

if TYPE_CHECKING:
    from extractor.pipeline.sequence import SequenceExtractor

# background_shift_px's input for one frame: (previous grey, grey, keep-out mask)
_ShiftInput = tuple[np.ndarray, np.ndarray, np.ndarray]


class BackwardPass:
    """The per-frame work of ``SequenceExtractor.run`` on the state it carries."""

    def __init__(self, ex: SequenceExtractor, frame: Callable[[int], np.ndarray],
                 state: PassState) -> None:
        self.ex, self.frame, self.st = ex, frame, state
        self.s = ex.settings
        self.rs = ex.settings.removal
        # the short Newton schedule for the frame after a confident one
        self.slow = ex.tracker.settings
        self.fast = replace(self.slow, scales_px=self.s.confident_scales_px)
        self.ahead = HandsAhead(ex._segment_hands, frame)  # the next frame's hands, segmented
        self.prev_grey: np.ndarray | None = None  # the frame read before, grey, half size
        # the background's last shifts (camera_moves), or what measures them
        self.shifts: list[float | _ShiftInput | None] = []

    def step(self, i: int, done: int) -> None:
        """Frame ``i``, the ``done``-th of the pass."""
        f = self.read(i, done)
        self.background_shift(f)
        self.track(f)
        holding = self.hold(f)
        self.recover(f, holding)
        self.measure(f)
        self.record_hand_visits(f)
        self.judge_parts(f)
        self.learn_colours(f)
        self.note_touched(f)
        self.apply_removals(f)

    def close(self) -> None:
        self.ahead.close()

    def finish(self) -> None:
        """After the pass: a part still there whose own evidence fell next to a hand (a
        steering column too thin to judge, its colours gone from its seat long before the
        first frame) left at that fall, as a detected part judged late would be placed
        (_remove), also one whose fall came before a large part's removal (restart_levels
        keeps its evidence); the others were placed before the video began
        (PassState.recovered)."""
        st = self.st
        if not self.s.fall_timing:
            return
        hidden = st.undetectable | st.colourless
        for pid in sorted(st.present):
            # ... where it fell clearly (fall_time.fell_clearly): one that still reads more
            # like itself than its surroundings is placed by the author's steps (recovered)
            fell = st.clear_fall_of_part(pid)
            if fell is None:
                continue
            bound = free_from(pid, st.events, self.ex.blockers, hidden)
            st.events.append((pid, 0, []))
            st.late[pid] = fell if bound is None else min(fell, bound)
            st.forget_removed(pid, set())

    # -- the pose ------------------------------------------------------------------------
    def read(self, i: int, done: int) -> FrameState:
        """The frame and its hands (segmented ahead, beside the previous frame's work, unless
        the hand model was refitted in between), and what could leave now."""
        s, st, ex = self.s, self.st, self.ex
        got = self.ahead.take(i)
        img = self.frame(i) if got is None else got[0]
        if s.hand_refit_every and done and done % s.hand_refit_every == 0:
            seen = sorted(st.poses)
            pick = [seen[j] for j in np.unique(np.linspace(
                0, len(seen) - 1, s.hand_fit_frames).round().astype(int))]
            ex._fit_hands(self.frame, pick, st.poses, st.present)
        if got is None:
            hands = ex._segment_hands(img, st.footprint)
            st.hand_stats[i] = mask_stats(hands)  # the labels' action mask and hand circle
        else:
            hands, st.hand_stats[i] = got[1], got[2]
        full = ex._model_of(frozenset(st.present))
        return FrameState(i, done, img, hands, full, st.free_parts(ex.blockers))

    def track(self, f: FrameState) -> None:
        """The region tracker's pose for the full assembly and, as hypotheses, for the
        assembly without each removable part; the full assembly's unless one is clearly
        better. The hypotheses' confidences are also evidence of what is or is not there."""
        s, st, ex = self.s, self.st, self.ex
        hyps = [f.full]
        if s.hypotheses and len(st.present) > 1:
            # every frame: the parts that look gone and those a hand is on (a part only
            # leaves in a hand; lifting a large one drags the full model's contour along)
            f.cands = sorted((st.suspects | st.touched | set(st.beaten) | set(st.won)) & f.free)
            if f.done % max(s.hypothesis_every, 1) == 0:
                f.cands = sorted(f.free)
            hyps += [ex._model_of(frozenset(st.present - {p})) for p in f.cands]
        f.prev = st.pose
        results = ex.tracker.track_step(f.img, hyps, st.pose, exclusion=f.hands)
        best = max(range(len(results)), key=lambda j: results[j].confidence)
        f.hyp_confs = [r.confidence for r in results]  # counted once the hands are known
        # ... and the outline can also say a part is there: without it the model fits
        # clearly worse (a thin grille looks gone where a missing bumper drags the
        # whole model's pose a few pixels off); its colours are not trusted then
        f.outline_present = {p for j, p in enumerate(f.cands, start=1)
                             if results[j].confidence <= results[0].confidence
                             - s.hypothesis_margin}
        if ex.trace is not None:
            ex.trace(f.i, {"~hyps": " ".join(
                f"{'full' if j == 0 else f.cands[j - 1]}={r.confidence:.2f}"
                for j, r in enumerate(results))})
        # prefer the full assembly unless a hypothesis is clearly better
        if results[0].confidence >= results[best].confidence - s.hypothesis_margin:
            best = 0
        f.winner = f.cands[best - 1] if best > 0 else None
        st.pose, f.conf = results[best].pose, float(results[best].confidence)

    def hold(self, f: FrameState) -> bool:
        """Keep the previous pose where it explains the frame better, or while a hand moves
        a large part; True while such a hold lasts."""
        s, st = self.s, self.st
        holding = False
        if f.conf < s.confident:
            # a hand over much of the outline can pull the contour away; the camera moves
            # slowly, so the previous pose is kept when it explains the frame better ...
            held = self.ex.tracker.confidence(f.img, f.full, f.prev, f.hands)
            # ... and while a hand moves a large part nothing explains the frame well (the
            # part is neither in its seat nor gone): the camera pose is held until the
            # part has left or is back, instead of following the part's contour
            # ... for as long as a hand is there to move it (PassState.hold_lasts)
            holding = st.hold_lasts(held, f.conf, lambda: hands_near(f.hands, st.footprint),
                                    s.handled_share_hold, s.hold_max_frames, s.hold_hand_gap,
                                    self.camera_moves)
            if holding and st.hold_run == 0:  # the large part(s) being moved
                st.held_parts = {q for q, sh in st.touched_share.items()
                                 if sh >= s.handled_share_hold} or \
                    {max(st.touched_share, key=st.touched_share.__getitem__)}
            if st.takes_held_pose(held, f.conf, holding, s.hold_margin):
                st.pose, f.conf = f.prev, held
                f.winner = None
        st.hold_run = st.hold_run + 1 if holding else 0
        return holding

    def background_shift(self, f: FrameState) -> None:
        """The background's image motion since the frame read before (camera_motion.py),
        outside the object's box grown by ``object_band_px`` and the hands; kept for the last
        three frames (None: unknown, a plain table or a cut). Measured only when asked
        (camera_moves, when a hold would start: a few frames of the pass), from the grey
        frames and masks kept here: the corner flow costs ~3 ms a frame, a tenth of the
        pass's, and the same shifts come out whenever they are measured."""
        grey = grey_small(f.img)
        shift: float | _ShiftInput | None = None
        if self.prev_grey is not None:
            fp = self.st.footprint
            rows, cols = np.flatnonzero(fp.any(axis=1)), np.flatnonzero(fp.any(axis=0))
            keep_out = f.hands.copy()
            if rows.size:
                m = self.s.object_band_px
                keep_out[max(0, rows[0] - m):rows[-1] + m + 1,
                         max(0, cols[0] - m):cols[-1] + m + 1] = True
            shift = (self.prev_grey, grey, keep_out)
        self.prev_grey = grey
        self.shifts = [*self.shifts[-2:], shift]
        if self.ex.trace is not None:
            got = self._measured()[-1]
            self.ex.trace(f.i, {"~camera": "unknown" if got is None else f"{got:.1f}px"})

    def _measured(self) -> list[float | None]:
        """The last shifts, measuring those not measured yet (background_shift)."""
        got = [background_shift_px(*x) if isinstance(x, tuple) else x for x in self.shifts]
        self.shifts = list(got)
        return got

    def camera_moves(self) -> bool:
        """Whether the background moved more than ``camera_moving_px`` a frame in the median
        of the last three frames (one frame's jump, a flash or a blur, is no turn; unknown
        counts as still)."""
        known = [x for x in self._measured() if x is not None]
        return len(known) >= 2 and float(np.median(known)) > self.s.camera_moving_px

    def recover(self, f: FrameState, holding: bool) -> None:
        """When the confidence stays low (a cut, a lost track), register again; then the
        frame's pose is recorded, and the next frame's Newton schedule chosen."""
        s, st = self.s, self.st
        if f.conf > s.confident:
            st.good = 0.9 * st.good + 0.1 * f.conf
        f.lost = looks_lost(f.conf, st.good, s.lost_confidence, s.lost_share)
        if holding:
            st.low_run = 0  # a held pose under a moving part is not a lost track
        elif f.lost:
            st.low_run += 1
            if st.low_run >= s.lost_frames and f.done - st.last_try >= s.register_every:
                st.last_try = f.done
                tracked = st.pose
                st.pose = self.ex._reregister(f.img, st.present, f.hands, tracked)
                if st.pose is not tracked:
                    st.registrations += 1
                st.low_run = 0
        else:
            st.low_run = 0
        st.poses[f.i], st.confs[f.i] = st.pose.copy(), f.conf
        self.ex.tracker.settings = self.fast if f.conf > s.confident else self.slow

    # -- the evidence --------------------------------------------------------------------
    def measure(self, f: FrameState) -> None:
        """The present parts at the frame's pose (one draw): each part's footprint and
        statistics at the stats resolution; the next frame's hands start from the
        footprint."""
        s, st, ex = self.s, self.st, self.ex
        f.part_index = ex._render_ids(st.pose, st.present)
        d = s.stats_downscale
        f.small_hands = f.hands[::d, ::d][:f.part_index.shape[0], :f.part_index.shape[1]]
        st.footprint = cv2.resize((f.part_index >= 0).astype(np.uint8), (f.img.shape[1],
                                  f.img.shape[0]), interpolation=cv2.INTER_NEAREST) > 0
        if f.i > 0 and not (s.hand_refit_every and (f.done + 1) % s.hand_refit_every == 0):
            self.ahead.start(f.i - 1, st.footprint)  # beside the rest of this frame
        small = cv2.resize(f.img, (ex.ks.width, ex.ks.height), interpolation=cv2.INTER_NEAREST)
        f.bins = colour_bins(small, ex.colours.bits)
        f.stats = ex._part_stats(f.part_index, f.bins, f.small_hands)
        f.total_px = sum(p[0] for p in f.stats.values())

    def record_hand_visits(self, f: FrameState) -> None:
        """The hands' overlap with every present part's box, for ordering inferences, and
        the frames a hand visited each part (fall_time.py counts a fall only next to one)."""
        st, ex = self.st, self.ex
        if not st.hand_stats[f.i][0]:
            return
        pids = list(st.present)
        sel = [ex.index[p] for p in pids]
        boxes = bboxes_px(ex.k, st.pose, ex.part_lo[sel], ex.part_hi[sel])
        st.record_hand_visits(f.i, f.done, f.hands, zip(pids, boxes, strict=True),
                              self.s.touch_px, ex.trace)

    def judge_parts(self, f: FrameState) -> None:
        """Every present part, in name order: how it can be judged in this view, and, where
        it can, Eq. 1's observation of it."""
        for pid in sorted(self.st.present):
            p = f.stats.get(self.ex.index[pid])
            self.st.note_sight(pid, 0 if p is None else p[0], self.s.sight_gap_frames)
            if p is None:
                f.why[pid] = "unseen"
                self.st.undetectable.add(pid)
                self.st.slivers.discard(pid)
                continue
            if self._size_up(f, pid, p):
                obs = self._judge(f, pid, p)
                if obs is not None:
                    f.observations[pid] = obs

    def _size_up(self, f: FrameState, pid: str, p: PartStats) -> bool:
        """Record the part's evidence clock and whether its footprint is large (and solid)
        enough to judge and to hold others back; False when it is too small to judge."""
        s, st, ex = self.s, self.st, self.ex
        n_px, big, solid, share, p_o, _ = p
        if share > 0.0 and ex.colours.learned[ex.index[pid]]:
            st.grasped.add(pid)  # it may leave with the hand from now on
        # ... not at a pose that does not explain the frame (f.lost): the footprint is not
        # where the part is, and a thin part's falls there (an axle missed by its width
        # while a held pose drifts from the moving camera) is no clock
        if (1.0 - share) * n_px >= 4 and ex.colours.trained[ex.index[pid]] and not f.lost:
            # a clock for inferred and late-judged parts (fall_time.py), read once its
            # colours are known (before, P(O_k) is 0 whatever is there) ... and on the
            # colours it knew while a restart of the levels waits for a confident frame to
            # learn them afresh: the steering wheel taken in the unsure frames after the
            # shell had gone read 0.7, then -0.7 on its old model, and nothing recorded it
            # (once learned afresh, from its seat, it read "there")
            st.add_evidence(pid, f.i, p_o, round((1.0 - share) * n_px), s.reference_frames)
        f.why[pid] = f"{p_o:+.2f} px{n_px} hand{share:.2f}" if ex.trace is not None else ""
        if not big:
            st.undetectable.add(pid)
            st.slivers.discard(pid)
            f.why[pid] += " small"
            return False
        st.seen_big.add(pid)
        # a sliver (a taillight, an axle seen end-on) is judged, but does not hold a large
        # part back: in the frames it is judged at all, it flickers in and out of its
        # 25x25 box
        if solid:
            st.undetectable.discard(pid)
            st.slivers.discard(pid)
        else:
            st.undetectable.add(pid)
            st.slivers.add(pid)
        if share > 0.0:
            f.touched_now.add(pid)
        return True

    def _judge(self, f: FrameState, pid: str, p: PartStats) -> PartObservation | None:
        """Eq. 1's observation of a large part, or None where this frame cannot say
        whether it has gone (f.why says why)."""
        s, rs, st, ex = self.s, self.rs, self.st, self.ex
        _, _, solid, share, p_o, box = p
        if share > rs.max_hand_share:
            f.why[pid] += " hidden"
            return None
        if not solid and f.conf < rs.t_track:
            # a sliver is a few pixels wide: a pose that is not sure of itself misses it by
            # its whole width, which reads like the part has gone
            f.why[pid] += " sliver"
            return None
        if not ex.colours.learned[ex.index[pid]]:
            # hidden until now (under a shell that just left): nothing to compare with
            # until a confident frame has taught its colours
            f.why[pid] += " unlearned"
            return None
        ref = st.reference[pid]
        if len(ref) < s.reference_frames and f.lost:
            f.why[pid] += " lost"  # no level from a pose that misses the part
            return None
        if pid not in f.free or not st.level_known(pid, s.reference_frames,
                                                   s.grasp_reference_frames):
            # the part is known present (blocked, or no hand has been on it since its
            # colours were learned: it cannot have left): its own P(O_k) sets the level
            # removal is measured against
            if len(ref) < s.reference_frames:
                st.add_reference(pid, p_o, s.reference_frames, s.min_reference)
                f.why[pid] += " ref"
            else:
                f.why[pid] += " colourless" if pid in st.colourless else " blocked"
            return None
        if pid in st.colourless:
            f.why[pid] += " colourless"
            return None
        level = min(rs.t_removed, s.removal_share * float(np.median(ref)))
        if p_o >= s.colour_veto_share * float(np.median(ref)):
            f.colour_present.add(pid)
        verdict = Verdict.BELOW if p_o < level else Verdict.PRESENT
        if verdict is Verdict.PRESENT and len(ref) < s.reference_frames:
            # judged early (a hand has been on it) and still there: its level fills up
            st.add_reference(pid, p_o, s.reference_frames, s.min_reference)
        hist = st.history.setdefault(pid, [])
        hist.append((f.i, p_o, level))
        # bounded, but longer than a hand stays near a part that has left: while hands
        # work next to it (the wheels beside a seat), its "gone" waits for them to clear
        # for hundreds of frames, and the onset (removal_onset) walks back over all of them
        if len(hist) > s.history_frames:
            del hist[:len(hist) - s.history_frames // 2]
        # the part that is most of the object's footprint shows clearly the colours of
        # something else (under minus its level)
        object_gone = p_o < -level and p[0] >= 0.5 * f.total_px
        if verdict is Verdict.BELOW and f.lost and not object_gone:
            # a pose that does not explain the frame (f.lost) cannot say a part is missing:
            # while a hold keeps the pose of some frames ago the camera moves on, and the
            # footprints slide off what is still there (a thin axle first, by its width).
            # The frame stays in the history (the onset of a removal seen once the pose is
            # good again) and the part a suspect for the hypotheses. A pose that misses the
            # object still overlaps it (P(O_k) a mix near 0); where the part that is most
            # of the object's footprint shows clearly the colours of something else (under
            # minus its level), the object itself has gone (a chassis lifted away, with
            # nothing but two unjudged small parts left)
            f.why[pid] += " lost"
            f.below_uncounted.add(pid)
            return None
        if verdict is Verdict.BELOW and p_o >= s.clear_below:
            # faint: under its level but reading still more like the part than like what is
            # around it (P(O_k) >= clear_below, 0 by default). Every removal seen on the
            # benchmark videos read under -0.3 (the seat shows the colours of something
            # else); a part whose seat is of nearly its own colour (a dark steering column
            # on a dark chassis) hovers about its level long after it left, and where the
            # light changes, long before: such a frame neither counts nor resets the count
            f.why[pid] += " faint"
            f.below_uncounted.add(pid)
            return None
        if verdict is Verdict.BELOW and pid in f.outline_present:
            f.why[pid] += " outline"
            f.below_uncounted.add(pid)
            return None
        if verdict is Verdict.BELOW and s.hand_clear_px >= 0 \
                and st.doubts_near(pid, f.lost, object_gone) \
                and hand_near_box(f.small_hands, box, s.hand_clear_px // s.stats_downscale):
            # a part leaves in a hand, and what the hand carries past other parts hides
            # them (a bumper carried across the grille): "gone" counts only once the hands
            # are clear of the part; the onset is still found in the history, and the part
            # stays a suspect for the hypotheses. Not for the part whose move holds the
            # pose (a shell lifted off): at the held pose its seat shows what it covered,
            # where that pose explains the frame (not lost: a track lost under the hold,
            # the shell's footprint off the object, is no sight of its seat), or where it
            # was most of the object and has gone (object_gone: a base carried off the
            # table leaves nothing for any pose to explain)
            f.why[pid] += " near"
            f.below_uncounted.add(pid)
            return None
        return PartObservation(verdict, p_o, p[0], share)

    def learn_colours(self, f: FrameState) -> None:
        """The parts that look gone become suspects; in a confident frame, the colour
        models of the parts surely there learn (may_learn)."""
        s, rs, st, ex = self.s, self.rs, self.st, self.ex
        st.suspects = {p for p, o in f.observations.items() if o.verdict is Verdict.BELOW} | \
            f.below_uncounted
        if f.conf > rs.t_track or not ex.colours.learned.any():
            learn = []
            for p in st.present - st.suspects:
                ps = f.stats.get(ex.index[p])
                # once a hand has been on it, the few values from before are its level
                frames = s.grasp_reference_frames if p in st.grasped else s.reference_frames
                if ps is not None and \
                        st.learns_nothing(p, ps[4], s.reference_frames, s.learn_share,
                                          ex.judged_px):
                    continue
                if self.first_model_waits(p):
                    continue
                if ps is None or may_learn(ps[4], st.reference[p] or st.early[p],
                                           t_track=rs.t_track, share=s.learn_share,
                                           frames=frames):
                    learn.append(ex.index[p])
                    if ps is not None and 0 < len(st.reference[p]) < s.reference_frames:
                        st.learned_for_reference.add(p)  # from a frame of its reference
            ex.colours.update(f.bins, f.part_index, ex._region(f.part_index),
                              np.array(learn, int), f.small_hands)

    def first_model_waits(self, pid: str) -> bool:
        """Whether ``pid``'s colours, not learned yet (hidden until now, or unlearned when
        the levels restarted), wait for the pose's hold to end: the first frame teaches a
        model fully, and while a hand moves a large part (the hold) that part may be over
        anything, and it is not in the hand mask. Car seed 16's seat learned the red of the
        shell being lifted off over it, read -1 from then on, and was found gone 300 frames
        early. (Waiting for no hand next to the part at all was worse: hands work beside
        the seats for hundreds of frames, on the wheels, and car seed 18's seat was judged,
        and found gone, only after the rear wheels.)"""
        return self.st.hold_run > 0 and not self.ex.colours.learned[self.ex.index[pid]]

    def note_touched(self, f: FrameState) -> None:
        """The removable parts a hand is on and the largest one's share of the object: the
        next frames' hypotheses and the pose's hold."""
        st, ex = self.st, self.ex
        st.touched = f.touched_now & f.free  # only a removable part can be moving away
        st.touched_share = {p: f.stats[ex.index[p]][0] / f.total_px for p in st.touched} \
            if f.total_px else {}
        st.handled = max(st.touched_share.values(), default=0.0)
        if ex.trace is not None:
            for p, o in f.observations.items():
                f.why[p] += " BELOW" if o.verdict is Verdict.BELOW else " judged"
            ex.trace(f.i, f.why)

    # -- removals ------------------------------------------------------------------------
    def apply_removals(self, f: FrameState) -> None:
        """The parts found gone in this frame, by Eq. 1 or by the outline, each with the
        not-yet-removed parts that blocked it (inferred just before). Of several Eq. 1
        finds in one frame, only the first to begin (the largest of those) stands: the
        others were measured with it still in the model, and are counted again."""
        s, rs, st, ex = self.s, self.rs, self.st, self.ex
        counts = False  # the winner is not under a hand
        if f.winner is not None:
            ps = f.stats.get(ex.index[f.winner])
            counts = ps is None or ps[3] <= rs.max_hand_share
        st.count_wins(f.i, f.winner, counts, f.colour_present)
        # ... and so with the model without a part beating the whole one: not while the part
        # is mostly under a hand (the hand's outline is cut from the model's, not the part's)
        covered = {p for p in f.cands if (ps := f.stats.get(ex.index[p])) is not None
                   and ps[3] > rs.max_hand_share}
        st.count_beaten(f.i, f.cands, f.hyp_confs, s.hypothesis_evidence, covered)
        gone_by_outline = st.gone_by_outline(s.hypothesis_wins, rs.frames_below)
        # the removal that began first (in reading order), the largest of those, is the
        # cause of the others found in the same frame, if any. Began: since when the part
        # has looked gone (below_since), the frames its count could not use included (a
        # front bumper read gone with a hand near it for four frames, and the thin grille
        # its missing outline dragged the pose off only then began to count)
        found = sorted(st.detector.update(f.i, f.observations),
                       key=lambda pa: (-below_since(st.history.get(pa[0], []), pa[1]),
                                       -f.observations[pa[0]].footprint_px))
        for pid, at in found[1:]:
            # its frames below were measured at poses fitted to a model that still held
            # the first (a front bumper carried off drags the pose, and the thin grille's
            # footprint slides off the grille): its count starts again on the corrected
            # model, its history kept for the onset
            st.detector.forget(pid)
            if self.ex.trace is not None:
                self.ex.trace(f.i, {"~recount": f"{pid}@{at}"})
        for pid, at in found[:1] + gone_by_outline:
            if pid in st.present:
                self._remove(f, pid, at)

    def _remove(self, f: FrameState, pid: str, at: int) -> None:
        """``pid`` left at (about) frame ``at``: its removal event, the parts inferred with
        it, and what changes for the parts that are left."""
        s, st, ex = self.s, self.st, self.ex
        # its place among the removals: since when it has looked gone (its detection can
        # come hundreds of frames later, once the hands beside it are clear)
        st.gone_since[pid] = below_since(st.history.get(pid, []), at)
        if st.reference[pid]:
            at = removal_onset(st.history.get(pid, []), at, float(np.median(st.reference[pid])))
        hidden = st.undetectable | st.colourless
        if s.fall_timing:
            # seen leaving long after its own evidence fell (too small to judge until the
            # camera turned): it left at the fall, once it could
            fell = st.fall_of_part(pid)
            if fell is not None and st.fall_px(pid, fell) < ex.judged_px:
                # a "fall" on a few pixels is noise (gone_by_own_fall): car seed 2's front
                # axle, 4 pixels of it beside a seat, "fell" 1100 frames before it left
                fell = None
            bound = free_from(pid, st.events, ex.blockers, hidden)
            if fell is not None and bound is not None:
                fell = min(fell, bound)
            # ... but not where it was judged there, clearly and often, after that "fall"
            # (car seed 4: a rear axle under its wheels, a few pixels until the wheels had
            # gone, whose noise fell beside the hand taking a tyre off, 840 frames before
            # it was seen in its seat and then leaving), nor where it was judged there just
            # before it (car seed 5: a grille turned edge-on by the camera)
            if fell is not None and fell > at + s.late_fall_frames and \
                    st.judged_present(pid, at, fell) < s.late_present_frames and \
                    (not judged_there_at(st.history.get(pid, []), fell)
                     or st.clear_fall_of_part(pid) is not None):
                st.late[pid] = fell
        inferred = infer_hidden_removals(
            pid, st.present, ex.blockers, st.overlap,
            detectable=frozenset(st.seen_big - hidden),
            hand_time={p: st.overlap_t[p] / st.overlap[p] for p in st.overlap if st.overlap[p]})
        gone = {p for step in inferred for p in step}
        # ... and its undetectable step-mates, only those never seen large enough to judge:
        # a hub seen in its tyre leaves in its own time, and taking it with the tyre would
        # hand its pixels to the axle behind it (which then looks gone when the hub goes)
        mates = sorted(q for q in ex.step_of.get(pid, frozenset())
                       if q in st.present and q != pid and q not in gone and q in hidden
                       and q not in st.seen_big)
        if mates:
            inferred.append(mates)
            gone |= set(mates)
        st.events.append((pid, at, inferred))
        if s.fall_timing:
            for q in gone:
                fell = st.clear_fall_of_part(q)
                if fell is not None:
                    st.fall_of[q] = fell
            # one without a fall goes with its step-mates inferred with it that have one (a
            # pair of lights leaves together), unless its evidence says it was still there
            own = {q: st.fall_of[q] for q in gone if q in st.fall_of}
            # ... or that were seen leaving earlier (the first of a pair of taillights; not
            # the part that inferred it: it goes with that one anyway)
            seen = {m: st.gone_since.get(m, at_m) for m, at_m, _ in st.events if m != pid}
            for q in sorted(gone - own.keys()):
                step = ex.step_of.get(q, frozenset())
                falls = [own[m] for m in step if m in own] + \
                    [seen[m] for m in step if m in seen]
                fell = mate_fall(st.evidence.get(q, []), falls,
                                 present_share=s.colour_veto_share,
                                 follow_frames=s.mates_frames) if falls else None
                if fell is not None:
                    st.fall_of[q] = fell
        st.forget_removed(pid, gone)
        ps = f.stats.get(ex.index[pid])
        if st.present and ps is not None and f.total_px and \
                ps[0] / f.total_px >= s.handled_share_hold:
            # a large part has gone: the object's colours are not what they were (a red
            # shell over a dark chassis); the contour models start again
            rest_model = ex._model_of(frozenset(st.present))
            ex.tracker.init_histograms(f.img, ex.masks(rest_model, st.pose, ex.k), f.hands)
            # parts it hid (seats under a shell) were judged on the few pixels that showed
            # through, and the light on what is left changed (the shell's shadow is gone)
            st.restart_levels(ex.colours.learned, ex.index, ex.judged_px)
