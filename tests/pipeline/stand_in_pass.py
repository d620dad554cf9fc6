"""A BackwardPass on a stand-in extractor, for tests of one frame's judging steps."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from extractor.pipeline.backward_pass import BackwardPass
from extractor.pipeline.pass_state import PassState
from extractor.pipeline.sequence import SequenceSettings
from extractor.vision.removal import RemovalDetector


def stand_in_pass(ids: list[str], reference: float, first_frame: int = 100) -> BackwardPass:
    """Parts ``ids`` (index = position), all with learned colours and a settled reference
    (and early) level of ``reference``: surely there until now."""
    s = SequenceSettings()
    ex = SimpleNamespace(index={p: i for i, p in enumerate(ids)}, trace=None, judged_px=31.25,
                         colours=SimpleNamespace(learned=np.ones(len(ids), bool),
                                                 trained=np.ones(len(ids), bool)))
    bp = BackwardPass.__new__(BackwardPass)
    bp.ex, bp.s, bp.rs = ex, s, s.removal  # type: ignore[assignment]
    st = PassState.start(ids, np.eye(4), np.zeros((8, 8), bool), RemovalDetector(s.removal),
                         first_frame, s.register_every)
    for p in ids:
        st.reference[p] = [reference] * s.reference_frames
        st.early[p] = [reference] * s.reference_frames
    bp.st = st
    return bp
