"""Two parts found gone in one frame: the first to begin (the largest of those) goes, the
other's count starts again.

Its frames below were measured at poses fitted to a model that still held the part just
removed: a front bumper carried off drags the pose, and the thin grille's footprint slides
off the grille for the same five frames. On the corrected model the grille reads there again;
a part really gone is found again five frames later, at the onset its history shows.
"""

from __future__ import annotations

import numpy as np

from extractor.pipeline.pass_state import FrameState
from extractor.vision.removal import PartObservation, Verdict
from tests.pipeline.stand_in_pass import stand_in_pass


def _run(frames: list[dict[str, tuple[Verdict, int]]],
         history: dict[str, list[tuple[int, float, float]]] | None = None
         ) -> list[tuple[str, int, int]]:
    """Frames 100, 99, ...: each part's verdict and footprint; (part, at, frame removed).
    ``history``: the judged frames before (frame, P(O_k), level), counted or not."""
    bp = stand_in_pass(["bumper", "grille", "chassis"], 0.9)
    bp.st.history.update(history or {})
    removed: list[tuple[str, int, int]] = []

    def remove(f: FrameState, pid: str, at: int) -> None:
        removed.append((pid, at, f.i))
        bp.st.present.discard(pid)
        bp.st.detector.forget(pid)

    bp._remove = remove  # type: ignore[method-assign]
    for k, verdicts in enumerate(frames):
        f = FrameState(100 - k, k, np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2), bool),
                       None, {"bumper", "grille"})  # type: ignore[arg-type]
        f.observations = {p: PartObservation(v, -0.5 if v is Verdict.BELOW else 0.9, px, 0.0)
                          for p, (v, px) in verdicts.items() if p in bp.st.present}
        bp.apply_removals(f)
    return removed


def test_the_larger_goes_and_the_other_is_counted_again() -> None:
    both = {"bumper": (Verdict.BELOW, 900), "grille": (Verdict.BELOW, 200)}
    grille_back = {"grille": (Verdict.PRESENT, 200)}
    assert _run([both] * 5 + [grille_back] * 10) == [("bumper", 100, 96)]


def test_a_part_really_gone_is_found_again_five_frames_later() -> None:
    both = {"bumper": (Verdict.BELOW, 900), "grille": (Verdict.BELOW, 200)}
    grille_gone = {"grille": (Verdict.BELOW, 200)}
    assert _run([both] * 5 + [grille_gone] * 5) == [("bumper", 100, 96), ("grille", 95, 91)]


def test_the_one_that_began_first_goes_first_whatever_its_size() -> None:
    # the grille below from frame 100 (not judged at 99), the bumper from 99: both reach
    # five frames at 95; the grille's began first
    frames = [{"grille": (Verdict.BELOW, 200)}, {"bumper": (Verdict.BELOW, 900)}]
    frames += [{"bumper": (Verdict.BELOW, 900), "grille": (Verdict.BELOW, 200)}] * 4
    assert _run(frames) == [("grille", 100, 95)]


def test_began_is_since_it_looked_gone_uncounted_frames_included() -> None:
    # car seed 17: the front bumper read gone with a hand near it (uncounted, in its
    # history) from 104 on; the grille, whose pose its missing outline dragged off, began
    # to count at 100 and the bumper at 99: both reach five frames at 95, the bumper began
    # first
    frames = [{"grille": (Verdict.BELOW, 200)}, {"bumper": (Verdict.BELOW, 900)}]
    frames += [{"bumper": (Verdict.BELOW, 900), "grille": (Verdict.BELOW, 200)}] * 4
    near = {"bumper": [(f, -0.5, 0.15) for f in range(104, 99, -1)]}
    grille_back = {"grille": (Verdict.PRESENT, 200)}
    assert _run(frames + [grille_back] * 10, near) == [("bumper", 99, 95)]
    # a frame it was judged there since ends that run: then the grille began first
    there = {"bumper": [*near["bumper"][:-1], (100, 0.8, 0.15)]}
    assert _run(frames, there) == [("grille", 100, 95)]
