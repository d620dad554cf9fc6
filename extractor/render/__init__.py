"""Offscreen moderngl renderer for the extractor (headless, EGL; no import of player.render).

Renders many rigid parts in one draw call with per-part poses given as camera-from-part
transforms in OpenCV camera axes (x right, y down, z forward), and reads back colour, linear
depth in metres and a part-index image as numpy arrays; ``PartIndexRenderer`` draws the
part index alone, several times cheaper.
"""

from extractor.render.part_index import PartIndexRenderer
from extractor.render.projection import CameraIntrinsics, IntrinsicsLike, opengl_projection
from extractor.render.renderer import Light, MeshPart, PartRenderer, RenderOutput

__all__ = [
    "CameraIntrinsics",
    "IntrinsicsLike",
    "Light",
    "MeshPart",
    "PartIndexRenderer",
    "PartRenderer",
    "RenderOutput",
    "opengl_projection",
]
