"""Loading problem and plan files: every format error names its field path, never a traceback."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError
from typer.testing import CliRunner

from cavex.cli import app
from cavex.errors import CavexError, InvalidInput
from planner import MASTER, Plan, Problem
from planner.check import check_plan
from planner.files import dump_model, load_plan, load_problem, write_json

PROBLEM: dict[str, Any] = {
    "format": "cavex-problem/1",
    "name": "tunnel",
    "network": {
        "locations": [{"id": "0", "xy": [0.0, 0.0]}, {"id": "1"}, {"id": "2"}, {"id": "3"}],
        "mobility_edges": [
            {"u": "0", "v": "1"},
            {"u": "1", "v": "2"},
            {"u": "2", "v": "3"},
            {"u": "1", "v": "3", "oneway": True},
        ],
        "communication_edges": [{"u": "0", "v": "2", "cost": 0.5}],
    },
    "robots": [{"id": "base", "start": "0", "static": True, "explorer": False}, {"id": "r1", "start": "0"}],
    "masters": ["base"],
    "frontiers": [{"location": "3", "reward": 10.0, "decay": 0.5}],
    "connectivity": [{"src": ["r1"], "snk": ["base"]}],
    "horizon": 2,
}
PLAN: dict[str, Any] = {
    "format": "cavex-plan/1",
    "problem": "tunnel",
    "horizon": 2,
    "trajectories": {"base": ["0", "0", "0"], "r1": ["0", "1", "2"]},
    "communications": [{"t": 0, "from": "base", "to": "r1", "info": "m"}, {"t": 2, "from": "r1", "to": "base", "info": "r1"}],
    "cost": {"mobility": 2.0, "communication": 0.5, "total": 2.5},
    "reward": 0.0,
    "objective": -2.5,
}


def write(tmp_path: Path, data: Any, name: str = "file.json") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data), encoding="utf-8")
    return path


def broken(base: dict[str, Any], change: Callable[[dict[str, Any]], Any]) -> dict[str, Any]:
    data = copy.deepcopy(base)
    change(data)
    return data


def errors_of(loader: Callable[[Path], Any], path: Path) -> list[tuple[str, str]]:
    with pytest.raises(InvalidInput) as err:
        loader(path)
    assert err.value.source == str(path)
    assert err.value.exit_code == 2
    return [(e.path, e.message) for e in err.value.errors]


def test_good_files_load_and_round_trip(tmp_path: Path) -> None:
    problem = load_problem(write(tmp_path, PROBLEM, "p.json"))
    assert problem.robot_ids == ["base", "r1"]
    assert problem.by_id["r1"].explores and not problem.by_id["base"].explores
    assert problem.network.mobility.has_edge("1", "3") and not problem.network.mobility.has_edge("3", "1")
    assert problem.network.communication["2"]["0"]["cost"] == 0.5
    assert problem.network.mobility["0"]["1"]["cost"] == 1.0  # default
    assert problem.labels == [MASTER, "r1"]
    plan = load_plan(write(tmp_path, PLAN, "q.json"))
    assert plan.communications[0].sender == "base" and plan.communications[0].receiver == "r1"
    out = tmp_path / "out" / "q.json"
    write_json(out, plan)
    assert json.loads(out.read_text()) == dump_model(plan)
    assert load_plan(out) == plan
    assert "from" in dump_model(plan)["communications"][0]
    assert check_plan(problem, plan).valid


@pytest.mark.parametrize(
    ("change", "path", "message"),
    [
        (lambda d: d["network"]["mobility_edges"][3].update(v="9"), "network.mobility_edges[3].v", "unknown location '9'"),
        (lambda d: d["robots"].append({"id": "r1", "start": "1"}), "robots[2].id", "duplicate robot id 'r1'"),
        (lambda d: d["robots"].append({"id": "m", "start": "1"}), "robots[2].id", "'m' is reserved"),
        (
            lambda d: d["network"]["mobility_edges"].append({"u": "2", "v": "2"}),
            "network.mobility_edges[4]",
            "self-loop at location '2'",
        ),
        (
            lambda d: d["network"]["communication_edges"][0].update(cost=-0.5),
            "network.communication_edges[0].cost",
            "greater than or equal to 0",
        ),
        (
            lambda d: d["network"]["mobility_edges"].append({"u": "1", "v": "0"}),
            "network.mobility_edges[4]",
            "duplicate edge '1'->'0'",
        ),
        (lambda d: d.update(colour="red"), "colour", "unknown key"),
        (lambda d: d["robots"][1].update(id="r 1"), "robots[1].id", "should match pattern"),
        (lambda d: d["network"]["locations"][1].update(id="x" * 65), "network.locations[1].id", "should match pattern"),
        (lambda d: d["robots"][1].update(start="7"), "robots[1].start", "unknown location '7'"),
        (lambda d: d.update(masters=["ghost"]), "masters[0]", "unknown robot 'ghost'"),
        (lambda d: d["connectivity"][0]["snk"].append("nobody"), "connectivity[0].snk[1]", "unknown robot 'nobody'"),
        (lambda d: d["frontiers"][0].update(decay=0), "frontiers[0].decay", "greater than 0"),
        (lambda d: d.update(horizon=-1), "horizon", "horizon must be a whole number >= 0"),
        (lambda d: d.pop("robots"), "robots", "required field is missing"),
        (lambda d: d.update(format="cavex-problem/2"), "format", "cavex-problem/1"),
    ],
)
def test_problem_errors_name_the_field(tmp_path: Path, change: Callable[[dict], Any], path: str, message: str) -> None:
    errors = errors_of(load_problem, write(tmp_path, broken(PROBLEM, change)))
    assert any(p == path and message in m for p, m in errors), errors


def test_every_bad_field_is_reported_at_once(tmp_path: Path) -> None:
    def change(d: dict[str, Any]) -> None:
        d["robots"][1]["start"] = "7"
        d["masters"] = ["ghost"]
        d["final_positions"] = {"r1": "8"}

    paths = {p for p, _ in errors_of(load_problem, write(tmp_path, broken(PROBLEM, change)))}
    assert {"robots[1].start", "masters[0]", "final_positions.r1"} <= paths


def test_bad_json_names_line_and_column(tmp_path: Path) -> None:
    errors = errors_of(load_problem, write(tmp_path, '{"format": "cavex-problem/1",\n  "name": }'))
    [(path, message)] = errors
    assert path == "line 2 column 11" and message.startswith("not JSON")


def test_missing_file(tmp_path: Path) -> None:
    assert errors_of(load_problem, tmp_path / "nowhere.json") == [("", "file not found")]
    assert errors_of(load_plan, tmp_path / "nowhere.json") == [("", "file not found")]


def test_error_message_names_file_and_field(tmp_path: Path) -> None:
    path = write(tmp_path, broken(PROBLEM, lambda d: d["network"]["mobility_edges"][3].update(v="9")))
    with pytest.raises(CavexError) as err:
        load_problem(path)
    assert str(path) in str(err.value) and "network.mobility_edges[3].v: unknown location '9'" in str(err.value)


@pytest.mark.parametrize(
    ("change", "path", "message"),
    [
        (lambda d: d["trajectories"]["r1"].pop(), "trajectories.r1", "has 2 positions, horizon 2 needs 3"),
        (lambda d: d["communications"][1].update(t=3), "communications[1].t", "after the horizon 2"),
        (lambda d: d["communications"][0].pop("from"), "communications[0].from", "required field is missing"),
        (lambda d: d["communications"][0].update(info="not a label"), "communications[0].info", "should match pattern"),
        (lambda d: d.update(extra=1), "extra", "unknown key"),
        (lambda d: d["cost"].pop("total"), "cost.total", "required field is missing"),
        (lambda d: d.update(horizon=-2), "horizon", "greater than or equal to 0"),
    ],
)
def test_plan_errors_name_the_field(tmp_path: Path, change: Callable[[dict], Any], path: str, message: str) -> None:
    errors = errors_of(load_plan, write(tmp_path, broken(PLAN, change)))
    assert any(p == path and message in m for p, m in errors), errors


def test_models_are_immutable() -> None:
    problem = Problem.model_validate(PROBLEM)
    with pytest.raises(ValidationError, match="frozen_instance"):
        problem.horizon = 3  # type: ignore[misc]
    assert problem.with_horizon(5).horizon == 5 and problem.horizon == 2
    assert Plan.model_validate(PLAN).at("r1", 2) == "2"


# ----------------------------------------------------------- command line
def test_cli_check_on_a_malformed_problem_exits_2_with_the_path(tmp_path: Path) -> None:
    problem = write(tmp_path, broken(PROBLEM, lambda d: d["network"]["mobility_edges"][3].update(v="9")), "p.json")
    plan = write(tmp_path, PLAN, "q.json")
    result = CliRunner().invoke(app, ["check", str(problem), str(plan)])
    assert result.exit_code == 2, result.output
    assert "network.mobility_edges[3].v" in result.output and "unknown location '9'" in result.output
    assert "Traceback" not in result.output
    assert not isinstance(result.exception, CavexError)  # it was turned into an exit status


def test_cli_error_text_is_printed_literally_not_as_markup(tmp_path: Path) -> None:
    """Keys from the user's file may look like rich markup; they must neither vanish nor crash the printer."""
    problem = write(tmp_path, {**PROBLEM, "[/x]": 1, "[red]": 2}, "p.json")
    result = CliRunner().invoke(app, ["check", str(problem), str(write(tmp_path, PLAN, "q.json"))])
    assert result.exit_code == 2, result.output
    assert "[/x]: unknown key" in result.output and "[red]: unknown key" in result.output
    assert "Traceback" not in result.output


