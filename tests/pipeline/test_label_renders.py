"""The labels' part masks drawn with only the parts that can hide the step's parts
(run._PoseRenderer.covering) equal those drawn with every placed part."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from extractor.geometry.model import load_model
from extractor.pipeline.run import _PoseRenderer
from extractor.vision.camera import Intrinsics
from extractor.vision.silhouette import look_at

CAR = Path(__file__).resolve().parents[2] / "assets" / "toy_car" / "toy_car.glb"


def test_covering_parts_give_the_step_parts_pixels_of_the_full_render(gl) -> None:  # type: ignore[no-untyped-def]
    model = load_model(CAR)
    k = Intrinsics(520.0, 520.0, 322.0, 177.5, 640, 360)
    r = _PoseRenderer(gl, model, k)
    rng = np.random.default_rng(3)
    centre = np.asarray(model.bounds_m, np.float64).mean(0)
    diag = model.diagonal_m
    ids = list(model.ids)
    try:
        fewer = 0
        for i in range(36):
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            # around the car, some close enough to cut it with the frame or put it behind
            dist = diag * (rng.uniform(0.9, 2.5) if i % 6 else rng.uniform(0.05, 0.5))
            eye = centre + dist * d
            T = look_at(eye, centre + rng.normal(0, 0.2 * diag, 3), np.array([0.0, 0.0, 1.0]))
            shown = {p for p in ids if rng.random() < 0.8}
            target = set(rng.choice(sorted(shown), size=int(rng.integers(1, 4)),
                                    replace=False)) if shown else set()
            shown |= target
            cover = r.covering(T, shown, target)
            assert target <= cover <= shown
            want = np.isin(r.index(T, shown), [model.index(p) for p in target])
            got = np.isin(r.index(T, cover), [model.index(p) for p in target])
            assert np.array_equal(got, want), i
            fewer += int(len(cover) < len(shown))
        assert fewer >= 12  # most views draw fewer parts
    finally:
        r.release()
