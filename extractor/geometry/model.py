"""Loading a multi-part model into an :class:`AssemblyModel` (parts as trimesh meshes in metres).

Inputs: glTF/GLB (one part per node with a mesh, named by the node), OBJ (one part per ``o`` or
``g`` block, named by it), or a folder of STL/OBJ/PLY files (one part per file, id = file
stem). Units are given (``units="mm"``) or guessed from the size and said in
``AssemblyModel.units_note``; glTF is metres by its specification. ``up_axis="z"`` turns a
+Z-up model into the +Y-up frame used everywhere else (glTF's convention). Display names come
from a ``parts.json`` beside the model when there is one (``Part.display_name``, else the
part's own name); what was used, or why not, is said in ``AssemblyModel.notes``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from extractor.geometry.names import clean_name, display_names
from extractor.geometry.obj import ObjError, parse_obj
from extractor.geometry.solid import capped_triangles
from extractor.geometry.tritri import max_penetration

UNIT_SCALE_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
PART_SUFFIXES = (".stl", ".obj", ".ply")
MAX_FILE_BYTES = 512 * 1024 * 1024
MAX_PARTS = 2000
# Contact tolerance as a share of the assembly's bounding-box diagonal: the shared IKEA meshes
# touch with gaps and overlaps of up to ~0.3 % of their size (measured); CAD is far tighter.
DEFAULT_TOL_SHARE = 0.002
# Parts that start interpenetrating by more than this share of the diagonal are rejected as
# broken CAD. The shared IKEA models sink legs and dowels up to 2.7 % into their neighbours
# (measured), which must load: below this limit the initial overlap of each pair is stored and
# allowed (it may not deepen), at and above it the model is refused.
MAX_OVERLAP_SHARE = 0.05


class GeometryError(ValueError):
    """A model that cannot be used, with a one-line human-readable reason."""


@dataclass
class Part:
    id: str
    name: str  # the source's own name (glTF node, OBJ object or group, file stem)
    mesh: trimesh.Trimesh  # metres, assembled pose, model frame (+Y up)
    # What the user reads: the parts.json name when one is given, else ``name`` made fit to
    # show (one line, bounded length), else the id.
    display_name: str = ""

    _solid: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not self.display_name:
            self.display_name = clean_name(self.name) or self.id

    @property
    def triangles(self) -> np.ndarray:
        """Triangles (N, 3, 3) for the geometric tests: the mesh with its holes capped."""
        if self._solid is None:
            self._solid = capped_triangles(self.mesh)
        return self._solid


@dataclass
class AssemblyModel:
    parts: list[Part]
    units: str  # the source's unit, e.g. "mm"
    units_note: str  # how the unit was decided, for the user
    source: str = ""
    tol_m: float = 0.0  # contact tolerance in metres
    # Initial interpenetration depth of each overlapping pair (i < j), metres: tolerated.
    overlap_m: dict[tuple[int, int], float] = field(default_factory=dict)
    # Things the user should know about how the model was read (besides units_note), e.g.
    # where the part names came from or why a parts.json was not used.
    notes: list[str] = field(default_factory=list)
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {p.id: i for i, p in enumerate(self.parts)}
        if self.tol_m <= 0:
            self.tol_m = DEFAULT_TOL_SHARE * self.diagonal_m

    def pair_tol_m(self, i: int, j: int) -> float:
        """Contact tolerance of the pair: the base tolerance plus their initial overlap."""
        return self.tol_m + self.overlap_m.get((min(i, j), max(i, j)), 0.0)

    @property
    def ids(self) -> list[str]:
        return [p.id for p in self.parts]

    @property
    def display_names(self) -> dict[str, str]:
        """Display name by part id (see :attr:`Part.display_name`)."""
        return {p.id: p.display_name for p in self.parts}

    def part(self, part_id: str) -> Part:
        return self.parts[self._index[part_id]]

    def index(self, part_id: str) -> int:
        return self._index[part_id]

    @property
    def bounds_m(self) -> np.ndarray:
        lo = np.min([p.mesh.bounds[0] for p in self.parts], axis=0)
        hi = np.max([p.mesh.bounds[1] for p in self.parts], axis=0)
        return np.array([lo, hi])

    @property
    def diagonal_m(self) -> float:
        b = self.bounds_m
        return float(np.linalg.norm(b[1] - b[0]))

    @property
    def triangle_count(self) -> int:
        return sum(len(p.mesh.faces) for p in self.parts)


def _slug(name: str, fallback: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")
    return s or fallback


def _unique_ids(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for i, n in enumerate(names):
        base = _slug(n, f"part{i:02d}")
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.append(base if k == 0 else f"{base}_{k + 1}")
    return out


def _read_bytes(path: Path) -> bytes:
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise GeometryError(f"{path.name}: larger than {MAX_FILE_BYTES // (1024 * 1024)} MB")
    return path.read_bytes()


def _mesh(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    # process=False keeps the file's triangles; merge_vertices only welds equal positions.
    m = trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=np.asarray(faces),
                        process=False)
    m.merge_vertices()
    return m


def _load_obj(path: Path, split: bool) -> list[tuple[str, trimesh.Trimesh]]:
    try:
        objs = parse_obj(_read_bytes(path), split=split)
    except ObjError as exc:
        raise GeometryError(f"{path.name}: {exc}") from None
    return [(o.name, _mesh(o.vertices, o.faces)) for o in objs]


def _load_trimesh_file(path: Path) -> trimesh.Trimesh:
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        raise GeometryError(f"{path.name}: cannot read ({exc})") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise GeometryError(f"{path.name}: no triangle mesh in the file")
    return _mesh(loaded.vertices, loaded.faces)


def _gltf_node_order(path: Path) -> dict[str, int]:
    """Node name -> index in the file's node list, so parts keep the file's order."""
    import json
    import struct

    try:
        data = _read_bytes(path)
        if data[:4] == b"glTF":
            length, kind = struct.unpack_from("<II", data, 12)
            doc = json.loads(data[20:20 + length]) if kind == 0x4E4F534A else {}
        else:
            doc = json.loads(data)
        return {str(n.get("name", "")): k for k, n in enumerate(doc.get("nodes", []))}
    except (ValueError, struct.error, AttributeError):
        return {}


def _load_gltf(path: Path) -> list[tuple[str, trimesh.Trimesh]]:
    try:
        scene = trimesh.load(path, force="scene", process=False)
    except Exception as exc:
        raise GeometryError(f"{path.name}: cannot read glTF ({exc})") from None
    by_node: dict[str, list[trimesh.Trimesh]] = {}
    if not isinstance(scene, trimesh.Scene):
        raise GeometryError(f"{path.name}: no scene in the glTF file")
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh):
            continue
        m = geom.copy()
        m.apply_transform(np.asarray(transform, np.float64))
        by_node.setdefault(str(node), []).append(m)
    order = _gltf_node_order(path)
    out = []
    for node, meshes in sorted(by_node.items(), key=lambda kv: order.get(kv[0], len(order))):
        v = np.concatenate([x.vertices for x in meshes])
        offs = np.cumsum([0] + [len(x.vertices) for x in meshes[:-1]])
        f = np.concatenate([x.faces + o for x, o in zip(meshes, offs, strict=True)])
        out.append((node, _mesh(v, f)))
    return out


def _guess_units(diag: float) -> tuple[str, str]:
    # Furniture and toys are 0.05 to 5 m across; CAD exports are usually mm.
    if diag >= 50:
        return "mm", f"units guessed as mm (model is {diag:.0f} units across)"
    if diag >= 5:
        return "cm", f"units guessed as cm (model is {diag:.1f} units across)"
    return "m", f"units guessed as m (model is {diag:.2f} units across)"


_Z_UP_TO_Y_UP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=float)


def load_model(path: str | Path, units: str | None = None, up_axis: str = "y",
               tol_m: float | None = None, check_overlap: bool = True,
               max_overlap_m: float | None = None) -> AssemblyModel:
    """Load a multi-part model; raise :class:`GeometryError` with a one-line reason if unusable."""
    path = Path(path)
    if not path.exists():
        raise GeometryError(f"{path}: no such file or folder")
    if units is not None and units not in UNIT_SCALE_M:
        raise GeometryError(f"unknown unit {units!r} (choose from {', '.join(UNIT_SCALE_M)})")
    if up_axis not in ("y", "z"):
        raise GeometryError(f"up axis must be 'y' or 'z', not {up_axis!r}")
    named: list[tuple[str, trimesh.Trimesh]] = []
    metres_by_spec = False
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in PART_SUFFIXES)
        if len(files) > MAX_PARTS:
            raise GeometryError(f"{path.name}: more than {MAX_PARTS} part files")
        for f in files:
            if f.suffix.lower() == ".obj":
                ms = [m for _, m in _load_obj(f, split=False)]
                mesh = ms[0] if ms else trimesh.Trimesh()
            else:
                mesh = _load_trimesh_file(f)
            named.append((f.stem, mesh))
    elif path.suffix.lower() in (".glb", ".gltf"):
        named = _load_gltf(path)
        metres_by_spec = units is None
    elif path.suffix.lower() == ".obj":
        named = _load_obj(path, split=True)
    else:
        raise GeometryError(f"{path.name}: unsupported model (use .glb/.gltf, .obj, or a folder "
                            f"of .stl/.obj/.ply part files)")
    model = model_from_meshes(named, units=units, units_note=None if not metres_by_spec else
                              "units are metres (glTF)", up_axis=up_axis, tol_m=tol_m,
                              check_overlap=check_overlap, max_overlap_m=max_overlap_m,
                              source=str(path), label=path.name)
    names, notes = display_names(path, [(p.id, p.name) for p in model.parts])
    for p in model.parts:
        p.display_name = names.get(p.id, p.display_name)
    model.notes.extend(notes)
    return model


def model_from_meshes(named: list[tuple[str, trimesh.Trimesh]], units: str | None = "m",
                      units_note: str | None = None, up_axis: str = "y",
                      tol_m: float | None = None, check_overlap: bool = True,
                      max_overlap_m: float | None = None, source: str = "",
                      label: str = "model") -> AssemblyModel:
    """Validate named part meshes (in ``units``, or guessed when None) into a model."""
    if len(named) < 2:
        raise GeometryError(f"{label}: a model needs at least two parts, found {len(named)}")
    for name, mesh in named:
        if len(mesh.faces) == 0:
            raise GeometryError(f"part {name!r} has an empty mesh")
        if not np.all(np.isfinite(mesh.vertices)):
            raise GeometryError(f"part {name!r} has non-finite vertex coordinates")
        if mesh.area <= 0:
            raise GeometryError(f"part {name!r} has no surface area (degenerate triangles)")
    lo = np.min([m.bounds[0] for _, m in named], axis=0)
    hi = np.max([m.bounds[1] for _, m in named], axis=0)
    diag = float(np.linalg.norm(hi - lo))
    if units_note is not None and units is None:
        units = "m"
        note = units_note
    elif units is not None:
        note = units_note or f"units given as {units}"
    else:
        units, note = _guess_units(diag)
    scale = UNIT_SCALE_M[units]
    ids = _unique_ids([n for n, _ in named])
    parts = []
    for pid, (name, mesh) in zip(ids, named, strict=True):
        mesh = mesh.copy()
        mesh.apply_scale(scale)
        if up_axis == "z":
            mesh.apply_transform(_Z_UP_TO_Y_UP)
        parts.append(Part(id=pid, name=name or pid, mesh=mesh))
    model = AssemblyModel(parts=parts, units=units, units_note=note, source=source,
                          tol_m=tol_m or 0.0)
    if check_overlap:
        check_no_overlap(model, max_overlap_m)
    return model


def _manifold(mesh: trimesh.Trimesh) -> object | None:
    """The mesh as a manifold3d solid, or None when it is not a closed, oriented surface."""
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        return None
    import manifold3d

    try:
        solid = manifold3d.Manifold(manifold3d.Mesh(
            vert_properties=np.asarray(mesh.vertices, np.float32),
            tri_verts=np.asarray(mesh.faces, np.uint32)))
    except Exception:  # not a valid manifold after all
        return None
    return solid if solid.volume() != 0 else None


def _solid_overlap_depth(a: object, b: object) -> float:
    """Thickness of the common volume of two closed solids: the smallest extent of the
    intersection's box (a slab of slight overlap gives its thickness, a peg sunk into a
    block without a hole its diameter), at most twice its mean thickness. Catches what the
    crossing test cannot: boxes
    overlapping with all crossing faces coplanar."""
    inter = a ^ b  # type: ignore[operator]
    if inter.is_empty() or abs(inter.volume()) <= 0:
        return 0.0
    lo_hi = np.asarray(inter.bounding_box(), float)
    # 4V/A is twice the mean thickness (a slab's 2V/A is its thickness), which keeps thin
    # curved slivers along a round contact, whose box is large, small.
    mean2 = 4.0 * abs(inter.volume()) / max(inter.surface_area(), 1e-30)
    return float(min(np.min(lo_hi[3:] - lo_hi[:3]), mean2))


def measure_overlaps(model: AssemblyModel) -> dict[tuple[int, int], float]:
    """Initial interpenetration depth (metres) of every pair of parts that crosses."""
    solids = [_manifold(p.mesh) for p in model.parts]
    tris = [p.triangles for p in model.parts]
    bounds = np.array([p.mesh.bounds for p in model.parts])
    tol = model.tol_m
    out: dict[tuple[int, int], float] = {}
    for i in range(len(tris)):
        for j in range(i + 1, len(tris)):
            if (np.any(bounds[i, 0] > bounds[j, 1] + tol)
                    or np.any(bounds[j, 0] > bounds[i, 1] + tol)):
                continue
            depth = max_penetration(tris[i], tris[j], tol, early_exit=False)
            si, sj = solids[i], solids[j]
            # a common volume thicker than the tolerance needs boxes overlapping by more
            common = np.minimum(bounds[i, 1], bounds[j, 1]) - np.maximum(bounds[i, 0], bounds[j, 0])
            if si is not None and sj is not None and np.all(common > tol):
                depth = max(depth, _solid_overlap_depth(si, sj))
            if depth > 0:
                out[(i, j)] = depth
    return out


def check_no_overlap(model: AssemblyModel, max_overlap_m: float | None = None) -> None:
    """Measure the pairs' initial overlaps into ``model.overlap_m``; raise
    :class:`GeometryError` if two parts interpenetrate by more than the limit."""
    limit = max(model.tol_m, MAX_OVERLAP_SHARE * model.diagonal_m) if max_overlap_m is None \
        else max_overlap_m
    model.overlap_m = measure_overlaps(model)
    for (i, j), depth in sorted(model.overlap_m.items(), key=lambda kv: -kv[1]):
        if depth > limit:
            a, b = model.parts[i].id, model.parts[j].id
            raise GeometryError(f"parts {a!r} and {b!r} overlap by {depth * 1000:.1f} mm "
                                f"(limit {limit * 1000:.1f} mm): interpenetrating model")
