"""A CAD-only tutorial package from a model and its plan (no video labels)."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import numpy as np

from extractor.geometry.export import export_glb, palette
from extractor.geometry.model import AssemblyModel
from extractor.geometry.plan import SMALL_SHARE, Plan
from player.package import Animation, ExtractorInfo, Manifest, Part, Step, write_package


def _version() -> str:
    try:
        return metadata.version("stepmirror")
    except metadata.PackageNotFoundError:  # running from a source tree without install
        return "0+unknown"


MAX_TITLE_CHARS = 200  # the manifest schema's limit for a step title
SHOWN_NAMES = 3  # a step too long to name every part names the first few and counts the rest


def step_title(names: list[str], group: str | None = None) -> str:
    """``Attach NAME, NAME`` (``Attach 4 x Screw`` for numbered copies of one part, ``Attach
    GROUP (...)`` for an interlocked group), within the manifest's length limit."""
    bases = {re.sub(r"[\s_-]*\d+$", "", n) for n in names}
    if len(names) > 1 and len(bases) == 1 and bases != {""}:
        label = f"{len(names)} x {bases.pop()}"
    else:
        label = ", ".join(names)
    if len(label) + len(group or "") + 10 > MAX_TITLE_CHARS and len(names) > SHOWN_NAMES:
        label = ", ".join(names[:SHOWN_NAMES]) + f" and {len(names) - SHOWN_NAMES} more"
    title = f"Attach {group} ({label})" if group else f"Attach {label}"
    if len(title) > MAX_TITLE_CHARS:
        title = title[:MAX_TITLE_CHARS - 1].rstrip() + "\u2026"
    return title


def build_manifest(model: AssemblyModel, plan: Plan, title: str,
                   colours: list[tuple[float, float, float]]) -> Manifest:
    diag = model.diagonal_m
    parts = []
    for p, rgb in zip(model.parts, colours, strict=True):
        b = p.mesh.bounds
        small = float(np.linalg.norm(b[1] - b[0])) < SMALL_SHARE * diag
        parts.append(Part(id=p.id, name=p.display_name, node=p.id, color_rgb=rgb,
                          size_class="small" if small else "large"))
    names = model.display_names  # parts.json names when the model has them, else ids
    steps = []
    for s in reversed(plan.steps):  # assembly order: the last removed comes first
        title_s = step_title([names[i] for i in s.parts], s.group)
        # Arrival: parts come in from position + direction * distance, i.e. back along the
        # removal path. Longer travels get a little more time.
        steps.append(Step(title=title_s, parts=s.parts,
                          animation=Animation(direction=s.direction, distance_m=s.distance_m,
                                              duration_s=round(1.2 + 0.8 * min(
                                                  1.0, s.distance_m / max(diag, 1e-9)), 2))))
    slug = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-") or "model"
    settings = {"source": Path(model.source).name, "units": model.units,
                "units_note": model.units_note, "contact_tol_m": model.tol_m,
                "interlocked_groups": {k: list(v) for k, v in plan.groups.items()}}
    return Manifest(id=f"{slug}-cad", title=title, parts=tuple(parts), steps=tuple(steps),
                    extractor=ExtractorInfo(name="stepmirror plan", version=_version(),
                                            settings=settings),
                    description="Assembly tutorial computed from the CAD model alone "
                                "(geometric disassembly plan, no video).")


def write_tutorial(model: AssemblyModel, plan: Plan, out_path: str | Path,
                   title: str | None = None) -> Path:
    """Write ``out_path`` (.smtut zip or a folder) with model.glb and the plan's steps."""
    colours = palette(len(model.parts))
    title = title or Path(model.source).stem or "model"
    manifest = build_manifest(model, plan, title, colours)
    return write_package(out_path, manifest, {"model.glb": export_glb(model, colours)})
