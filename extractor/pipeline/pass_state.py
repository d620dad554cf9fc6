"""The backward pass's state: what it carries from frame to frame, and one frame's findings.

:class:`PassState` is everything the pass (backward_pass.py) keeps between frames: the parts
still present and how each can be judged, the tracked pose and its hold, the evidence each
part has given so far, the removals found. :class:`FrameState` is what one frame's steps
hand each other and forget afterwards. The methods here are the bookkeeping that needs
nothing but this state (no GL, no tracker): they keep the per-frame steps short.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from extractor.output.labels import Circle
from extractor.pipeline.fall_time import (
    fall_frame,
    fell_clearly,
    judged_there,
    place_by_fall,
    retime_late,
)
from extractor.pipeline.recovered import RecoveredSequence, assemble_steps
from extractor.vision.inference import BlockerSets, is_free
from extractor.vision.removal import PartObservation, RemovalDetector
from extractor.vision.silhouette import RigidModel

# per visible part (pipeline.sequence.SequenceExtractor._part_stats): pixels, detectable
# footprint, solid footprint, hand share, P(O_k) over the footprint minus hands, bounding
# box (y0, y1, x0, x1 inclusive)
PartStats = tuple[int, bool, bool, float, float, tuple[int, int, int, int]]
Event = tuple[str, int, list[list[str]]]  # (part, frame, the steps inferred before it)
Trace = Callable[[int, dict[str, str]], None]  # SequenceExtractor.trace


def _no_pixels() -> np.ndarray:
    return np.zeros((0, 0), np.int16)


@dataclass(frozen=True)
class EarlierFall:
    """A fall of a part's evidence that an earlier stretch of sight showed (note_sight):
    its frame, whether it was clear (fall_time.fell_clearly) and the visible pixels it was
    seen on (PassState.fall_px); the clock it was found on has started again since."""

    frame: int
    clear: bool
    px: float


@dataclass
class PassState:
    """What the backward pass carries from one frame to the next."""

    present: set[str]
    pose: np.ndarray  # the camera-from-model pose of the last frame passed
    footprint: np.ndarray  # the present parts' silhouette at that pose (bool, full size)
    detector: RemovalDetector  # Eq. 1's runs below the removal level
    poses: dict[int, np.ndarray]
    confs: dict[int, float] = field(default_factory=dict)
    # the labels' action mask size and hand circle, per frame
    hand_stats: dict[int, tuple[int, Circle | None]] = field(default_factory=dict)
    registrations: int = 1
    # -- how each part can be judged
    undetectable: set[str] = field(default_factory=set)
    slivers: set[str] = field(default_factory=set)  # big enough to judge, too thin to hold
    colourless: set[str] = field(default_factory=set)  # not told from its surroundings
    seen_big: set[str] = field(default_factory=set)  # ever large enough to judge
    # -- evidence
    evidence: dict[str, list[tuple[int, float]]] = field(default_factory=dict)  # (frame, P)
    # the visible pixels (stats resolution) each of those values was measured on
    evidence_px: dict[str, list[int]] = field(default_factory=dict)
    # part -> (frame, P(O_k), removal level) of the frames it was judged
    history: dict[str, list[tuple[int, float, float]]] = field(default_factory=dict)
    # P(O_k) of a part's first judged frames: the level removal is measured against
    reference: dict[str, list[float]] = field(default_factory=dict)
    # parts whose colour model learned in a frame of their reference (add_reference)
    learned_for_reference: set[str] = field(default_factory=set)
    # the first P(O_k) values of every part with pixels (judged or not): the level its
    # colour model keeps learning near (part_colours.may_learn)
    early: dict[str, list[float]] = field(default_factory=dict)
    touches: dict[str, list[int]] = field(default_factory=dict)  # frames a hand visited
    # a hand has been on them since their colours were (re)learned: they may have left
    # with it in any frame since, so their reference level stops being "surely there"
    grasped: set[str] = field(default_factory=set)
    # hands' cover of each part's box since the last removal, and that weighted by the
    # pass's frame counter: the order of inferred removals (inference.py)
    overlap: dict[str, float] = field(default_factory=dict)
    overlap_t: dict[str, float] = field(default_factory=dict)
    suspects: set[str] = field(default_factory=set)  # look gone: hypotheses every frame
    touched: set[str] = field(default_factory=set)  # removable, hand pixels on them
    beaten: dict[str, list[int]] = field(default_factory=dict)  # [first, n] hypothesis won
    won: dict[str, list[int]] = field(default_factory=dict)  # [first, n] it gave the pose
    # -- the pose's hold while a hand moves a large part
    handled: float = 0.0  # the largest touched part's share of the object's footprint
    touched_share: dict[str, float] = field(default_factory=dict)
    held_parts: set[str] = field(default_factory=set)  # large touched parts at hold start
    hold_run: int = 0
    hand_gap: int = 0  # frames of the hold since a hand was last on a held part or near
    low_run: int = 0  # frames in a row the track looked lost
    good: float = 0.85  # running confidence of well-tracked frames
    last_try: int = 0  # the pass's frame counter at the last re-registration
    # -- findings
    events: list[Event] = field(default_factory=list)
    fall_of: dict[str, int] = field(default_factory=dict)  # inferred part -> its fall
    # detected part -> the first frame of the run below its level that led to its removal
    gone_since: dict[str, int] = field(default_factory=dict)
    late: dict[str, int] = field(default_factory=dict)  # detected part -> a much earlier fall
    # frames in a row each part has been out of sight (no footprint, or under 4 px)
    out_of_sight: dict[str, int] = field(default_factory=dict)
    # part -> the fall its evidence showed in an earlier stretch of sight (note_sight)
    fell_in_view: dict[str, EarlierFall] = field(default_factory=dict)
    # a fall is clear where the evidence after it reads under this (fall_time.fell_clearly;
    # SequenceSettings.clear_below)
    clear_below: float = 0.0

    @classmethod
    def start(cls, ids: Sequence[str], pose: np.ndarray, footprint: np.ndarray,
              detector: RemovalDetector, first_frame: int, register_every: int,
              clear_below: float = 0.0) -> PassState:
        """The state before the first (last in the video) frame: every part present."""
        overlap = {pid: 0.0 for pid in ids}
        return cls(present=set(ids), pose=pose, footprint=footprint, detector=detector,
                   poses={first_frame: pose}, overlap=overlap, overlap_t=dict(overlap),
                   reference={pid: [] for pid in ids}, early={pid: [] for pid in ids},
                   last_try=-register_every, clear_below=clear_below)

    def free_parts(self, blockers: BlockerSets) -> set[str]:
        """What could leave now. What holds parts back: the parts that can be judged (a
        small or hidden part would be seen leaving only through the graph); free: the parts
        among those and the slivers (judged, holding nothing back) that nothing holds."""
        holding_back = self.present - self.undetectable - self.colourless
        return {p for p in holding_back | (self.slivers & self.present)
                if is_free(p, holding_back, blockers)}

    def hold_lasts(self, held_conf: float, update_conf: float, near: Callable[[], float],
                   share_hold: float, max_frames: int, hand_gap: int,
                   camera_moves: Callable[[], bool]) -> bool:
        """Whether the camera pose is held in this frame (for at most ``max_frames``).

        It starts when a hand is on a removable part covering ``share_hold`` of the object
        (``handled``), unless the camera is moving then (``camera_moves()``: the pose must
        follow the turn, and a held pose the camera turns away from makes the object's own
        pixels outside the stale footprint look like hand, which would keep the hold going).
        Once started it lasts while a hand is on a part held (``touched``) or hands cover
        more than 2 % of the object's surroundings (``near()``: carrying the part across it),
        and for ``hand_gap`` frames after that (a hand's mask has gaps); or while the held
        pose explains the frame at least as well as the update. A part moves only in a
        hand: with no hand at it nor near the object, what moves in the image is the camera
        (a hold that lasted because the part was merely still thought present kept its pose
        through camera turns, until the track was lost). The callables are evaluated only
        when needed."""
        if self.hold_run >= max_frames:
            return False
        if self.handled >= share_hold and (self.hold_run > 0 or not camera_moves()):
            self.hand_gap = 0
            return True
        if self.hold_run == 0:
            return False
        if self.held_parts & self.present & self.touched or near() > 0.02:
            self.hand_gap = 0
            return True
        self.hand_gap += 1
        return self.hand_gap <= hand_gap or held_conf >= update_conf

    def takes_held_pose(self, held_conf: float, update_conf: float, holding: bool,
                        margin: float) -> bool:
        """Whether the frame keeps the previous pose (confidence ``held_conf``) rather than
        the tracker's update (``update_conf``): where it explains the frame better by
        ``margin``, or while a hold lasts (``holding``, hold_lasts) ... unless the parts
        whose move started the hold have been found gone and the update explains the
        frame better. Kept on, the pose of before the move explained the frame ever worse
        (0.23 against the update's 0.75 as the hand went on from the lifted shell to the
        steering wheel), no colours were learned under it, and the wheel was found gone
        550 frames late. The hold itself goes on: one started afresh would hold the update
        of the first frame, not yet settled on what is left."""
        if held_conf > update_conf + margin:
            return True
        if not holding:
            return False
        moot = self.hold_run > 0 and not self.held_parts & self.present
        return not (moot and update_conf > held_conf)

    def judged_present(self, pid: str, after: int, before: int) -> int:
        """How many of ``pid``'s judged frames (its last ``history_frames``) strictly
        between video frames ``after`` and ``before`` found it there (P(O_k) at or above
        its removal level)."""
        return judged_there(self.history.get(pid, []), after, before)

    def carried(self, pid: str) -> bool:
        """Whether ``pid`` is one of the large parts whose move holds the pose now: what a
        hand carries hides the parts it passes, but the carried part is not hidden by
        itself, so a hand near it does not make its "gone" doubtful."""
        return self.hold_run > 0 and pid in self.held_parts

    def doubts_near(self, pid: str, lost: bool, object_gone: bool = False) -> bool:
        """Whether a hand near ``pid`` makes its "gone" doubtful (what a hand carries hides
        the parts it passes): not for the carried part itself, where the held pose explains
        the frame (not ``lost``): there its seat shows what it covered; nor where the
        carried part is most of the object and its seat clearly shows something else
        (``object_gone``: the base carried away, nothing left that could explain the frame,
        so a lost pose is what an empty table looks like)."""
        return not (self.carried(pid) and (not lost or object_gone))

    def level_known(self, pid: str, frames: int, grasp_frames: int) -> bool:
        """Whether ``pid``'s reference level is settled: its first ``frames`` values were
        collected while it surely was there, or a hand has been on it (a part leaves only in
        a hand: from the first touch on, the values that follow may show what was behind
        it) and it has at least ``grasp_frames`` values from before that."""
        ref = self.reference[pid]
        return len(ref) >= frames or (pid in self.grasped and len(ref) >= grasp_frames)

    def add_reference(self, pid: str, p_o: float, frames: int, min_reference: float) -> None:
        """One more value of ``pid``'s reference level while it is known to be there; a
        completed reference under ``min_reference`` means its colours cannot tell it from its
        surroundings (colourless: inferred from the graph like a small part) ... where its
        colour model learned from some of those frames (learned_for_reference). Where it
        learned from none (not one was confident), the reference says only that the model
        did not know the part as seen now, and starts again: a rear axle seen whole for the
        first time in unsure frames read -0.8 on the model of its end, was made colourless,
        never judged, and the chassis could not be seen leaving without it."""
        ref = self.reference[pid]
        if len(ref) >= frames:
            return
        ref.append(p_o)
        if len(ref) == frames and float(np.median(ref)) < min_reference:
            if pid in self.learned_for_reference:
                self.colourless.add(pid)
            else:
                ref.clear()

    def record_hand_visits(self, i: int, done: int, hands: np.ndarray,
                           boxes: Iterable[tuple[str, tuple[int, int, int, int] | None]],
                           touch_px: int, trace: Trace | None) -> None:
        """Frame ``i``'s hands over each part's image box (x0, y0, x1, y1; None: not in
        view): their cover adds to the overlap, and a hand on or near the box is a visit."""
        for pid, box in boxes:
            if box is None:
                continue
            x0, y0, x1, y1 = box
            cover = float(hands[y0:y1, x0:x1].mean())
            self.overlap[pid] += cover
            # a visit: a hand on or next to the box (the hand holding the screwdriver that
            # takes a taillight out is a tool's length away)
            m = max(touch_px, x1 - x0, y1 - y0)
            if cover > 0 or hands[max(0, y0 - m):y1 + m, max(0, x0 - m):x1 + m].any():
                tl = self.touches.setdefault(pid, [])
                tl.append(i)
                if len(tl) > 2000:  # bounded: the last ~minute of visits
                    del tl[:1000]
                if trace is not None:
                    trace(i, {"~touch": pid})
            self.overlap_t[pid] += cover * done
            if trace is not None and cover > 0:
                trace(i, {"~cover": f"{pid}={cover:.2f}"})

    def count_beaten(self, i: int, cands: Sequence[str], confidences: Sequence[float],
                     margin: float, covered: set[str] | frozenset[str] = frozenset()) -> None:
        """A model without part p that explains the outline clearly better than the whole
        assembly (``confidences[0]``), frame after frame, says p has gone (a wheel hub whose
        colours say little): the second kind of evidence, counted like Eq. 1's. A frame
        where p is mostly under a hand (``covered``) says nothing either way, as for Eq. 1:
        the hand cuts the part's outline out of the frame (a motor under a hand mask that
        took its orange for skin, beaten for 5 frames while the whole model fit poorly)."""
        for j, p in enumerate(cands, start=1):
            if p in covered:
                continue
            if confidences[j] >= confidences[0] + margin:
                self.beaten.setdefault(p, [i, 0])[1] += 1
            else:
                self.beaten.pop(p, None)

    def count_wins(self, i: int, winner: str | None, counts: bool,
                   colour_present: set[str]) -> None:
        """The model without ``winner`` gave this frame's pose (``counts``: with the part
        not under a hand; a hand over a part's outline can make the model without it fit
        better for a while). Frame after frame, that says the part has gone even where
        neither its colours (a bumper's seat showing a chassis nearly its colour) nor the
        outline alone pass their thresholds ... unless its own colours say, clearly, that it
        is there (a battery whose outline a slightly wrong pose explains better without it)."""
        for p in list(self.won):
            if p != winner:
                self.won.pop(p)
        if winner is not None and counts:
            self.won.setdefault(winner, [i, 0])[1] += 1
        for p in colour_present:
            self.won.pop(p, None)
            self.beaten.pop(p, None)

    def gone_by_outline(self, wins: int, frames_below: int) -> list[tuple[str, int]]:
        """(part, first frame) of the parts the outline evidence now says have gone; their
        counts start again."""
        gone = [(p, first) for p, (first, n) in self.won.items()
                if n >= wins and p in self.present]
        gone += [(p, first) for p, (first, n) in self.beaten.items()
                 if n >= frames_below and p in self.present]
        for p, _ in gone:
            self.beaten.pop(p, None)
            self.won.pop(p, None)
        return gone

    def forget_removed(self, pid: str, gone: set[str]) -> None:
        """``pid`` and the parts inferred with it have left: nothing of them is judged any
        more, and the hands' overlap starts again for the next removal's inferences."""
        self.present -= gone | {pid}
        self.undetectable -= gone
        self.colourless -= gone
        self.grasped -= gone | {pid}
        for p in gone | {pid}:
            self.detector.forget(p)
        self.overlap = {p: 0.0 for p in self.overlap}
        self.overlap_t = dict(self.overlap)
        self.suspects.discard(pid)

    def note_sight(self, pid: str, n_px: int, gap_frames: int) -> None:
        """``pid``'s footprint in this frame (``n_px``, hands included). Back in sight after
        at least ``gap_frames`` out of it (the camera went round the object), a part is seen
        from elsewhere, in another light (a headlight reads P(O_k) about 0 where it read
        0.9): its fall clock (evidence) starts again, its early level taken from the values
        seen now; a fall the earlier stretch showed is kept (fall_of_part), and a fall is
        never found across the gap (the last values before it, of a part turning away, and
        the first after it, in the new light, are not a part leaving)."""
        if n_px < 4:
            self.out_of_sight[pid] = self.out_of_sight.get(pid, 0) + 1
            return
        if self.out_of_sight.get(pid, 0) >= gap_frames and self.evidence.get(pid):
            fell = self.fall_of_part(pid)
            if fell is not None:
                # ... on the pixels of the stretch that showed it (not those after a gap)
                self.fell_in_view[pid] = EarlierFall(
                    fell, fell_clearly(self.evidence[pid], fell, self.clear_below),
                    self.fall_px(pid, fell))
            self.evidence[pid] = []
            self.evidence_px[pid] = []
        self.out_of_sight[pid] = 0

    def clear_fall_of_part(self, pid: str) -> int | None:
        """fall_of_part where the evidence after it read under ``clear_below``
        (fall_time.fell_clearly): a fall that still reads more like the part (a front
        bumper carried past a headlight) places nothing."""
        earlier = self.fell_in_view.get(pid)
        if earlier is not None:
            return earlier.frame if earlier.clear else None
        fell = self.fall_of_part(pid)
        if fell is None:
            return None
        return fell if fell_clearly(self.evidence.get(pid, []), fell, self.clear_below) \
            else None

    def fall_of_part(self, pid: str) -> int | None:
        """The first fall (fall_time.fall_frame) of ``pid``'s evidence since its clock last
        restarted: one an earlier stretch of sight showed, else the current stretch's."""
        if pid in self.fell_in_view:
            return self.fell_in_view[pid].frame
        return fall_frame(self.evidence.get(pid, []), touches=self.touches.get(pid, []))

    def add_evidence(self, pid: str, frame: int, p_o: float, px: int, early_frames: int
                     ) -> None:
        """One more value of ``pid``'s fall clock: P(O_k) measured on ``px`` visible pixels;
        its first ``early_frames`` values are its early level."""
        ev = self.evidence.setdefault(pid, [])
        ev_px = self.evidence_px.setdefault(pid, [])
        ev.append((frame, p_o))
        ev_px.append(px)
        if len(self.early[pid]) < early_frames:
            self.early[pid].append(p_o)
        if len(ev) > 4000:  # bounded: its early level and the last ~2 minutes
            del ev[50:1050]
            del ev_px[50:1050]

    def gone_by_own_fall(self, pid: str, min_px: float = 0.0) -> bool:
        """Whether ``pid``'s own evidence fell clearly next to a hand (clear_fall_of_part),
        measured on at least ``min_px`` visible pixels (fall_px), and Eq. 1 has not judged
        it there since: it has gone, only not been found gone yet (a steering column too
        small to judge when it left, its seat reading -0.8 on 60 pixels). A "fall" on a
        few pixels is noise: an axle under its wheels (5 pixels), a bumper seen edge-on
        behind the other (17), an axle hidden by the seat lifted over it (16 to 1)."""
        fell = self.clear_fall_of_part(pid)
        if fell is None or self.judged_present(pid, -1, fell) > 0:
            return False
        return self.fall_px(pid, fell) >= min_px

    def fall_px(self, pid: str, fell: int, before: int = 9, after: int = 60) -> float:
        """The visible pixels ``pid``'s fall at frame ``fell`` was seen on: those kept with
        a fall an earlier stretch of sight showed (fell_in_view), else the fewer of the
        medians of the pixels of the ``before`` values of its current clock just before
        ``fell`` (the part) and of the ``after`` values from it on (its seat; 0 where there
        are none). A fall is seen on both: after it, on as many values as it must hold for
        (fall_time.fall_frame), since the hand that takes a part covers it for the first
        few (a steering wheel's 6 to 30 of 100 pixels, then its empty seat on 90); before
        it, since a part whose model knows a few of its pixels "falls" where more of it
        comes into view (an axle's end on 15 pixels beside a hub, then 75 once the hub
        has gone: it reads unlike what its model knows)."""
        earlier = self.fell_in_view.get(pid)
        if earlier is not None:
            return earlier.px
        ev = self.evidence.get(pid, [])
        px = self.evidence_px.get(pid, [])
        if len(px) != len(ev):
            return 0.0
        at = next((j for j, (f, _) in enumerate(ev) if f <= fell), len(ev))
        seen, prior = px[at:at + after], px[max(0, at - before):at]
        if not seen:
            return 0.0
        got = float(np.median(seen))
        return min(got, float(np.median(prior))) if prior else got

    def learns_nothing(self, pid: str, p_o: float, frames: int, share: float,
                       min_px: float = 0.0) -> bool:
        """Whether ``pid``'s colour model must not learn from this frame, where it reads
        ``p_o``: it reads under ``share`` of its early level (its first ``frames`` values
        with pixels) and it has gone by its own fall (gone_by_own_fall, on ``min_px``).
        Its model would learn its seat and read "there" (+0.45 on the chassis), and it
        would be found hundreds of frames late, or never: while its reference is collected
        the gate of part_colours.may_learn is open, and a reference taken on the empty seat
        (-0.7) opens it to nearly anything. The fall is looked for only where the part
        reads unlike its early self (a cheap test first: most parts are where they were)."""
        early = self.early.get(pid, [])
        if len(early) < frames or p_o >= share * float(np.median(early)):
            return False
        return self.gone_by_own_fall(pid, min_px)

    def restart_levels(self, learned: np.ndarray, index: dict[str, int],
                       min_px: float = 0.0) -> None:
        """Every present part's colour model and reference level start again (after a large
        part has gone: the light on what is left changed, and what it hid was judged on the
        few pixels that showed through) ... but for the parts gone by their own fall
        (gone_by_own_fall, on ``min_px``), only not found gone yet (a steering column too
        small to judge when it left). Started again, a model learns what is in the seat
        now, and the part reads "there" until it is found hundreds of frames late (or
        never); kept, its fall places it."""
        for q in self.present:
            if self.gone_by_own_fall(q, min_px):
                continue
            self.fell_in_view.pop(q, None)
            learned[index[q]] = False
            self.reference[q] = []
            self.learned_for_reference.discard(q)
            self.early[q] = []
            self.evidence[q] = []
            self.evidence_px[q] = []
            self.colourless.discard(q)
            self.grasped.discard(q)

    def recovered(self, n_frames: int, step_groups: Sequence[Sequence[str]],
                  ids: Sequence[str], register_s: float, mates_frames: int = 90
                  ) -> RecoveredSequence:
        """The recovered sequence once every frame (or every part) has been passed;
        ``mates_frames``: see in_reading_order."""
        poses, confs = self.poses, self.confs
        # Frames before the first part arrived show no object: the camera pose is carried on
        # from the last tracked frame with confidence 0 (the poses cover every frame).
        for f in range(min(poses) - 1, -1, -1):
            poses[f], confs[f] = poses[f + 1].copy(), 0.0
        rest, order = self._leftover_steps(step_groups, ids)
        step_of = {p: i for i, g in enumerate(step_groups) for p in g}
        events, alone = place_by_fall(retime_late(in_reading_order(
            self.events, self.gone_since, step_of, mates_frames), self.late), self.fall_of)
        seq = assemble_steps(events, rest, n_frames, alone, order if order else None)
        never_judged = set(ids) - self.seen_big
        return RecoveredSequence(seq, poses, confs, _removal_frames(events),
                                 never_judged | self.colourless, self.registrations, register_s,
                                 self.hand_stats)

    def _leftover_steps(self, step_groups: Sequence[Sequence[str]], ids: Sequence[str]
                        ) -> tuple[list[list[str]], dict[str, int]]:
        """Whatever is still there at the first frame was placed before the video began (or
        was never seen leaving): the video says nothing of when, so the steps (the
        author's, else the planner's) place it among what was seen, one step per group.
        Returns those groups and each grouped part's step."""
        order = {p: i for i, g in enumerate(step_groups) for p in g}
        rest: list[list[str]] = []
        for p in sorted(self.present, key=lambda q: (order.get(q, len(order)), ids.index(q))):
            if rest and order.get(p, -1) == order.get(rest[-1][0], -2):
                rest[-1].append(p)
            else:
                rest.append([p])
        return rest, order


def looks_lost(conf: float, good: float, lost_confidence: float, lost_share: float) -> bool:
    """A pose whose confidence is under ``lost_confidence`` or under ``lost_share`` of the
    running confidence of well-tracked frames (``good``): it no longer explains the frame."""
    return conf < max(lost_confidence, lost_share * good)


def in_reading_order(events: Sequence[Event], gone_since: dict[str, int],
                     step_of: dict[str, int] | None = None, mates_frames: int = 0
                     ) -> list[Event]:
    """The removal events in the order the pass read their parts' going, not the order
    they were found: a part seen gone while hands still worked next to it is found only
    once they are clear, often after parts that left later (a seat lifted off before the
    wheels beside it were taken off). Each is placed by the first frame of the run of
    frames it looked gone in (``gone_since``; else its own frame), frames decreasing; not
    by its onset, which also walks back over frames it was still judged there in (a thin
    column whose P(O_k) drifts just over its level for a hundred frames). The order is
    safe: a part is judged only while nothing blocks it, so that run never starts before
    what blocked it had gone. Ties keep the order found.

    Step-mates (one of the author's steps, ``step_of``: a hub and its tyre) read within
    ``mates_frames`` of the first of them stay together, at that first one's place: they
    leave one after the other, and a part found late whose run began between theirs (a
    hub judged gone 300 frames after it went) would split the step in two."""
    def frame(ev: Event) -> int:
        return gone_since.get(ev[0], ev[1])
    blocks: list[tuple[int, int | None, list[Event]]] = []  # (first frame, step, events)
    for ev in sorted(events, key=lambda e: -frame(e)):
        step = (step_of or {}).get(ev[0])
        mate = next((b for b in blocks if step is not None and b[1] == step
                     and b[0] - frame(ev) <= mates_frames), None)
        if mate is None:
            blocks.append((frame(ev), step, [ev]))
        else:
            mate[2].append(ev)
    return [ev for _, _, block in blocks for ev in block]


def _removal_frames(events: Sequence[Event]) -> dict[str, int]:
    """Each removed part's removal frame (+1: the first frame it is gone, forwards), the
    inferred ones at the removal that inferred them."""
    out = {p: f + 1 for p, f, _ in events}
    for _, f, inferred in events:
        for group in inferred:
            for q in group:
                out.setdefault(q, f + 1)
    return out


@dataclass
class FrameState:
    """One frame of the pass: what its steps read and find, handed from step to step."""

    i: int  # the frame, in the video
    done: int  # frames passed before it: the pass's clock
    img: np.ndarray  # BGR, working size
    hands: np.ndarray  # hands and tools (bool), excluded from everything
    full: RigidModel  # the model of the parts present when the frame began
    free: set[str]  # the parts that could leave now (PassState.free_parts)
    cands: list[str] = field(default_factory=list)  # one tracking hypothesis each
    hyp_confs: list[float] = field(default_factory=list)  # the full model's, then cands'
    prev: np.ndarray = field(default_factory=_no_pixels)  # the previous frame's pose
    conf: float = 0.0  # the tracker's confidence in the frame's pose
    winner: str | None = None  # the part whose hypothesis gave the pose
    # the pose explains the frame too poorly to tell where the parts are (a held pose the
    # camera has moved away from, a lost track): pass_state.looks_lost
    lost: bool = False
    # the outline says they are there: without them the model fits clearly worse
    outline_present: set[str] = field(default_factory=set)
    # the part evidence, at the stats resolution
    part_index: np.ndarray = field(default_factory=_no_pixels)
    small_hands: np.ndarray = field(default_factory=_no_pixels)
    bins: np.ndarray = field(default_factory=_no_pixels)
    stats: dict[int, PartStats] = field(default_factory=dict)
    total_px: int = 0
    observations: dict[str, PartObservation] = field(default_factory=dict)
    why: dict[str, str] = field(default_factory=dict)  # for the trace
    touched_now: set[str] = field(default_factory=set)  # judged, hand pixels on them
    below_uncounted: set[str] = field(default_factory=set)  # look gone, hands near/outline
    colour_present: set[str] = field(default_factory=set)  # its colours say it is there
