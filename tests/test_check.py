"""The independent checker of spec section 3 on the spec examples (tests/data/spec), hand-made plans and the command line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from cavex.cli import app
from cavex.errors import InvalidPlan
from planner import MASTER, Plan, Problem, load_plan, load_problem
from planner.check import assert_valid, check_plan, holdings
from tests.datafiles import INVALID_PLANS, SPEC_EXAMPLES, spec_example


def example(name: str) -> tuple[Problem, Plan]:
    problem_file, plan_file = spec_example(name)
    return load_problem(problem_file), load_plan(plan_file)


def edited(plan: Plan, **changes: Any) -> Plan:
    """A copy of ``plan`` with top-level fields replaced, validated again like a file."""
    data = plan.dump()
    data.update(changes)
    return Plan.model_validate(data)


def renumbered(problem: Problem, plan: Plan) -> Plan:
    """The plan with its declared numbers set to the recomputed ones (isolates the other rules)."""
    r = check_plan(problem, plan)
    return edited(plan, cost=r.cost.model_dump(), reward=r.reward, objective=r.objective)


def rules(problem: Problem, plan: Plan) -> set[int]:
    return {v.rule for v in check_plan(problem, plan).violations}


# ------------------------------------------------------------------ examples
@pytest.mark.parametrize(
    ("name", "objective", "mobility", "communication", "reward"),
    [("fork-pre", 194.0, 6.0, 0.0, 200.0), ("fork-post", -2.03, 2.0, 0.03, 0.0)],
)
def test_example_plans_are_valid_with_recomputed_numbers(
    name: str, objective: float, mobility: float, communication: float, reward: float
) -> None:
    problem, plan = example(name)
    report = check_plan(problem, plan)
    assert report.valid, [str(v) for v in report.violations]
    assert report.violations == []
    assert report.objective == pytest.approx(objective, abs=1e-9)
    assert report.cost.mobility == pytest.approx(mobility, abs=1e-9)
    assert report.cost.communication == pytest.approx(communication, abs=1e-9)
    assert report.cost.total == pytest.approx(mobility + communication, abs=1e-9)
    assert report.reward == pytest.approx(reward, abs=1e-9)
    assert assert_valid(problem, plan).objective == pytest.approx(objective, abs=1e-9)


def test_numbers_are_recomputed_not_copied() -> None:
    problem, plan = example("fork-pre")
    wrong = edited(plan, cost={"mobility": 1.0, "communication": 1.0, "total": 2.0}, reward=5.0, objective=3.0)
    report = check_plan(problem, wrong)
    assert report.objective == pytest.approx(194.0)
    assert report.cost.total == pytest.approx(6.0)
    fields = {re.search(r"declared (\S+)", v.message).group(1) for v in report.violations}  # type: ignore[union-attr]
    assert fields == {"cost.mobility", "cost.communication", "cost.total", "reward", "objective"}
    assert report.rules == {8}


@pytest.mark.parametrize("path", INVALID_PLANS, ids=lambda p: p.name)
def test_invalid_examples_are_rejected_for_their_rule(path: Path) -> None:
    rule = int(re.match(r"rule(\d+)-", path.name).group(1))  # type: ignore[union-attr]
    problem = load_problem(SPEC_EXAMPLES / "fork-pre.problem.json")
    report = check_plan(problem, load_plan(path))
    assert not report.valid
    assert rule in {v.rule for v in report.violations}, [str(v) for v in report.violations]
    with pytest.raises(InvalidPlan) as err:
        assert_valid(problem, load_plan(path))
    assert err.value.violations == report.violations


@pytest.mark.parametrize(
    ("name", "violation"),
    [
        ("rule1-move-without-mobility-edge", (1, 0, ("r1",), ("0", "2"))),
        ("rule1-static-robot-moves", (1, 0, ("base",), ("0", "1"))),
        ("rule2-no-communication-edge", (2, 3, ("r1", "base"), ("3", "0"))),
        ("rule3-sends-label-not-held", (3, 2, ("r1", "r2"), ())),
        ("rule4-moves-before-holding-m", (4, 0, ("r2",), ("0", "1"))),
        ("rule8-declared-cost-wrong", (8, None, (), ())),
    ],
)
def test_invalid_examples_get_exactly_one_violation_naming_the_cause(name: str, violation: tuple) -> None:
    """One cause, one line: no follow-on rule 8 noise about the costs of a forbidden move or message."""
    problem = load_problem(SPEC_EXAMPLES / "fork-pre.problem.json")
    report = check_plan(problem, load_plan(SPEC_EXAMPLES / "invalid" / f"{name}.plan.json"))
    assert [(v.rule, v.t, v.robots, v.locations) for v in report.violations] == [violation]


# ----------------------------------------------------------------- holdings
def test_holdings_follow_relay_chains_and_masters() -> None:
    problem, plan = example("fork-post")
    h = holdings(problem, plan)
    assert len(h) == plan.horizon + 1
    assert h[0] == {"base": {"base", MASTER}, "r1": {"r1", MASTER}, "r2": {"r2", MASTER}}
    assert h[1]["r1"] == {"r1", "r2", MASTER}
    assert h[2]["base"] == {"base", "r1", "r2", MASTER}
    assert all(isinstance(v, frozenset) for step in h for v in step.values())


def line_problem(**extra: Any) -> Problem:
    """Locations 0-1-2-3 in a line; a static base at 0 and robots a, b, c."""
    data: dict[str, Any] = {
        "format": "cavex-problem/1",
        "name": "line",
        "network": {
            "locations": [{"id": str(i)} for i in range(4)],
            "mobility_edges": [{"u": "0", "v": "1"}, {"u": "1", "v": "2", "cost": 2.0}, {"u": "2", "v": "3"}],
            "communication_edges": [{"u": "0", "v": "1", "cost": 0.5}, {"u": "1", "v": "2", "cost": 0.25, "oneway": True}],
        },
        "robots": [
            {"id": "base", "start": "0", "static": True, "explorer": False},
            {"id": "a", "start": "0"},
            {"id": "b", "start": "0"},
            {"id": "c", "start": "2"},
        ],
        "masters": ["base"],
        "same_location_comm_cost": 0.125,
        "horizon": 2,
    }
    data.update(extra)
    return Problem.model_validate(data)


def line_plan(trajectories: dict[str, list[str]], communications: list[dict[str, Any]], horizon: int = 2) -> Plan:
    return Plan.model_validate(
        {
            "format": "cavex-plan/1",
            "horizon": horizon,
            "trajectories": trajectories,
            "communications": communications,
            "cost": {"mobility": 0, "communication": 0, "total": 0},
            "reward": 0,
            "objective": 0,
        }
    )


STILL = {"base": ["0", "0", "0"], "a": ["0", "0", "0"], "b": ["0", "0", "0"], "c": ["2", "2", "2"]}


def msg(t: int, a: str, b: str, info: str) -> dict[str, Any]:
    return {"t": t, "from": a, "to": b, "info": info}


def test_relay_chain_listed_out_of_order_is_processed_in_dependency_order() -> None:
    problem = line_problem()
    plan = line_plan(STILL, [msg(0, "a", "b", MASTER), msg(0, "base", "a", MASTER)])
    h = holdings(problem, plan)
    assert MASTER in h[0]["b"] and MASTER in h[0]["a"]
    report = check_plan(problem, renumbered(problem, plan))
    assert report.valid, [str(v) for v in report.violations]
    assert report.cost.communication == pytest.approx(0.25)


def test_sender_without_the_label_delivers_nothing() -> None:
    problem = line_problem()
    plan = line_plan(STILL, [msg(1, "a", "b", "c")])
    assert "c" not in holdings(problem, plan)[2]["b"]


def test_cycle_within_a_step_is_rule_3() -> None:
    problem = line_problem()
    plan = line_plan(STILL, [msg(0, "base", "a", MASTER), msg(0, "a", "b", MASTER), msg(0, "b", "a", MASTER)])
    report = check_plan(problem, renumbered(problem, plan))
    assert report.rules == {3}
    [v] = report.violations
    assert "cycle" in v.message and v.t == 0 and set(v.robots) == {"a", "b"}


def test_communication_costs_follow_edges_and_direction() -> None:
    problem = line_problem()
    traj = {"base": ["0", "0", "0"], "a": ["0", "1", "1"], "b": ["0", "0", "0"], "c": ["2", "2", "2"]}
    sends = [msg(0, "base", "a", MASTER), msg(1, "a", "base", "a"), msg(1, "a", "c", "a")]
    report = check_plan(problem, renumbered(problem, line_plan(traj, sends)))
    assert report.valid, [str(v) for v in report.violations]
    assert report.cost.communication == pytest.approx(0.125 + 0.5 + 0.25)
    assert report.cost.mobility == pytest.approx(1.0)
    # the edge 1 -> 2 is one-way: c cannot answer a
    back = line_plan(traj, [*sends, msg(1, "c", "a", "c")])
    report = check_plan(problem, back)
    assert [(v.rule, v.robots, v.locations) for v in report.violations if v.rule == 2] == [(2, ("c", "a"), ("2", "1"))]


def test_structural_problems_are_reported() -> None:
    problem = line_problem()
    traj = {"base": ["0", "0", "0"], "a": ["0", "9", "0"], "ghost": ["0", "0", "0"], "c": ["2", "2", "2"]}
    sends = [msg(0, "base", "nobody", MASTER), msg(0, "base", "a", "x"), msg(0, "base", "base", MASTER)]
    report = check_plan(problem, line_plan(traj, sends, horizon=2))
    text = [str(v) for v in report.violations]
    by_rule = {r: [v.message for v in report.violations if v.rule == r] for r in report.rules}
    assert any("no trajectory for robot 'b'" in m for m in by_rule[1]), text
    assert any("unknown robot 'ghost'" in m for m in by_rule[1]), text
    assert any("unknown location(s) '9'" in m for m in by_rule[1]), text
    assert any("unknown robot(s) 'nobody'" in m for m in by_rule[3]), text
    assert any("label 'x' is neither a robot id nor 'm'" in m for m in by_rule[3]), text
    assert any("cannot send to itself" in m for m in by_rule[2]), text


def test_horizon_must_match_a_fixed_problem_horizon_but_not_auto() -> None:
    plan = line_plan({k: v[:2] for k, v in STILL.items()}, [], horizon=1)
    fixed = check_plan(line_problem(), plan)
    assert [v.rule for v in fixed.violations] == [1]
    assert "plan horizon 1 differs from the problem's horizon 2" in fixed.violations[0].message
    assert check_plan(line_problem(horizon="auto"), plan).valid


def test_start_and_final_positions_are_rule_1() -> None:
    problem = line_problem(final_positions={"a": "1"})
    traj = {**STILL, "b": ["1", "1", "1"]}
    report = check_plan(problem, line_plan(traj, []))
    found = {(v.rule, v.robots, v.t) for v in report.violations}
    assert found == {(1, ("b",), 0), (1, ("a",), 2)}


def test_robot_without_m_is_reported_once_per_move_and_send() -> None:
    problem = line_problem()
    traj = {**STILL, "a": ["0", "1", "2"]}
    report = check_plan(problem, renumbered(problem, line_plan(traj, [msg(0, "a", "b", "a"), msg(1, "a", "base", "a")])))
    assert report.rules == {4}
    assert sorted((v.t, v.locations) for v in report.violations) == [(0, ()), (0, ("0", "1")), (1, ()), (1, ("1", "2"))]


def test_no_masters_means_no_consistency_rule() -> None:
    problem = line_problem(masters=[])
    traj = {**STILL, "a": ["0", "1", "2"]}
    report = check_plan(problem, renumbered(problem, line_plan(traj, [msg(0, "a", "b", "a")])))
    assert report.valid, [str(v) for v in report.violations]
    assert MASTER not in holdings(problem, line_plan(traj, []))[2]["a"]


def test_connectivity_needs_every_source_label_at_every_sink() -> None:
    problem = line_problem(masters=[], connectivity=[{"src": ["a", "b"], "snk": ["base", "a"]}])
    plan = line_plan(STILL, [msg(2, "a", "base", "a")])
    report = check_plan(problem, renumbered(problem, plan))
    assert report.rules == {5}
    assert sorted((v.robots, v.t) for v in report.violations) == [(("a", "b"), 2), (("base", "b"), 2)]


def test_frontier_reward_decays_and_needs_m_at_T() -> None:
    frontiers = [{"location": "1", "reward": 10.0, "decay": 0.5}]
    problem = line_problem(frontiers=frontiers)
    traj = {**STILL, "a": ["0", "1", "1"], "b": ["0", "1", "1"]}
    both = line_plan(traj, [msg(0, "base", "a", MASTER), msg(0, "base", "b", MASTER)])
    assert check_plan(problem, both).reward == pytest.approx(15.0)
    # without m at T the robot does not count (and it broke rule 4 by moving)
    late = check_plan(problem, line_plan(traj, [msg(0, "base", "a", MASTER)]))
    assert late.reward == pytest.approx(10.0)
    # a non-explorer never counts
    lazy = line_problem(frontiers=frontiers, masters=[], robots=[
        {"id": "base", "start": "0", "static": True, "explorer": False},
        {"id": "a", "start": "0", "explorer": False},
        {"id": "b", "start": "0"},
        {"id": "c", "start": "2"},
    ])
    assert check_plan(lazy, line_plan(traj, [])).reward == pytest.approx(10.0)


def test_collision_location_sharing_allows_those_that_never_left() -> None:
    collision = {"robots": ["a", "b", "c"], "locations": ["0", "2"]}
    problem = line_problem(masters=[], collision=collision)
    # a and b start together at 0 and stay: allowed (n0 = 2)
    assert check_plan(problem, renumbered(problem, line_plan(STILL, []))).valid
    # a leaves 0 and comes back while b stayed: n = 2 > max(1, n0 = 1)
    plan = line_plan({**STILL, "a": ["0", "1", "0"]}, [])
    report = check_plan(problem, renumbered(problem, plan))
    assert [(v.rule, v.t, v.robots, v.locations) for v in report.violations] == [(7, 2, ("a", "b"), ("0",))]


def test_collision_crossing_the_same_edge_in_either_direction() -> None:
    collision = {"robots": ["a", "c"], "locations": ["2"]}
    problem = line_problem(masters=[], collision=collision, horizon=1)
    swap = line_plan({"base": ["0", "0"], "a": ["0", "1"], "b": ["0", "0"], "c": ["2", "2"]}, [], horizon=1)
    assert check_plan(problem, renumbered(problem, swap)).valid
    problem = line_problem(masters=[], collision=collision, horizon=2)
    cross = line_plan({**STILL, "a": ["0", "1", "2"], "c": ["2", "2", "1"]}, [])
    report = check_plan(problem, renumbered(problem, cross))
    assert [(v.rule, v.t, v.robots, v.locations) for v in report.violations] == [(7, 1, ("a", "c"), ("1", "2"))]
    # the same crossing away from the collision locations is fine
    free = line_problem(masters=[], collision={"robots": ["a", "c"], "locations": ["3"]}, horizon=2)
    assert check_plan(free, renumbered(free, cross)).valid


def test_collision_runs_are_reported_once() -> None:
    collision = {"robots": ["a", "b"], "locations": ["1"]}
    problem = line_problem(masters=[], collision=collision, horizon=3)
    traj = {"base": ["0"] * 4, "a": ["0", "1", "1", "1"], "b": ["0", "1", "1", "1"], "c": ["2"] * 4}
    report = check_plan(problem, renumbered(problem, line_plan(traj, [], horizon=3)))
    sharing = [v for v in report.violations if "share" in v.message]
    assert len(sharing) == 1 and "t=1..3" in sharing[0].message
    assert report.rules == {7}


def test_tolerance_of_rule_8() -> None:
    problem = line_problem(masters=[])
    traj = {**STILL, "a": ["0", "1", "2"]}
    plan = renumbered(problem, line_plan(traj, []))
    assert plan.cost.total == pytest.approx(3.0)
    assert check_plan(problem, edited(plan, cost={"mobility": 3.000001, "communication": 1e-10, "total": 3.0000005})).valid
    assert check_plan(problem, edited(plan, cost={"mobility": 3.00001, "communication": 0, "total": 3.0})).rules == {8}
    assert check_plan(problem, edited(plan, cost={"mobility": 3.0, "communication": 1e-8, "total": 3.0})).rules == {8}


# ------------------------------------------------------------ command line
def test_cli_check_accepts_a_valid_plan() -> None:
    result = CliRunner().invoke(
        app, ["check", str(SPEC_EXAMPLES / "fork-post.problem.json"), str(SPEC_EXAMPLES / "fork-post.plan.json")]
    )
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("valid:") and "objective -2.03" in lines[0]


def test_cli_check_prints_the_violation_and_exits_1() -> None:
    result = CliRunner().invoke(
        app,
        [
            "check",
            str(SPEC_EXAMPLES / "fork-pre.problem.json"),
            str(SPEC_EXAMPLES / "invalid" / "rule8-declared-cost-wrong.plan.json"),
        ],
    )
    assert result.exit_code == 1
    assert result.stdout.strip().splitlines() == ["rule 8: declared cost.total 5 differs from the recomputed 6"]


def test_cli_check_several_violations_one_line_each(tmp_path: Path) -> None:
    problem, plan = example("fork-pre")
    data = plan.dump()
    data["trajectories"]["base"] = ["0", "1", "1", "1"]
    data["communications"].append({"t": 3, "from": "r1", "to": "r2", "info": "base"})
    bad = tmp_path / "bad.plan.json"
    bad.write_text(json.dumps(data))
    result = CliRunner().invoke(app, ["check", str(SPEC_EXAMPLES / "fork-pre.problem.json"), str(bad)])
    assert result.exit_code == 1
    lines = result.stdout.strip().splitlines()
    expected = [str(v) for v in check_plan(problem, Plan.model_validate(data)).violations]
    assert lines == expected
    assert [line.split()[1] for line in lines] == ["1", "2", "3"]


def test_cavex_check_as_a_real_process() -> None:
    exe = Path(sys.executable).with_name("cavex")
    if not exe.exists():
        pytest.skip(f"no cavex console script beside {sys.executable}")
    ok = subprocess.run(
        [str(exe), "check", str(SPEC_EXAMPLES / "fork-pre.problem.json"), str(SPEC_EXAMPLES / "fork-pre.plan.json")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == "valid: cost 6 (mobility 6, communication 0), reward 200, objective 194"
    bad = subprocess.run(
        [
            str(exe),
            "check",
            str(SPEC_EXAMPLES / "fork-pre.problem.json"),
            str(SPEC_EXAMPLES / "invalid" / "rule4-moves-before-holding-m.plan.json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 1
    assert bad.stdout.startswith("rule 4 t=0 robots r2")
    assert "Traceback" not in bad.stdout + bad.stderr


def test_cli_check_summary_stays_on_one_line_with_long_numbers(tmp_path: Path) -> None:
    data = json.loads((SPEC_EXAMPLES / "fork-pre.problem.json").read_text())
    for f in data["frontiers"]:
        f["reward"] = 123456.789
    data["network"]["mobility_edges"][0]["cost"] = 1.23456789
    problem_file = tmp_path / "p.json"
    problem_file.write_text(json.dumps(data))
    plan = renumbered(Problem.model_validate(data), load_plan(SPEC_EXAMPLES / "fork-pre.plan.json"))
    plan_file = tmp_path / "q.json"
    plan_file.write_text(json.dumps(plan.dump()))
    result = CliRunner().invoke(app, ["check", str(problem_file), str(plan_file)])
    assert result.exit_code == 0, result.output
    assert result.output.count("\n") == 1 and result.output.startswith("valid: cost 6.46914")
