"""The outline's evidence that a part has gone (pass_state.count_beaten): the assembly without
the part beats the whole one by hypothesis_evidence, frame after frame -- counted only in
frames where the part is not under a hand, as its colours are."""

from __future__ import annotations

from extractor.pipeline.pass_state import count_beaten
from extractor.pipeline.sequence import SequenceSettings

S = SequenceSettings()
SHARE = S.removal.max_hand_share


def test_frames_under_a_hand_do_not_count_for_the_outline() -> None:
    # the hand carrying the bumper away covers the grille: the model without the grille
    # fits the hand's outline better five frames in a row (seed 3, 2105-2100); not a removal
    beaten: dict[str, list[int]] = {}
    for f in range(2105, 2099, -1):
        count_beaten(beaten, ["grille", "front_bumper"], {"grille"}, f,
                     {"grille": 1.0, "front_bumper": 0.9}, SHARE)
    assert "grille" not in beaten
    # ... and a run started in the open is neither ended nor lengthened under the hand
    count_beaten(beaten, ["grille"], {"grille"}, 2099, {"grille": 0.0}, SHARE)
    count_beaten(beaten, ["grille"], set(), 2098, {"grille": 0.8}, SHARE)
    assert beaten["grille"] == [2099, 1]


def test_frames_in_the_open_count_and_a_miss_ends_the_run() -> None:
    beaten: dict[str, list[int]] = {}
    for f in (50, 49, 48):
        count_beaten(beaten, ["hub_fl"], {"hub_fl"}, f, {"hub_fl": 0.1}, SHARE)
    assert beaten["hub_fl"] == [50, 3]
    count_beaten(beaten, ["hub_fl"], set(), 47, {}, SHARE)  # unseen: counts as seen
    assert "hub_fl" not in beaten

