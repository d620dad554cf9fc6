"""FrameStore on a real video: the decode and a backward read against an older revision.

    .venv/bin/python benchmarks/framestore.py VIDEO [--baseline-rev REV] [--reps 3]
                                              [--work-ms 20] [--frames 600]

Both stores are built from the same file in this process, interleaved (medians of --reps):
the one of extractor/vision/video.py at ``--baseline-rev`` (loaded from git) and the current
one. Printed per revision: the decode (construction) in seconds, and a backward read of the
last ``--frames`` frames in which the reader does ``--work-ms`` of its own work per frame
(numpy arithmetic that holds the GIL part of the time, like the pipeline's pass), as
milliseconds per frame above that work, with ratios current / baseline, and whether every
frame read is the same bytes in both.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.track import baseline_module  # noqa: E402
from extractor.vision import video as current  # noqa: E402


def _work(ms: float, scratch: np.ndarray) -> None:
    end = time.perf_counter() + ms / 1e3
    while time.perf_counter() < end:
        np.sqrt(scratch, out=scratch)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("--baseline-rev", default="b9c6e5e")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--work-ms", type=float, default=20.0)
    ap.add_argument("--frames", type=int, default=600)
    args = ap.parse_args()
    mods = {"baseline": baseline_module(args.baseline_rev, "extractor/vision/video.py"),
            "current": current}
    build: dict[str, list[float]] = {k: [] for k in mods}
    read: dict[str, list[float]] = {k: [] for k in mods}
    same = True
    scratch = np.random.default_rng(0).random(20000) + 1.0
    for _ in range(args.reps):
        frames: dict[str, list[bytes]] = {}
        for name, mod in mods.items():
            t0 = time.perf_counter()
            store = mod.FrameStore(args.video)
            build[name].append(time.perf_counter() - t0)
            try:
                n = len(store)
                idx = range(n - 1, max(-1, n - 1 - args.frames), -1)
                got = []
                t0 = time.perf_counter()
                for i in idx:
                    got.append(store[i].tobytes())
                    _work(args.work_ms, scratch)
                wall = time.perf_counter() - t0
                read[name].append(1e3 * wall / len(idx) - args.work_ms)
                frames[name] = got
            finally:
                store.close()
        same &= frames["baseline"] == frames["current"]
    b = {k: statistics.median(v) for k, v in build.items()}
    r = {k: statistics.median(v) for k, v in read.items()}
    print(f"decode: baseline {b['baseline']:.2f} s, current {b['current']:.2f} s, "
          f"ratio {b['current'] / b['baseline']:.3f}")
    print(f"backward read beyond {args.work_ms:g} ms of work per frame: baseline "
          f"{r['baseline']:.2f} ms, current {r['current']:.2f} ms, ratio "
          f"{r['current'] / max(r['baseline'], 1e-9):.3f}")
    print(f"frames identical: {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
