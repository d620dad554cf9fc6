"""The recovered sequence: its records, removal events turned into assembly steps, and
neighbouring steps joined by the author's (or the planner's) steps."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from extractor.output.labels import Circle


@dataclass(frozen=True)
class RecoveredStep:
    parts: tuple[str, ...]  # every part of the step
    inferred: tuple[str, ...]  # those inferred from the graph rather than seen leaving
    frames: tuple[int, int]  # [first, last] source frames (forward) of the step's action


@dataclass
class RecoveredSequence:
    steps: list[RecoveredStep]  # assembly order
    poses: dict[int, np.ndarray]  # frame -> T_cam_model (world-to-camera), OpenCV axes
    confidences: dict[int, float]
    removal_frames: dict[str, int]  # part -> frame (forward) at which it is in place
    undetectable: set[str]
    registrations: int = 1
    register_s: float = 0.0  # time in (re-)registration and hand-model fits, of the pass
    # per tracked frame: hand-and-tool pixel count and enclosing circle (labels.mask_stats),
    # so the labels do not segment the hands of every frame again
    hand_stats: dict[int, tuple[int, Circle | None]] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        return {
            "steps": [{"parts": list(s.parts), "inferred": list(s.inferred),
                       "frames": list(s.frames)} for s in self.steps],
            "poses": [{"frame": f, "T_cam_model": self.poses[f].tolist(),
                       "confidence": round(self.confidences.get(f, 0.0), 4)}
                      for f in sorted(self.poses)],
            "undetectable": sorted(self.undetectable),
        }


class TrackingLostError(RuntimeError):
    """Tracking could not be recovered; the partial sequence is attached."""

    def __init__(self, message: str, partial: RecoveredSequence) -> None:
        super().__init__(message)
        self.partial = partial


def removal_onset(history: list[tuple[int, float, float]], at: int, reference: float) -> int:
    """The frame a detected part began to leave: walking back (towards the frames read
    before) from the first frame below its removal level ``at`` over the frames whose P(O_k)
    was already halfway down from the part's reference level. A part lifted slowly (eased
    off its seat) is below the level only once it has mostly left; its evidence started
    falling earlier, and that is when the video shows the part leave."""
    onset = at
    seen_at = False
    for frame, p_o, level in reversed(history):  # newest (= smallest frame) first
        if frame == at:
            seen_at = True
            continue
        if not seen_at or frame < at:
            continue
        if p_o >= 0.5 * (reference + level):
            break
        onset = frame
    return onset


def below_since(history: list[tuple[int, float, float]], at: int) -> int:
    """The first frame (in reading order) of the uninterrupted run of judged frames below
    the removal level that ends at ``at`` (the first frame of the removal's count), the
    frames that could not be counted (a hand near, a lost pose) included: since then the
    part has looked gone. Unlike removal_onset it does not walk back over frames judged
    there (P(O_k) at or over its level, halfway down or not)."""
    since = at
    for frame, p_o, level in reversed(history):  # newest (= smallest frame) first
        if frame <= at:
            continue
        if p_o >= level:
            break
        since = frame
    return since


def assemble_steps(events: list[tuple[str, int, list[list[str]]]], rest: list[list[str]],
                   n_frames: int, alone: set[str] | frozenset[str] = frozenset(),
                   order: dict[str, int] | None = None) -> list[RecoveredStep]:
    """Removal events (backward order) -> assembly steps (forward order) with frame ranges.

    A detected removal at frame f (the last frame without the part) is, forwards, the step
    that puts the part in place at f + 1; its action spans from just after the previous
    assembly step was complete up to that frame. Inferred steps come right after it (they
    were removed just before it in the disassembly), sharing its window's end.

    ``rest``: groups never seen leaving (still there at the first frame). Without ``order``
    they come first (placed before the video began). With it (each part's position in the
    author's or the planner's steps), each group goes where those steps put it among what was
    seen: before the first seen step that comes after it there (a steering wheel whose
    colours never changed when it went goes after the seats, not before the chassis), with
    that step's frames; a group with nothing after it goes last."""
    out: list[RecoveredStep] = []
    prev_end = 0
    for pid, f, inferred in reversed(events):
        end = min(f + 1, n_frames - 1)
        # ``alone``: an inferred part placed by its own evidence's fall (fall_time.py)
        out.append(RecoveredStep((pid,), (pid,) if pid in alone else (), (prev_end, end)))
        for group in reversed(inferred):  # disassembly order -> assembly order
            out.append(RecoveredStep(tuple(group), tuple(group), (prev_end, end)))
        prev_end = end
    if order is None:
        return [RecoveredStep(tuple(g), (), (0, 0)) for g in rest] + out
    unknown = len(order)
    for group in rest:
        k = min(order.get(p, unknown) for p in group)
        at = next((j for j, st in enumerate(out)
                   if min(order.get(p, unknown) for p in st.parts) > k), len(out))
        frames = out[at].frames if at < len(out) else (prev_end, n_frames - 1)
        out.insert(at, RecoveredStep(tuple(group), (), (0, 0) if at == 0 else frames))
    return out


def merge_by_plan(steps: list[RecoveredStep], plan_steps: list[tuple[str, ...]]
                  ) -> list[RecoveredStep]:
    """Join neighbouring recovered steps whose parts all belong to one step of the planner.

    The video shows every part leave on its own (a wheel's tyre, then its hub; a shell, then
    each of its screws), while a tutorial step is what the planner groups: a part with its
    fasteners, a symmetric pair. The video decides the order; the plan decides which
    neighbours form one step. Steps are never reordered, only joined."""
    group_of = {p: i for i, st in enumerate(plan_steps) for p in st}
    out: list[RecoveredStep] = []
    for st in steps:
        groups = {group_of.get(p, -1 - hash(p) % 1000003) for p in st.parts}
        if out and len(groups) == 1:
            prev = out[-1]
            pg = {group_of.get(p, -1 - hash(p) % 1000003) for p in prev.parts}
            if pg == groups:
                out[-1] = RecoveredStep(prev.parts + st.parts, prev.inferred + st.inferred,
                                        (min(prev.frames[0], st.frames[0]),
                                         max(prev.frames[1], st.frames[1])))
                continue
        out.append(st)
    return out
