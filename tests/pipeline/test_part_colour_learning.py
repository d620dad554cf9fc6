"""A part's colour model learns only while the part is surely there (part_colours.may_learn).

Constructed frames with known truth: a black part on a dark grey chassis leaves, and its
footprint shows the chassis' dark grey. A model that keeps learning from its footprint is
taught the grey and says the part is still there; the gated model says it has gone.
"""

from __future__ import annotations

import numpy as np
import pytest

from extractor.pipeline.part_colours import PartColourModels, colour_bins, may_learn

H, W = 48, 64
PART, CHASSIS = 0, 1


def _frame(rng: np.random.Generator, part_grey: int) -> np.ndarray:
    """BGR: a table (light), the chassis (dark grey 70) and the part's square (part_grey)."""
    img = np.full((H, W, 3), 200.0)
    img[8:40, 8:56] = 70.0
    img[16:32, 24:40] = part_grey
    img += rng.normal(0.0, 3.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _index() -> np.ndarray:
    """What the tracked model renders: the part in its seat in every frame."""
    idx = np.full((H, W), -1, np.int32)
    idx[8:40, 8:56] = CHASSIS
    idx[16:32, 24:40] = PART
    return idx


def _p_o(models: PartColourModels, bins: np.ndarray, idx: np.ndarray) -> float:
    on = idx == PART
    return float(models.pf_minus_pb(PART, bins[on]).mean())


def _watch(share: float, seed: int = 0) -> tuple[list[float], list[float]]:
    """P(O_k) of the part over 20 frames with it (black, 25) and 40 after it left (the
    footprint shows dark grey 55, a shade off the chassis), learning through may_learn."""
    rng = np.random.default_rng(seed)
    models = PartColourModels(2, bits=4)
    idx = _index()
    region = np.ones((H, W), bool)
    reference: list[float] = []
    before, after = [], []
    for f in range(60):
        bins = colour_bins(_frame(rng, 25 if f < 20 else 55), models.bits)
        p_o = _p_o(models, bins, idx) if models.learned[PART] else 1.0
        (before if f < 20 else after).append(p_o)
        if len(reference) < 8:
            reference.append(p_o)
        learn = [CHASSIS] + ([PART] if may_learn(p_o, reference, t_track=0.7, share=share,
                                                 frames=8) else [])
        models.update(bins, idx, region, np.array(learn))
    return before, after


def test_gated_model_sees_the_part_leave() -> None:
    before, after = _watch(share=0.8)
    assert min(before) > 0.7
    assert max(after[5:]) < 0.15  # below t_removed, frame after frame


def test_ungated_model_learns_what_was_behind_the_part() -> None:
    # the behaviour the gate prevents: with learning every frame, P(O_k) climbs back
    _, after = _watch(share=0.0)
    assert np.median(after[10:]) > 0.5


@pytest.mark.parametrize("p_o, expect", [(0.9, True), (0.6, True), (0.5, False)])
def test_gate_is_relative_to_a_low_reference(p_o: float, expect: bool) -> None:
    # reference 0.7: gate min(0.7, 0.8 * 0.7 = 0.56)
    assert may_learn(p_o, [0.7] * 8, t_track=0.7, share=0.8, frames=8) is expect


def test_gate_is_open_while_the_reference_is_collected() -> None:
    assert may_learn(-1.0, [0.9] * 7, t_track=0.7, share=0.8, frames=8)
    assert not may_learn(-1.0, [0.9] * 8, t_track=0.7, share=0.8, frames=8)
    assert may_learn(-1.0, [0.9] * 8, t_track=0.7, share=0.0, frames=8)


def test_a_model_unlearned_by_a_restart_stays_trained() -> None:
    m = PartColourModels(2, bits=2)
    assert not m.trained.any()
    bins = np.zeros((10, 10), np.int64)
    bins[:, 5:] = 5
    part_index = np.full((10, 10), -1)
    part_index[:, :5] = 0  # 50 pixels of part 0, none of part 1
    m.update(bins, part_index, np.ones((10, 10), bool), np.array([0, 1]))
    assert m.learned[0] and m.trained[0] and not m.trained[1]
    m.learned[0] = False  # PassState.restart_levels: learned afresh next time
    assert m.trained[0]
