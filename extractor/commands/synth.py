"""``stepmirror synth MODEL -o DIR``: a synthetic assembly video with ground truth.

The video plays an ASSEMBLY forwards (a hand brings each part in), made by simulating the
disassembly and writing its frames in reverse; see ``extractor.synth.generate``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from extractor.synth.script import CAMERAS, DIFFICULTIES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Render a synthetic video of a hand assembling MODEL on a table (a simulated "
        "disassembly played backwards) with ground truth: DIR/video.mp4, DIR/intrinsics.json, "
        "DIR/truth.json (removal order, removal frames, camera pose per frame) and "
        "DIR/truth_frames.npz (hand and object masks, part visibility). Frame numbers are "
        "video frames as the video plays forwards.")
    parser.add_argument("model", type=Path, help="multi-part model (GLB, one node per part)")
    parser.add_argument("-o", "--out", type=Path, required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--difficulty", choices=sorted(DIFFICULTIES), default="medium",
                        help="easy: no shake or blur; medium; hard: a camera cut, a strong "
                             "lighting change, more noise (default medium)")
    parser.add_argument("--width", type=int, default=640, help="pixels (default 640)")
    parser.add_argument("--height", type=int, default=360, help="pixels (default 360)")
    parser.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    parser.add_argument("--plan", choices=("auto", "geometry", "stated"), default="auto",
                        help="removal order and directions: the geometry planner (geometry), "
                             "the assembly order stated in parts.json beside the model "
                             "(stated), or the planner with the stated order as fallback "
                             "(auto, the default)")
    parser.add_argument("--camera", choices=CAMERAS, default="drift",
                        help="drift: one framing with a hand-held camera's slow drift; "
                             "follow: the camera turns between steps to show each part's seat "
                             "and the hand reaches in from that side, as an author filming a "
                             "tutorial would (default drift)")
    parser.add_argument("--last-steps", type=int, default=0, metavar="N",
                        help="film only the plan's last N assembly steps (the rest of the "
                             "object stays assembled): a short video of a large model "
                             "(default 0: all steps)")


def run(args: argparse.Namespace) -> int:
    from extractor.synth.generate import SynthSettings, generate, stderr_progress
    from extractor.synth.model import SynthInputError

    settings = SynthSettings(seed=args.seed, difficulty=args.difficulty, width=args.width,
                             height=args.height, fps=args.fps, plan=args.plan,
                             camera=args.camera, last_steps=args.last_steps)
    try:
        result = generate(args.model, args.out, settings, progress=stderr_progress("synth"))
    except SynthInputError as exc:
        print(f"stepmirror synth: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"stepmirror synth: cannot write {args.out}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    print(f"wrote {result.n_frames} frames ({result.n_frames / settings.fps:.1f} s) of "
          f"{len(result.removal_order)} part removals to {result.out_dir} in "
          f"{result.seconds:.1f} s", file=sys.stderr)
    return 0
