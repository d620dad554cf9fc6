"""Step assembly helpers of the pipeline, on constructed inputs (fast)."""

from __future__ import annotations

import json

from extractor.pipeline.evaluate import kendall_tau
from extractor.pipeline.recovered import RecoveredStep, assemble_steps, merge_by_plan


def test_neighbours_of_one_plan_step_are_joined_in_order() -> None:
    steps = [RecoveredStep(("base",), (), (0, 0)), RecoveredStep(("shell",), (), (0, 50)),
             RecoveredStep(("screw_1",), ("screw_1",), (0, 50)),
             RecoveredStep(("screw_2",), ("screw_2",), (50, 80)),
             RecoveredStep(("wheel",), (), (80, 99))]
    plan = [("wheel",), ("shell", "screw_1", "screw_2"), ("base",)]
    got = merge_by_plan(steps, plan)
    assert [s.parts for s in got] == [("base",), ("shell", "screw_1", "screw_2"), ("wheel",)]
    assert got[1].inferred == ("screw_1", "screw_2")
    assert got[1].frames == (0, 80)


def test_parts_of_one_plan_step_apart_in_the_video_stay_apart() -> None:
    steps = [RecoveredStep(("a",), (), (0, 10)), RecoveredStep(("b",), (), (10, 20)),
             RecoveredStep(("c",), (), (20, 30))]
    got = merge_by_plan(steps, [("a", "c"), ("b",)])
    assert [s.parts for s in got] == [("a",), ("b",), ("c",)]


def test_removals_become_forward_steps_with_inferred_parts_after() -> None:
    # backward pass: block removed at frame 140 (the pin inferred just before it), cube at 93
    events = [("block", 140, [["pin"]]), ("cube", 93, [])]
    steps = assemble_steps(events, [["base"]], 258)
    assert [s.parts for s in steps] == [("base",), ("cube",), ("block",), ("pin",)]
    assert steps[3].inferred == ("pin",)
    assert steps[1].frames == (0, 94) and steps[2].frames == (94, 141)


def test_kendall_tau_counts_swaps() -> None:
    assert kendall_tau({"a": 0, "b": 1, "c": 2}, {"a": 0, "b": 1, "c": 2}) == 1.0
    assert kendall_tau({"a": 0, "b": 1}, {"a": 1, "b": 0}) == -1.0


def test_parts_never_seen_leaving_come_first_one_step_per_group() -> None:
    steps = assemble_steps([("cube", 93, [])], [["base"], ["axle_a", "axle_b"]], 258)
    assert [s.parts for s in steps] == [("base",), ("axle_a", "axle_b"), ("cube",)]


def test_parts_never_seen_leaving_go_where_the_authors_steps_put_them() -> None:
    # seen leaving (backwards): the shell at 900, the seats at 500, the chassis at 60; the
    # steering wheel (colours unchanged when it went) and a base placed before the video
    # began were never seen leaving
    order = {"base": 0, "chassis": 1, "seats": 2, "wheel": 3, "shell": 4, "spoiler": 5}
    events = [("shell", 900, []), ("seats", 500, []), ("chassis", 60, [])]
    steps = assemble_steps(events, [["base"], ["wheel"], ["spoiler"]], 1000, order=order)
    assert [s.parts for s in steps] == [("base",), ("chassis",), ("seats",), ("wheel",),
                                        ("shell",), ("spoiler",)]
    by = {s.parts[0]: s for s in steps}
    assert by["base"].frames == (0, 0)  # before the video began
    assert by["wheel"].frames == by["shell"].frames  # in the window it must have gone in
    assert by["spoiler"].frames[1] == 999
    assert all(not s.inferred for s in steps)
    # without the steps' order they come first, as before
    assert assemble_steps(events, [["wheel"]], 1000)[0].parts == ("wheel",)


def test_parts_on_the_table_cannot_leave_downwards(gl, tmp_path) -> None:
    from extractor.geometry.graph import build_graph
    from extractor.geometry.model import load_model
    from extractor.pipeline.regions import grounded_blockers
    from tests.pipeline.synth_small import make_small_model

    model = load_model(make_small_model(tmp_path / "small.glb"))
    graph = build_graph(model, ctx=gl)
    ids = list(model.ids)
    plain = {pid: [frozenset(graph.names(b)) for b in graph.dirs[i].blockers]
             for i, pid in enumerate(ids)}
    grounded = grounded_blockers(graph, ids, [p.mesh.vertices for p in model.parts])
    base = ids.index("base")
    vectors = graph.dirs[base].vectors
    down = [k for k, v in enumerate(vectors) if v[1] < -0.7]
    assert down and any(not plain["base"][k] for k in down)  # the graph lets it drop away
    kept = [plain["base"][k] for k, v in enumerate(vectors) if v[1] >= -0.7]
    assert grounded["base"] == kept  # on a table it cannot; the other directions stay
    assert grounded["cube"] == plain["cube"]  # parts above the table keep every direction


def test_step_groups_come_from_the_authors_parts_json_or_the_plan(tmp_path) -> None:
    from types import SimpleNamespace

    from extractor.pipeline.run import _step_groups

    model = tmp_path / "m.glb"
    model.write_bytes(b"")
    plan = SimpleNamespace(steps=[SimpleNamespace(parts=("a",)), SimpleNamespace(parts=("b",)),
                                  SimpleNamespace(parts=("c",))])
    ids = {"a", "b", "c"}
    assert _step_groups(model, plan, ids) == [("a",), ("b",), ("c",)]  # no parts.json
    stated = tmp_path / "parts.json"
    stated.write_text(json.dumps({"steps": [{"parts": ["a"]}, {"parts": ["b", "c"]}]}))
    assert _step_groups(model, plan, ids) == [("a",), ("b", "c")]
    stated.write_text(json.dumps({"steps": [{"parts": ["a", "b"]}]}))  # c missing: the plan
    assert _step_groups(model, plan, ids) == [("a",), ("b",), ("c",)]
    for bad in (b"{not json", b"[1, 2]", b"[" * 100_000, b" " * (5 * 1024 * 1024)):
        stated.write_bytes(bad)
        assert _step_groups(model, plan, ids) == [("a",), ("b",), ("c",)]
