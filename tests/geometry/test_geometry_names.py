"""Display names from a parts.json beside the model: used when sound, never a reason to fail."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from extractor.geometry.export import export_glb
from extractor.geometry.model import load_model
from extractor.geometry.names import (
    MAX_NAME_CHARS,
    MAX_PARTS_JSON_BYTES,
    PartsJsonError,
    clean_name,
    parse_parts_names,
)
from extractor.geometry.tutorial import MAX_TITLE_CHARS, step_title
from tests.geometry import shapes


@pytest.fixture(scope="module")
def drawer_glb(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    return export_glb(shapes.drawer_in_cabinet())


def _model_dir(tmp_path: Path, glb: bytes, parts_json: bytes | str | None) -> Path:
    path = tmp_path / "drawer.glb"
    path.write_bytes(glb)
    if parts_json is not None:
        raw = parts_json.encode() if isinstance(parts_json, str) else parts_json
        (tmp_path / "parts.json").write_bytes(raw)
    return path


NAMED = {"model": "drawer.glb", "units": "mm", "up": "+z",
         "parts": [{"id": "cabinet", "name": "  Cabinet\n body\t", "node": "cabinet",
                    "colour": [1, 0, 0], "size": "large"},
                   {"id": "drawer", "name": "Drawer (front)", "node": "drawer"}],
         "steps": [{"title": "not read here", "parts": ["cabinet", "drawer"]}]}


def test_names_come_from_parts_json_and_nothing_else(tmp_path: Path, drawer_glb: bytes) -> None:
    model = load_model(_model_dir(tmp_path, drawer_glb, json.dumps(NAMED)))
    assert model.display_names == {"cabinet": "Cabinet body", "drawer": "Drawer (front)"}
    # ids and the source's names stay what the file says: other code keys on them
    assert model.ids == ["cabinet", "drawer"]
    assert [p.name for p in model.parts] == ["cabinet", "drawer"]
    # the file's units and up axis are not applied (glTF is metres, +Y up)
    assert model.units == "m"
    assert np.allclose(model.bounds_m, shapes.drawer_in_cabinet().bounds_m, atol=1e-6)
    assert any("parts.json" in n and "2 of 2" in n for n in model.notes)


def test_without_parts_json_names_are_the_models_own(tmp_path: Path, drawer_glb: bytes) -> None:
    model = load_model(_model_dir(tmp_path, drawer_glb, None))
    assert model.display_names == {"cabinet": "cabinet", "drawer": "drawer"}
    assert model.notes == []


def test_names_match_by_node_then_id_and_unknown_ids_are_ignored(tmp_path: Path,
                                                                  drawer_glb: bytes) -> None:
    doc = {"parts": [{"node": "drawer", "id": "something-else", "name": "Drawer"},
                     {"id": "cabinet", "name": "Cabinet"},
                     {"id": "cabinet", "name": "Second cabinet name"},
                     {"id": "no_such_part", "node": "nor_this", "name": "Ghost"},
                     {"id": "drawer"}, {"name": "No key"}, 7, None]}
    model = load_model(_model_dir(tmp_path, drawer_glb, json.dumps(doc)))
    assert model.display_names == {"cabinet": "Cabinet", "drawer": "Drawer"}
    assert any("1 entries name no part" in n for n in model.notes)
    assert any("4 entries without a usable name" in n for n in model.notes)


def test_obj_group_names_are_shown_cleaned_when_no_parts_json(tmp_path: Path) -> None:
    path = tmp_path / "two.obj"
    out, base = [], 0
    for name, dx in (("Left\x07  Block", 0.0), ("r" * 500, 0.1)):
        m = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
        m.apply_translation((dx, 0, 0))
        out.append(f"o {name}")
        out += [f"v {x} {y} {z}" for x, y, z in m.vertices]
        out += [f"f {a + base + 1} {b + base + 1} {c + base + 1}" for a, b, c in m.faces]
        base += len(m.vertices)
    path.write_text("\n".join(out) + "\n")
    model = load_model(path, units="m")
    shown = list(model.display_names.values())
    assert shown[0] == "Left Block"
    assert len(shown[1]) <= MAX_NAME_CHARS and shown[1].startswith("rrr")


def test_a_folder_model_reads_the_parts_json_inside_it(tmp_path: Path) -> None:
    folder = tmp_path / "parts"
    folder.mkdir()
    for k, stem in enumerate(("base", "top")):
        m = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
        m.apply_translation((0, 0.05 * k, 0))
        m.export(folder / f"{stem}.stl")
    (folder / "parts.json").write_text(json.dumps(
        {"model": "parts", "parts": [{"id": "top", "name": "Lid"}]}))
    model = load_model(folder, units="m")
    assert model.display_names == {"base": "base", "top": "Lid"}


def _hostile() -> dict[str, bytes]:
    valid = json.dumps(NAMED).encode()
    return {
        # valid JSON padded past the cap: refused by size, not parsed
        "huge": b" " * (MAX_PARTS_JSON_BYTES + 1) + valid,
        "not JSON": b"\x89PNG\r\n\x1a\n\x00\x00 not json {",
        "not UTF-8": b'{"parts": [{"id": "drawer", "name": "\xff\xfe"}]}',
        "truncated": valid[: len(valid) // 2],
        "deeply nested": b"[" * 200_000 + b"]" * 200_000,
        "a list": b'[{"id": "drawer", "name": "Drawer"}]',
        "parts not a list": b'{"parts": {"drawer": "Drawer"}}',
        "wrong types": json.dumps({"parts": [
            {"id": ["drawer"], "name": "Drawer"}, {"id": "cabinet", "name": 5},
            {"id": {"x": 1}, "node": 3, "name": None}, {"id": "drawer", "name": ["Drawer"]},
            "drawer", 3.5, [], True]}).encode(),
        "ids not in the model": json.dumps({"parts": [
            {"id": f"ghost_{k}", "node": f"ghost_{k}", "name": f"Ghost {k}"}
            for k in range(1000)]}).encode(),
        "names of spaces": json.dumps({"parts": [
            {"id": "drawer", "name": " \n\t\u200b "}, {"id": "cabinet", "name": ""}]}).encode(),
        "another model": json.dumps({**NAMED, "model": "wardrobe.glb"}).encode(),
        "huge integer": b'{"parts": [{"id": "drawer", "name": "D"}], "n": ' + b"9" * 5000
                        + b"}",
    }


@pytest.mark.parametrize("case", sorted(_hostile()))
def test_a_hostile_parts_json_falls_back_to_ids(tmp_path: Path, drawer_glb: bytes,
                                                case: str) -> None:
    model = load_model(_model_dir(tmp_path, drawer_glb, _hostile()[case]))
    assert model.ids == ["cabinet", "drawer"]
    assert model.display_names == {"cabinet": "cabinet", "drawer": "drawer"}
    assert model.notes, "the user is told why the names were not used"
    assert all("\n" not in n and len(n) < 300 for n in model.notes)


def test_a_parts_json_that_is_not_a_file_falls_back_to_ids(tmp_path: Path,
                                                           drawer_glb: bytes) -> None:
    path = _model_dir(tmp_path, drawer_glb, None)
    (tmp_path / "parts.json").mkdir()
    model = load_model(path)
    assert model.display_names == {"cabinet": "cabinet", "drawer": "drawer"}
    assert model.notes and "ignored" in model.notes[0]


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
        st.sampled_from(["id", "node", "name", "parts", "model", "x"]), kids, max_size=4),
    max_leaves=20)


@settings(max_examples=200, deadline=None)
@given(st.one_of(json_values.map(lambda v: json.dumps(v).encode()), st.binary(max_size=200)))
def test_the_parser_gives_bounded_names_or_a_parts_json_error(raw: bytes) -> None:
    try:
        names = parse_parts_names(raw)
    except PartsJsonError as exc:
        assert "\n" not in str(exc)
        return
    for e in names.entries:
        assert 0 < len(e.name) <= MAX_NAME_CHARS and e.name == e.name.strip()
        assert e.name.isprintable()
        assert e.id is not None or e.node is not None


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=2000))
def test_clean_names_are_one_printable_bounded_line(raw: str) -> None:
    name = clean_name(raw)
    if name is not None:
        assert 0 < len(name) <= MAX_NAME_CHARS and name.isprintable() and name == name.strip()
        assert "  " not in name


def test_step_titles_stay_within_the_manifest_limit() -> None:
    assert step_title(["Chassis"]) == "Attach Chassis"
    assert step_title(["Shell screw 1", "Shell screw 2", "Shell screw 3"]) == \
        "Attach 3 x Shell screw"
    assert step_title(["Shell", "Screw"], "subassembly-1") == "Attach subassembly-1 (Shell, Screw)"
    many = [f"Part number {k} with a long name" for k in range(40)]
    assert step_title(many).endswith("and 37 more")
    assert len(step_title(["x" * MAX_NAME_CHARS] * 3, "g" * 60)) <= MAX_TITLE_CHARS


def _run_plan(capsys: pytest.CaptureFixture[str], *args: str
              ) -> subprocess.CompletedProcess[str]:
    from player.cli import main

    capsys.readouterr()
    rc = main(["plan", *args])
    out = capsys.readouterr()
    return subprocess.CompletedProcess(args, rc, out.out, out.err)


def test_plan_tutorial_package_shows_display_names(tmp_path: Path, drawer_glb: bytes,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    glb = _model_dir(tmp_path, drawer_glb, json.dumps(NAMED))
    out = tmp_path / "drawer.smtut"
    res = _run_plan(capsys, str(glb), "--json", "--tutorial", str(out))
    assert res.returncode == 0, res.stderr
    assert "part names from parts.json" in res.stderr
    doc = json.loads(res.stdout)
    assert doc["parts"] == [{"id": "cabinet", "name": "Cabinet body"},
                            {"id": "drawer", "name": "Drawer (front)"}]
    assert doc["assembly_order"] == ["cabinet", "drawer"]  # ids where ids belong

    from player.package import open_package

    with open_package(out) as pkg:
        m = pkg.manifest
    assert [(p.id, p.name, p.node) for p in m.parts] == [
        ("cabinet", "Cabinet body", "cabinet"), ("drawer", "Drawer (front)", "drawer")]
    assert [s.title for s in m.steps] == ["Attach Cabinet body", "Attach Drawer (front)"]
    assert [s.parts for s in m.steps] == [("cabinet",), ("drawer",)]


def test_plan_with_a_broken_parts_json_still_plans_with_ids(
        tmp_path: Path, drawer_glb: bytes, capsys: pytest.CaptureFixture[str]) -> None:
    glb = _model_dir(tmp_path, drawer_glb, b"{not json")
    out = tmp_path / "drawer.smtut"
    res = _run_plan(capsys, str(glb), "--tutorial", str(out))
    assert res.returncode == 0, res.stderr
    assert "parts.json ignored (not JSON" in res.stderr
    from player.package import open_package

    with open_package(out) as pkg:
        assert [s.title for s in pkg.manifest.steps] == ["Attach cabinet", "Attach drawer"]