def test_cli_check_on_bad_json_and_missing_files_exits_2(tmp_path: Path) -> None:
    plan = write(tmp_path, PLAN, "q.json")
    bad = write(tmp_path, "{", "p.json")
    for args in (["check", str(bad), str(plan)], ["check", str(tmp_path / "none.json"), str(plan)]):
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, result.output
        assert "Traceback" not in result.output
    assert "file not found" in result.output


def test_cli_check_a_plan_file_that_breaks_its_format_exits_2(tmp_path: Path) -> None:
    problem = write(tmp_path, PROBLEM, "p.json")
    plan = write(tmp_path, broken(PLAN, lambda d: d["trajectories"]["r1"].pop()), "q.json")
    result = CliRunner().invoke(app, ["check", str(problem), str(plan)])
    assert result.exit_code == 2
    assert "trajectories.r1" in result.output and "Traceback" not in result.output


@pytest.mark.parametrize("name", ["problem", "plan"])
def test_cli_schema_prints_a_json_schema(name: str) -> None:
    result = CliRunner().invoke(app, ["schema", name])
    assert result.exit_code == 0, result.output
    schema = json.loads(result.stdout)
    assert schema["type"] == "object" and "properties" in schema
    assert "format" in schema["properties"]
    if name == "plan":
        comm = schema["$defs"]["Communication"]["properties"]
        assert {"from", "to", "info", "t"} <= set(comm)
    else:
        assert {"network", "robots", "horizon"} <= set(schema["required"])
