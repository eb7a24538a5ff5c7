"""The MILP's optimum equals an exhaustive search's on many seeded random tiny problems.

The reference (:mod:`bruteforce`) searches the plans of spec section 3 directly
and shares no code with the MILP. It is first checked on hand-worked problems
whose optimum is known, then on the spec examples, and every plan it returns
must pass the independent checker. Then, for every seed, the MILP and the
reference must agree: both infeasible, or equal objectives (within 1e-6,
relative to the size of the objective) with both plans valid.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import pytest

from bruteforce import SearchTooLarge, best_plan
from cavex.errors import InfeasibleProblem
from planner import check, milp
from planner.files import dump_model, load_problem
from planner.plan import Plan
from planner.problem import Problem
from planner.validation import parse_model
from random_problems import random_problem
from tests.datafiles import spec_example

SEEDS = range(300)
"""Seeds of the HiGHS comparison."""
CBC_SEEDS = range(1000, 1030)
"""Seeds of the smaller CBC comparison."""
REDRAW = 1_000_000
"""A seed whose problem is too large for the reference is replaced by seed + k * REDRAW."""
MAX_REDRAW_FRACTION = 0.1


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-6 * max(1.0, abs(b))


def _problem(**parts: Any) -> Problem:
    """A hand-written problem: ``locations`` (ids), ``mobility``/``communication`` ((u, v, cost[, oneway])) and the rest."""
    locations = parts.pop("locations")
    mobility = parts.pop("mobility")
    communication = parts.pop("communication", [])

    def edges(rows: list[tuple]) -> list[dict[str, Any]]:
        return [{"u": u, "v": v, "cost": c, **({"oneway": True} if rest else {})} for u, v, c, *rest in rows]

    data = {
        "format": "cavex-problem/1",
        "name": "hand",
        "network": {
            "locations": [{"id": s} for s in locations],
            "mobility_edges": edges(mobility),
            "communication_edges": edges(communication),
        },
        **parts,
    }
    return parse_model(Problem, data, "hand-written problem")


def _show(plan: Plan | None) -> str:
    return "None" if plan is None else json.dumps(dump_model(plan))


# ---------------------------------------------------------------- hand-worked optima of the reference
CHAIN = dict(locations=["0", "1", "2"], mobility=[("0", "1", 1.0), ("1", "2", 1.0)])
BASE = {"id": "base", "start": "0", "static": True, "explorer": False}

HAND_WORKED = {
    # base hands m to r1 at t=0 (same location, free), r1 drives 0 -> 2: 10 - 2
    "master-chain": (
        _problem(**CHAIN, robots=[BASE, {"id": "r1", "start": "0"}], masters=["base"],
                 frontiers=[{"location": "2", "reward": 10.0, "decay": 1.0}], horizon=2),
        8.0,
    ),
    # one step is too short to reach the frontier: doing nothing is optimal
    "master-chain-short": (
        _problem(**CHAIN, robots=[BASE, {"id": "r1", "start": "0"}], masters=["base"],
                 frontiers=[{"location": "2", "reward": 10.0, "decay": 1.0}], horizon=1),
        0.0,
    ),
    # r1 stands on the frontier but counts only with m; base -> r2 -> r1 in one step: 10 - 0.02
    "relay-chain-one-step": (
        _problem(**CHAIN, communication=[("0", "1", 0.01), ("1", "2", 0.01)],
                 robots=[BASE, {"id": "r2", "start": "1", "explorer": False}, {"id": "r1", "start": "2"}],
                 masters=["base"], frontiers=[{"location": "2", "reward": 10.0, "decay": 1.0}], horizon=0),
        9.98,
    ),
    # without the relay, r1 never gets m
    "no-relay": (
        _problem(**CHAIN, communication=[("0", "1", 0.01), ("1", "2", 0.01)],
                 robots=[BASE, {"id": "r1", "start": "2"}],
                 masters=["base"], frontiers=[{"location": "2", "reward": 10.0, "decay": 1.0}], horizon=0),
        0.0,
    ),
    # two explorers, decay 0.4: 100 + 40 - 2
    "two-explorers-decay": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)],
                 robots=[{"id": "a", "start": "0"}, {"id": "b", "start": "0"}],
                 frontiers=[{"location": "1", "reward": 100.0, "decay": 0.4}], horizon=1),
        138.0,
    ),
    # the second explorer would earn 0.5 for a move costing 1: only one goes
    "second-explorer-not-worth-it": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)],
                 robots=[{"id": "a", "start": "0"}, {"id": "b", "start": "0"}],
                 frontiers=[{"location": "1", "reward": 10.0, "decay": 0.05}], horizon=1),
        9.0,
    ),
    # a collision location admits one arriving robot
    "collision-one-arrives": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)],
                 robots=[{"id": "a", "start": "0"}, {"id": "b", "start": "0"}],
                 frontiers=[{"location": "1", "reward": 100.0, "decay": 1.0}],
                 collision={"robots": ["a", "b"], "locations": ["1"]}, horizon=1),
        99.0,
    ),
    # robots that start together on a collision location may stay together
    "collision-start-together": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)],
                 robots=[{"id": "a", "start": "1"}, {"id": "b", "start": "1"}],
                 frontiers=[{"location": "1", "reward": 100.0, "decay": 1.0}],
                 collision={"robots": ["a", "b"], "locations": ["1"]}, horizon=2),
        200.0,
    ),
    # swapping across an edge that touches a collision location needs a detour in time: 2 steps
    "collision-swap": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)],
                 robots=[{"id": "a", "start": "0"}, {"id": "b", "start": "1"}],
                 final_positions={"a": "1", "b": "0"},
                 collision={"robots": ["a", "b"], "locations": ["1"]}, horizon=2),
        -2.0,
    ),
    "collision-swap-too-fast": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)],
                 robots=[{"id": "a", "start": "0"}, {"id": "b", "start": "1"}],
                 final_positions={"a": "1", "b": "0"},
                 collision={"robots": ["a", "b"], "locations": ["1"]}, horizon=1),
        None,
    ),
    # a static robot cannot reach its final position
    "static-final-position": (
        _problem(**CHAIN, robots=[BASE, {"id": "r1", "start": "0"}], final_positions={"base": "1"}, horizon=3),
        None,
    ),
    # a oneway communication edge towards the base carries r1's data, one away from it does not
    "oneway-comm-right-way": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)], communication=[("1", "0", 0.05, True)],
                 robots=[BASE, {"id": "r1", "start": "1"}], connectivity=[{"src": ["r1"], "snk": ["base"]}],
                 horizon=0),
        -0.05,
    ),
    # m crosses a oneway edge away from its only source (the base), then r1 drives to the frontier
    "oneway-comm-carries-m": (
        _problem(**CHAIN, communication=[("0", "1", 0.07, True)],
                 robots=[BASE, {"id": "r1", "start": "1"}], masters=["base"],
                 frontiers=[{"location": "2", "reward": 10.0, "decay": 1.0}], horizon=1),
        8.93,
    ),
    "oneway-comm-wrong-way": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)], communication=[("0", "1", 0.05, True)],
                 robots=[BASE, {"id": "r1", "start": "1"}], connectivity=[{"src": ["r1"], "snk": ["base"]}],
                 horizon=0),
        None,
    ),
    # rule 4: r1 holds its data but not m, so it may not send it; base relays m first (same step)
    "send-needs-m": (
        _problem(locations=["0", "1"], mobility=[("0", "1", 1.0)], communication=[("0", "1", 0.03)],
                 robots=[BASE, {"id": "r1", "start": "1"}], masters=["base"],
                 connectivity=[{"src": ["r1"], "snk": ["base"]}], horizon=0),
        -0.06,
    ),
    # r1 must drive its data home: it needs m before it moves (m from base over the edge, 0.03)
    "carry-data-home": (
        _problem(**CHAIN, communication=[("0", "1", 0.03)],
                 robots=[BASE, {"id": "r1", "start": "2"}], masters=["base"],
                 connectivity=[{"src": ["r1"], "snk": ["base"]}], horizon=3),
        None,
    ),
    # q at 1 can talk to r1 at 2 but not back: r1 gets m at t=0, drives to 1 and reports at t=1
    "carry-data-home-relay": (
        _problem(**CHAIN, communication=[("0", "1", 0.03), ("1", "2", 0.02, True)],
                 robots=[BASE, {"id": "q", "start": "1", "static": True}, {"id": "r1", "start": "2"}],
                 masters=["q"], connectivity=[{"src": ["r1"], "snk": ["base"]}], horizon=1),
        -1.0 - 0.02 - 0.03,
    ),
}


@pytest.mark.parametrize("name", sorted(HAND_WORKED))
def test_reference_hand_worked(name: str) -> None:
    problem, expected = HAND_WORKED[name]
    plan = best_plan(problem)
    if expected is None:
        assert plan is None, f"{name}: expected no valid plan, got {_show(plan)}"
        return
    assert plan is not None, f"{name}: expected objective {expected}, got no plan"
    assert _close(plan.objective, expected), f"{name}: objective {plan.objective} != {expected}\n{_show(plan)}"
    assert _close(plan.reward - plan.cost.total, plan.objective)


@pytest.mark.parametrize("name", sorted(n for n, (_, objective) in HAND_WORKED.items() if objective is not None))
def test_reference_hand_worked_plans_pass_checker(name: str) -> None:
    problem, expected = HAND_WORKED[name]
    plan = best_plan(problem)
    report = check.check_plan(problem, plan)
    assert report.valid, f"{name}: {report.violations}\n{_show(plan)}"
    assert _close(report.objective, expected)


@pytest.mark.parametrize("name", sorted(HAND_WORKED))
def test_milp_hand_worked(name: str) -> None:
    problem, expected = HAND_WORKED[name]
    if expected is None:
        with pytest.raises(InfeasibleProblem):
            milp.solve(problem)
        return
    plan = milp.solve(problem)
    report = check.check_plan(problem, plan)
    assert report.valid, f"{name}: {report.violations}\n{_show(plan)}"
    assert _close(report.objective, expected), f"{name}: MILP objective {report.objective} != {expected}\n{_show(plan)}"


def test_reference_gives_up_beyond_its_bound() -> None:
    problem, _ = HAND_WORKED["two-explorers-decay"]
    with pytest.raises(SearchTooLarge):
        best_plan(problem, max_states=1)


# ---------------------------------------------------------------- the spec examples
@pytest.mark.parametrize("name, horizon, objective", [("fork-pre", 3, 194.0), ("fork-post", 2, -2.03)])
def test_reference_on_spec_examples(name: str, horizon: int, objective: float) -> None:
    problem = load_problem(spec_example(name)[0]).with_horizon(horizon)
    plan = best_plan(problem)
    assert plan is not None
    assert _close(plan.objective, objective), _show(plan)
    report = check.check_plan(problem, plan)
    assert report.valid, f"{report.violations}\n{_show(plan)}"
    assert _close(report.objective, objective)


# ---------------------------------------------------------------- MILP against the reference
@cache
def _reference(seed: int) -> tuple[Problem, Plan | None, int]:
    """The problem of ``seed``, its reference optimum and how often it was redrawn as too large."""
    for k in range(10):
        problem = random_problem(seed + k * REDRAW)
        try:
            return problem, best_plan(problem), k
        except SearchTooLarge:
            continue
    raise AssertionError(f"seed {seed}: ten redraws in a row were too large for the reference solver")


def _compare(seed: int, solver: str) -> None:
    problem, ref, _ = _reference(seed)
    where = f"seed {seed} ({solver})\nproblem: {json.dumps(dump_model(problem))}"
    try:
        got: Plan | None = milp.solve(problem, solver=solver)
    except InfeasibleProblem as exc:
        got = None
        assert ref is None, f"{where}\nMILP says infeasible ({exc}) but the reference found\n{_show(ref)}"
    if ref is None:
        assert got is None, f"{where}\nreference says infeasible but the MILP found\n{_show(got)}"
        return
    ref_report = check.check_plan(problem, ref)
    assert ref_report.valid, f"{where}\nreference plan is invalid: {ref_report.violations}\n{_show(ref)}"
    report = check.check_plan(problem, got)
    assert report.valid, f"{where}\nMILP plan is invalid: {report.violations}\nMILP: {_show(got)}\nreference: {_show(ref)}"
    assert _close(report.objective, ref_report.objective), (
        f"{where}\nMILP objective {report.objective} != reference optimum {ref_report.objective}\n"
        f"MILP: {_show(got)}\nreference: {_show(ref)}"
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_milp_matches_reference_highs(seed: int) -> None:
    _compare(seed, "highs")


@pytest.mark.parametrize("seed", CBC_SEEDS)
def test_milp_matches_reference_cbc(seed: int) -> None:
    _compare(seed, "cbc")


def test_random_problems_cover_the_format() -> None:
    """The seeds exercise every optional part, feasible and infeasible problems, and few are redrawn."""
    drawn = [_reference(seed) for seed in [*SEEDS, *CBC_SEEDS]]
    redraws = sum(k for _, _, k in drawn)
    assert redraws <= MAX_REDRAW_FRACTION * len(drawn), f"{redraws} of {len(drawn)} problems were redrawn as too large"
    problems = [p for p, _, _ in drawn]
    infeasible = sum(plan is None for _, plan, _ in drawn)
    assert 0.05 * len(drawn) <= infeasible <= 0.5 * len(drawn), f"{infeasible} of {len(drawn)} problems are infeasible"
    features = {
        "no masters": sum(not p.masters for p in problems),
        "one master": sum(len(p.masters) == 1 for p in problems),
        "two masters": sum(len(p.masters) == 2 for p in problems),
        "static robot": sum(any(r.static for r in p.robots) for p in problems),
        "explorer flag": sum(any(r.explorer is not None for r in p.robots) for p in problems),
        "frontiers": sum(bool(p.frontiers) for p in problems),
        "connectivity": sum(bool(p.connectivity) for p in problems),
        "final positions": sum(bool(p.final_positions) for p in problems),
        "collision": sum(p.collision is not None for p in problems),
        "oneway mobility": sum(any(e.oneway for e in p.network.mobility_edges) for p in problems),
        "oneway communication": sum(any(e.oneway for e in p.network.communication_edges) for p in problems),
        "half-cost edge": sum(any(e.cost == 0.5 for e in p.network.mobility_edges) for p in problems),
        "horizon 0": sum(p.horizon == 0 for p in problems),
        "horizon 3": sum(p.horizon == 3 for p in problems),
        "reward earned": sum(plan is not None and plan.reward > 0 for _, plan, _ in drawn),
        "messages sent": sum(plan is not None and bool(plan.communications) for _, plan, _ in drawn),
    }
    rare = {name: n for name, n in features.items() if n < 5}
    assert not rare, f"features seen in fewer than 5 of {len(problems)} problems: {rare}"
