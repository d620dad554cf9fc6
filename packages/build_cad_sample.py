"""Build a CAD-only package of assets/toy_car: the CAD model and its stated assembly order.

No video: no labels, the parts in their CAD colours. The bundled sample packages/toy-car.smtut
is the extractor's own output (`./dev.sh extract`); this one is for comparing with it, or for
a player without the extractor's output. Run: .venv/bin/python packages/build_cad_sample.py [OUT]
(default out/toy-car-cad.smtut).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import trimesh

from player.package import Animation, ExtractorInfo, Manifest, Part, PartMotion, Step, write_package

ROOT = Path(__file__).resolve().parent.parent
ASSET = ROOT / "assets" / "toy_car"
OUT = ROOT / "out" / "toy-car-cad.smtut"
MARGIN_M = 0.03


def travel_m(bounds: np.ndarray, part_bounds: np.ndarray, direction: np.ndarray) -> float:
    """How far the part must travel along ``direction`` to clear the assembly's box, plus a
    margin: the support of the assembly box minus the part box's back side."""
    corners = lambda b: np.array([[x, y, z] for x in b[:, 0] for y in b[:, 1] for z in b[:, 2]])  # noqa: E731
    far = (corners(bounds) @ direction).max()
    back = (corners(part_bounds) @ direction).min()
    return float(max(far - back, 0.0) + MARGIN_M)


def main() -> int:
    spec = json.loads((ASSET / "parts.json").read_text())
    glb = (ASSET / spec["model"]).read_bytes()
    scene = trimesh.load_scene(ASSET / spec["model"])
    meshes = {}
    for name in scene.graph.nodes_geometry:
        transform, geom = scene.graph[name]
        meshes[name] = scene.geometry[geom].copy().apply_transform(transform)
    bounds = scene.bounds
    parts = tuple(Part(id=p["id"], name=p["name"], node=p["node"],
                       color_rgb=tuple(float(c) for c in p["colour"]),  # type: ignore[arg-type]
                       size_class=p["size"]) for p in spec["parts"])
    node_of = {p.id: p.node for p in parts}
    steps = []
    for s in spec["steps"]:
        main_dir = np.asarray(s["arrive_from"], float)
        main_dir /= np.linalg.norm(main_dir)
        moves = {}
        for pid in s["parts"]:
            d = np.asarray(s.get("part_arrive_from", {}).get(pid, main_dir), float)
            d /= np.linalg.norm(d)
            moves[pid] = (d, travel_m(bounds, meshes[node_of[pid]].bounds, d))
        main_dist = max(dist for d, dist in moves.values() if np.allclose(d, main_dir))
        per_part = tuple(PartMotion(pid, tuple(map(float, d)), dist)  # type: ignore[arg-type]
                         for pid, (d, dist) in moves.items() if not np.allclose(d, main_dir))
        steps.append(Step(title=s["title"], parts=tuple(s["parts"]),
                          animation=Animation(tuple(map(float, main_dir)),  # type: ignore[arg-type]
                                              main_dist, 1.6, per_part)))
    manifest = Manifest(
        id="toy-car", title="Toy car", parts=parts, steps=tuple(steps),
        description="A 34-part toy car, built from the CAD model and its stated assembly order.",
        extractor=ExtractorInfo("packages/build_cad_sample.py", "1",
                                {"source": "assets/toy_car/parts.json", "margin_m": MARGIN_M}))
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    write_package(out, manifest, {"model.glb": glb})
    print(f"wrote {out}: {len(parts)} parts, {len(steps)} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
