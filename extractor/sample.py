"""Rebuild the bundled sample: ``python -m extractor.sample [-o packages/toy-car.smtut]``.

Synthesises a video of assets/toy_car/toy_car.glb (fixed seed, easy, the author's stated
assembly order, a camera that turns to show each step) into a temporary folder, extracts it
into a package, validates the package and, only when the recovered sequence equals the
synthetic truth (or with ``--force``), puts it at the output path: the bundled sample is the
extractor's own output, never a half-right one.
Exit 0 when the package was written, 1 when the sequence was wrong (nothing replaced), 2 on
bad input.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAR = ROOT / "assets" / "toy_car" / "toy_car.glb"
OUT = ROOT / "packages" / "toy-car.smtut"
SEED = 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m extractor.sample", description=__doc__)
    ap.add_argument("-o", "--output", type=Path, default=OUT)
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--force", action="store_true",
                    help="write the package even when the sequence differs from the truth")
    ap.add_argument("--keep", type=Path, help="keep the synthetic video in this folder")
    args = ap.parse_args(argv)

    from extractor.pipeline.run import ExtractOptions, extract
    from extractor.synth.generate import SynthSettings, generate
    from player.package.validate import validate_package

    work = args.keep or Path(tempfile.mkdtemp(prefix="stepmirror-sample-"))
    try:
        video_dir = work / "video"
        if not (video_dir / "truth.json").is_file():
            print(f"synthesising {CAR.name} (seed {args.seed}) into {video_dir}", file=sys.stderr)
            # filmed in the author's order (assets/toy_car/parts.json): the package's steps
            # are the author's steps, and so are the truth's it is checked against; the
            # camera turns to show each step, as an author filming a tutorial does (from
            # one framing the front bumper is never in view)
            generate(CAR, video_dir, SynthSettings(seed=args.seed, difficulty="easy",
                                                   plan="stated", camera="follow"))
        tmp_out = work / "toy-car.smtut"
        report = extract(video_dir / "video.mp4", CAR, tmp_out,
                         ExtractOptions(intrinsics=video_dir / "intrinsics.json",
                                        title="Toy car"),
                         work / "sequence.json")
        print(report.summary(), file=sys.stderr)
        validate_package(tmp_out)
        seq = report.sequence
        assert seq is not None
        truth = json.loads((video_dir / "truth.json").read_text())
        got = [sorted(s.parts) for s in seq.steps]
        want = [sorted(s["parts"]) for s in truth["steps"]]
        if got != want and not args.force:
            print(f"recovered sequence differs from the truth: {args.output} left as it was",
                  file=sys.stderr)
            print(f"  got  {got}\n  want {want}", file=sys.stderr)
            return 1
        args.output.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(tmp_out, args.output)
        print(f"wrote {args.output} ({len(seq.steps)} steps)", file=sys.stderr)
        return 0
    except (OSError, ValueError) as exc:
        print(f"python -m extractor.sample: {exc}", file=sys.stderr)
        return 2
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
