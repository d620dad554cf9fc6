"""Compare a recovered sequence with a synthetic video's truth (tests and benchmarks/).

All frame numbers are forward video frames; poses are world-to-camera (world = model frame).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from extractor.pipeline.sequence import RecoveredSequence
from extractor.vision.registration import rotation_error_deg


@dataclass(frozen=True)
class Truth:
    steps: list[list[str]]  # assembly order
    removal_frame: dict[str, int]
    poses: np.ndarray  # (T, 4, 4)
    n_frames: int
    fps: float
    width: int
    height: int

    @classmethod
    def load(cls, directory: Path) -> Truth:
        t = json.loads((directory / "truth.json").read_text())
        return cls([list(s["parts"]) for s in t["steps"]],
                   {r["part"]: int(r["removal_frame"]) for r in t["removals"]},
                   np.asarray(t["poses"], np.float64), int(t["n_frames"]), float(t["fps"]),
                   int(t["width"]), int(t["height"]))


@dataclass(frozen=True)
class Scores:
    exact: bool  # every step with exactly the truth's parts, in the truth's order
    step_accuracy: float  # share of truth steps whose parts sit at the same position
    kendall_tau: float  # over parts, of their step positions
    median_removal_error_frames: float
    median_rotation_error_deg: float
    median_translation_error_share: float  # of the object's diagonal
    p90_rotation_error_deg: float


def _positions(steps: list[list[str]]) -> dict[str, int]:
    return {p: i for i, s in enumerate(steps) for p in s}


def kendall_tau(a: dict[str, int], b: dict[str, int]) -> float:
    """Kendall's tau-b between two rankings (ties allowed) over their common keys."""
    keys = sorted(set(a) & set(b))
    conc = disc = ta = tb = 0
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            da = a[keys[i]] - a[keys[j]]
            db = b[keys[i]] - b[keys[j]]
            if da == 0 and db == 0:
                continue
            if da == 0:
                ta += 1
            elif db == 0:
                tb += 1
            elif (da > 0) == (db > 0):
                conc += 1
            else:
                disc += 1
    denom = math.sqrt((conc + disc + ta) * (conc + disc + tb))
    return (conc - disc) / denom if denom else 1.0


def translation_error(A: np.ndarray, B: np.ndarray, centre: np.ndarray) -> float:
    """Distance between the object centre's camera positions under the two poses."""
    pa = A[:3, :3] @ centre + A[:3, 3]
    pb = B[:3, :3] @ centre + B[:3, 3]
    return float(np.linalg.norm(pa - pb))


def score(seq: RecoveredSequence, truth: Truth, centre: np.ndarray, diagonal: float) -> Scores:
    got = [sorted(s.parts) for s in seq.steps]
    want = [sorted(s) for s in truth.steps]
    exact = got == want
    right = sum(1 for i, s in enumerate(want) if i < len(got) and got[i] == s)
    tau = kendall_tau(_positions(got), _positions(want))
    errs = [abs(seq.removal_frames[p] - f) for p, f in truth.removal_frame.items()
            if p in seq.removal_frames]
    # poses only where the object stands in place: before the first part arrives nothing is
    # there (the pass carries its last pose into those frames with confidence 0)
    start = min(truth.removal_frame.values(), default=0)
    rot, tr = [], []
    for f, T in seq.poses.items():
        if start <= f < len(truth.poses):
            rot.append(rotation_error_deg(T, truth.poses[f]))
            tr.append(translation_error(T, truth.poses[f], centre) / diagonal)
    return Scores(exact, right / max(len(want), 1), tau,
                  float(np.median(errs)) if errs else float("nan"),
                  float(np.median(rot)) if rot else float("nan"),
                  float(np.median(tr)) if tr else float("nan"),
                  float(np.percentile(rot, 90)) if rot else float("nan"))
