"""Colours of a model's parts, and how well a pose explains a frame's colours.

Silhouettes cannot tell a car from the same car turned end for end; colours can. At
registration the silhouette's best poses and their 180-degree turns are compared by how well
the parts' own colours, rendered at each pose, match the frame (chromaticity, so lighting
strength does not matter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from extractor.render.projection import IntrinsicsLike
from extractor.render.renderer import Light, PartRenderer
from extractor.vision.registration import rotation_error_deg

GREY = (0.6, 0.6, 0.6)
FLAT = Light(color_rgb=(0.0, 0.0, 0.0), ambient_rgb=(1.0, 1.0, 1.0))


def _rgb(mesh: trimesh.Trimesh) -> tuple[float, float, float] | None:
    visual = mesh.visual
    mat = getattr(visual, "material", None)
    for attr in ("baseColorFactor", "main_color", "diffuse"):
        c = getattr(mat, attr, None) if mat is not None else None
        if c is not None:
            a = np.asarray(c, float)[:3]
            a = a / 255.0 if a.max() > 1.0 else a
            return (float(a[0]), float(a[1]), float(a[2]))
    face_colors = getattr(visual, "face_colors", None)
    if getattr(visual, "kind", None) == "face" and face_colors is not None and len(face_colors):
        a = np.asarray(face_colors, float)[:, :3].mean(0) / 255.0
        return (float(a[0]), float(a[1]), float(a[2]))
    return None


def part_colours(model_path: Path, ids: list[str]) -> dict[str, tuple[float, float, float]]:
    """Base colour of each part from a GLB/glTF's materials (grey where none is known)."""
    out = {pid: GREY for pid in ids}
    if model_path.suffix.lower() not in (".glb", ".gltf"):
        return out
    try:
        scene = trimesh.load_scene(model_path)
    except Exception:  # colours are a help, never a reason to fail
        return out
    for node in scene.graph.nodes_geometry:
        _, geom = scene.graph[node]
        mesh = scene.geometry.get(geom)
        if node in out and isinstance(mesh, trimesh.Trimesh):
            c = _rgb(mesh)
            if c is not None:
                out[node] = c
    return out


def chroma(rgb: np.ndarray) -> np.ndarray:
    s = rgb.astype(np.float32).sum(axis=-1, keepdims=True) + 1.0
    return rgb.astype(np.float32)[..., :2] / s


def colour_agreement(frame_rgb: np.ndarray, renderer: PartRenderer, k: IntrinsicsLike,
                     pose: np.ndarray, visible: np.ndarray | None = None,
                     exclude: np.ndarray | None = None) -> float:
    """1 - mean chromaticity distance between the frame and the flat-coloured render, over
    the rendered silhouette (hands excluded); higher is better, about 0.9+ when it fits."""
    out = renderer.render(k, pose, visible=visible, light=FLAT)
    assert out.color is not None and out.part_index is not None
    m = out.part_index >= 0
    if exclude is not None:
        m &= ~exclude
    if m.sum() < 30:
        return 0.0
    d = np.abs(chroma(frame_rgb[m]) - chroma(out.color[m])).sum(axis=1)
    return float(1.0 - 3.0 * d.mean())


def turned(pose: np.ndarray, centre: np.ndarray, axis: int) -> np.ndarray:
    """``pose`` with the model turned 180 degrees about its own ``axis`` through ``centre``."""
    R = np.diag([1.0, 1.0, 1.0])
    for a in range(3):
        if a != axis:
            R[a, a] = -1.0
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ centre
    return np.asarray(pose) @ T


def nearest_turn(pose: np.ndarray, tracked: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``pose`` itself when its rotation is within 90 degrees of ``tracked``'s, else the one
    of its 180-degree turns about the model's own axes (through ``centre``) nearest it."""
    own = rotation_error_deg(pose, tracked)
    if own <= 90.0:
        return pose
    best, angle = min(((t, rotation_error_deg(t, tracked))
                       for t in (turned(pose, centre, a) for a in range(3))),
                      key=lambda ta: ta[1])
    return best if angle < own else pose
