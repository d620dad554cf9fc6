"""Fixtures of the render tests: the toy package (built once per session) and a renderer."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from player.render.frame import FrameInput, HudInfo
from player.render.offscreen import DEFAULT_HELP_LINES, render_frame
from player.render.tutorial import LoadedTutorial, load_tutorial
from tests.render.toy import build_toy_package


@pytest.fixture(scope="session")
def toy_package(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_toy_package(tmp_path_factory.mktemp("toy"))


@pytest.fixture(scope="session")
def toy(toy_package: Path) -> LoadedTutorial:
    return load_tutorial(toy_package)


@pytest.fixture(scope="session")
def session_renderer(gl_context: Any, gl_make_current: Any, toy: LoadedTutorial
                     ) -> Iterator[Any]:
    from player.render.renderer import Renderer

    gl_make_current()  # its objects must be the shared context's
    r = Renderer(gl_context, toy)
    yield r
    r.release()


@pytest.fixture
def renderer(gl: Any, session_renderer: Any) -> Any:
    """The session renderer, inside the ``gl`` fixture's GL-error check."""
    return session_renderer


def make_frame(tut: LoadedTutorial, step_index: int, t_s: float = 10.0, **kw: Any) -> FrameInput:
    step = tut.manifest.steps[step_index]
    names = {p.id: p.name for p in tut.manifest.parts}
    hud = HudInfo(step_index, len(tut.manifest.steps), step.title,
                  tuple(names[p] for p in step.parts), kw.pop("speed", 1.0),
                  kw.pop("paused", False), kw.pop("tracker_state", "none"),
                  kw.pop("show_help", False), DEFAULT_HELP_LINES, kw.pop("banner", None))
    return FrameInput(step_index=step_index, anim_t_s=t_s,
                      orientation_wxyz=kw.pop("orientation_wxyz", (1.0, 0.0, 0.0, 0.0)),
                      hud=hud, **kw)


def draw(renderer: Any, frame: FrameInput, w: int = 480, h: int = 270) -> np.ndarray:
    return render_frame(renderer.ctx, renderer, frame, w, h)
