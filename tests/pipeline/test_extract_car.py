"""The toy car (assets/): its last three assembly steps, filmed as the sample is (follow
camera, the author's order), extracted exactly, small fasteners included.

The whole car takes minutes to film and extract; its last three steps (the spoiler with its
two screws, the front and the rear bumper with one screw each: 7 parts, 481 frames at 30
fps) take about a minute, and hold the cases that make the car hard: screws too small to
judge, inferred from the parts they hold; a bumper whose seat shows a chassis of nearly
its colour; 27 parts that never move and must not be taken for gone. Seed 4 is this test's
(the sample is seed 1; benchmarks/extract.py reports the whole car at several seeds).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from extractor.pipeline.run import ExtractOptions, extract
from extractor.synth.generate import SynthSettings, generate

pytestmark = pytest.mark.slow

CAR = Path(__file__).resolve().parents[2] / "assets" / "toy_car" / "toy_car.glb"


@pytest.fixture(scope="module")
def car_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict, list[list[str]]]:
    if not CAR.exists():
        pytest.skip("assets/toy_car/toy_car.glb not built")
    root = tmp_path_factory.mktemp("car")
    video = root / "v"
    generate(CAR, video, SynthSettings(seed=4, difficulty="easy", plan="stated",
                                       camera="follow", last_steps=3))
    seq_json = root / "seq.json"
    extract(video / "video.mp4", CAR, root / "car.smtut",
            ExtractOptions(intrinsics=video / "intrinsics.json", quiet=True, texture_views=6),
            seq_json)
    author = [s["parts"] for s in json.loads((CAR.parent / "parts.json").read_text())["steps"]]
    return (json.loads((video / "truth.json").read_text()), json.loads(seq_json.read_text()),
            author)


def test_the_filmed_steps_come_out_exactly_with_their_inferred_screws(car_run) -> None:
    truth, seq, _ = car_run
    want = [sorted(s["parts"]) for s in truth["steps"]]
    got = [sorted(s["parts"]) for s in seq["steps"][-len(want):]]
    assert got == want
    inferred = {p for s in seq["steps"][-len(want):] for p in s["inferred"]}
    assert {"spoiler_screw_1", "spoiler_screw_2", "bumper_screw_1", "bumper_screw_2"} <= inferred
    # each filmed step's frames overlap the truth's action
    for g, w in zip(seq["steps"][-len(want):], truth["steps"], strict=True):
        assert g["frames"][0] <= w["frames"][1] and w["frames"][0] <= g["frames"][1]


def test_parts_that_never_move_stay_in_the_authors_steps_before_them(car_run) -> None:
    truth, seq, author = car_run
    n = len(truth["steps"])
    still = [sorted(s["parts"]) for s in seq["steps"][:-n]]
    assert still == [sorted(s) for s in author[:-n]]
