"""``stepmirror plan MODEL``: the assembly graph and a disassembly plan of a multi-part model.

Prints the parts, the blocking edges, the supports (which part rests on which, +Y up), the
interlocked groups and the plan; ``--json`` prints
``{"parts": [{"id", "name"}], "steps": [{"parts", "direction", "distance"}],
"assembly_order": [...], "groups": {...}}`` with steps in removal order and distances in metres;
``--tutorial OUT.smtut`` also writes a CAD-only tutorial package. Part names (text, JSON and
the package's parts and step titles) are the display names of a ``parts.json`` beside the model
when it has one, else the model's own names.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from extractor.geometry.model import UNIT_SCALE_M, GeometryError, load_model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL",
                        help="a .glb/.gltf, an .obj with one object or group per part, or a "
                             "folder of .stl/.obj/.ply part files")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object: parts (id, name), steps in removal order "
                             "(parts, unit removal direction in the model frame, +Y up, and "
                             "distance in metres), assembly_order (part ids), groups")
    parser.add_argument("--tutorial", metavar="OUT.smtut",
                        help="also write a CAD-only tutorial package (zip if it ends in .smtut, "
                             "else a folder); parts and step titles use the names of a "
                             "parts.json beside the model when there is one")
    parser.add_argument("--title", help="title of the tutorial package (default: model name)")
    parser.add_argument("--units", choices=sorted(UNIT_SCALE_M),
                        help="units of the model file (default: metres for glTF, else guessed "
                             "from the size)")
    parser.add_argument("--up", choices=("y", "z"), default="y",
                        help="the model's up axis (default y; z models are turned to +Y up)")
    parser.add_argument("--tol-mm", type=float,
                        help="contact tolerance in mm (default 0.2%% of the model's diagonal)")


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from extractor.geometry.graph import build_graph
    from extractor.geometry.plan import plan_disassembly

    t0 = time.perf_counter()
    try:
        if args.tol_mm is not None and not args.tol_mm > 0:
            raise GeometryError("--tol-mm must be a positive number")
        _say(f"[1/3] loading {args.model}")
        model = load_model(args.model, units=args.units, up_axis=args.up,
                           tol_m=None if args.tol_mm is None else args.tol_mm / 1000)
    except GeometryError as exc:
        print(f"stepmirror plan: {exc}", file=sys.stderr)
        return 2
    _say(f"      {len(model.parts)} parts, {model.triangle_count} triangles; {model.units_note}")
    for note in model.notes:  # e.g. where the part names came from, or why not
        _say(f"      {note}")
    _say("[2/3] blocking relations (GL depth intervals)")
    try:
        graph = build_graph(model)
    except Exception as exc:  # no GL on this machine is an environment problem, said in a line
        if "context" in str(exc).lower() or "egl" in str(exc).lower():
            print(f"stepmirror plan: no OpenGL (EGL) context here: {exc}", file=sys.stderr)
            return 2
        raise
    _say("[3/3] disassembly plan")
    plan = plan_disassembly(graph)
    _say(f"      done in {time.perf_counter() - t0:.2f} s")

    if args.json:
        out: dict[str, Any] = {
            "parts": [{"id": p.id, "name": p.display_name} for p in model.parts],
            "steps": [{"parts": list(s.parts), "direction": [round(x, 6) for x in s.direction],
                       "distance": round(s.distance_m, 6),
                       **({"group": s.group} if s.group else {})} for s in plan.steps],
            "assembly_order": plan.assembly_order,
            "groups": {k: list(v) for k, v in plan.groups.items()},
            "units": model.units,
        }
        print(json.dumps(out, indent=1))
    else:
        _print_text(model, graph, plan)
    if args.tutorial:
        from extractor.geometry.tutorial import write_tutorial
        from player.package import PackageError

        try:
            path = write_tutorial(model, plan, args.tutorial, title=args.title)
        except (PackageError, OSError) as exc:
            print(f"stepmirror plan: cannot write {args.tutorial}: {exc}", file=sys.stderr)
            return 2
        _say(f"wrote {path}")
    return 0


def _print_text(model: Any, graph: Any, plan: Any) -> None:
    print(f"Model {model.source}: {len(model.parts)} parts, {model.triangle_count} triangles "
          f"({model.units_note}; contact tolerance {model.tol_m * 1000:.2f} mm)")
    print("\nParts:")
    for p in model.parts:
        print(f"  {p.id:<16} {p.display_name}")
    edges = graph.edges()
    print(f"\nBlocking edges ({len(edges)}; blocker -> blocked: number of blocked directions):")
    for blocker, blocked, dirs in edges:
        print(f"  {blocker} -> {blocked}: {len(dirs)}")
    from extractor.geometry.plan import resting_on

    rests = resting_on(graph)
    print("\nSupports (+Y up; a part is assembled after what it rests on):")
    for i, p in enumerate(model.parts):
        if rests[i]:
            print(f"  {p.id} rests on {', '.join(sorted(graph.names(rests[i])))}")
    print("\nInterlocked groups:" + ("" if plan.groups else " none"))
    for name, members in plan.groups.items():
        print(f"  {name}: {', '.join(members)}")
    print("\nDisassembly plan (removal order):")
    for k, s in enumerate(plan.steps, 1):
        d = ", ".join(f"{x:+.3f}" for x in s.direction)
        tag = f" [{s.group}]" if s.group else ""
        print(f"  {k:>3}. {', '.join(s.parts)}{tag}  along ({d})  {s.distance_m * 1000:.0f} mm")
    print("\nAssembly order: " + ", ".join(plan.assembly_order))
