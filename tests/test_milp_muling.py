"""The MILP's optimum equals an exhaustive search's on random data-muling problems.

The tiny random problems of :mod:`test_milp_exhaustive` have horizons of at
most 3, too short for what the post-exploration formulation is about: data
carried over several steps, handed between robots that meet in range, relayed
to a static base station.  Here every problem is of that kind, on a cave-like
tree (plus sometimes a shortcut), with radio along the tunnels and now and
then across a longer gap, horizons 3 to 6, two or three mobile robots and a
base station that needs some of their data.  In some problems every robot
holds the plan (``m`` is not tracked), in others only the base and one robot
do, so ``m`` has to be carried out first.  The MILP (HiGHS) and the reference
(:mod:`bruteforce`) must agree and both plans must pass the checker.
"""

from __future__ import annotations

import json
import random
from collections.abc import Callable
from functools import cache
from typing import Any

import pytest

from bruteforce import SearchTooLarge, best_plan
from cavex.errors import InfeasibleProblem
from planner.check import check_plan
from planner.files import dump_model
from planner.milp import solve
from planner.plan import Plan
from planner.problem import Problem
from planner.validation import parse_model

SEEDS = range(60)
REDRAW = 1_000_000
MAX_STATES = 4_000
"""Layer bound of the reference search: larger problems are redrawn, which keeps the test fast."""


def muling_problem_data(seed: int) -> dict[str, Any]:
    """A random data-muling problem: base station ``base`` at location 0 needs mobile robots' data."""
    rng = random.Random(seed)
    n = rng.randint(5, 7)
    locs = [str(i) for i in range(n)]
    tunnels = [(str(i), str(rng.randrange(i))) for i in range(1, n)]
    mobility = [{"u": u, "v": v, "cost": rng.choice((1.0, 1.0, 2.0))} for u, v in tunnels]
    if rng.random() < 0.3:
        u, v = rng.sample(locs, 2)
        if not any({u, v} == {e["u"], e["v"]} for e in mobility):
            mobility.append({"u": u, "v": v, "cost": 3.0})
    radio = [{"u": u, "v": v, "cost": rng.choice((0.01, 0.01, 0.02))} for u, v in tunnels]
    for _ in range(rng.randint(0, 2)):
        u, v = rng.sample(locs, 2)
        if not any({u, v} == {e["u"], e["v"]} for e in radio):
            radio.append({"u": u, "v": v, "cost": 0.05})
    mobile = [f"r{i}" for i in range(1, rng.randint(2, 3) + 1)]
    robots = [{"id": "base", "start": "0", "static": True, "explorer": False}]
    robots += [{"id": r, "start": rng.choice(locs[1:])} for r in mobile]
    sources = rng.sample(mobile, rng.randint(1, len(mobile)))
    masters = ["base", *mobile] if rng.random() < 0.6 else ["base", rng.choice(mobile)]
    data: dict[str, Any] = {
        "format": "cavex-problem/1",
        "name": f"muling-{seed}",
        "network": {"locations": [{"id": s} for s in locs], "mobility_edges": mobility, "communication_edges": radio},
        "robots": robots,
        "masters": masters,
        "connectivity": [{"src": sources, "snk": ["base"]}],
        "horizon": rng.randint(3, 6),
    }
    if rng.random() < 0.25:
        data["frontiers"] = [{"location": rng.choice(locs[1:]), "reward": 2.0, "decay": 0.5}]
    return data


@cache
def _reference(seed: int) -> tuple[Problem, Plan | None]:
    """The problem of ``seed`` (redrawn while too large for the reference) and its optimum."""
    for k in range(10):
        data = muling_problem_data(seed + k * REDRAW)
        problem = parse_model(Problem, data, f"muling problem {seed}")
        try:
            return problem, best_plan(problem, max_states=MAX_STATES)
        except SearchTooLarge:
            continue
    raise AssertionError(f"seed {seed}: ten redraws in a row were too large for the reference solver")


@pytest.fixture(scope="module")
def references() -> Callable[[int], tuple[Problem, Plan | None]]:
    """:func:`_reference`, shared by the module's tests: module-scoped, so that they all run on one xdist worker
    (tests/slowest_first.py) and each reference is searched once, not once by its own test and again by the
    family's test on the other worker (the searches are two thirds of the module's CPU)."""
    return _reference


@pytest.mark.parametrize("seed", SEEDS)
def test_milp_matches_reference_on_data_muling(seed: int, references: Callable[[int], tuple[Problem, Plan | None]]) -> None:
    problem, ref = references(seed)
    where = f"seed {seed}\nproblem: {json.dumps(dump_model(problem))}"
    try:
        got = solve(problem, solver="highs")
    except InfeasibleProblem:
        assert ref is None, f"{where}\nMILP says infeasible but the reference found {json.dumps(dump_model(ref))}"
        return
    assert ref is not None, f"{where}\nreference says infeasible but the MILP found {json.dumps(dump_model(got))}"
    report = check_plan(problem, got)
    assert report.valid, f"{where}\nMILP plan is invalid: {report.violations}"
    assert check_plan(problem, ref).valid
    assert got.solver is not None and got.solver.status == "optimal"
    assert abs(report.objective - ref.objective) <= 1e-6 * max(1.0, abs(ref.objective)), (
        f"{where}\nMILP objective {report.objective} != reference optimum {ref.objective}\n"
        f"MILP: {json.dumps(dump_model(got))}\nreference: {json.dumps(dump_model(ref))}"
    )


def test_muling_problems_need_the_data_moved(references: Callable[[int], tuple[Problem, Plan | None]]) -> None:
    """The family is what it says: most problems are feasible, and in most the data has to travel."""
    drawn = [references(seed) for seed in SEEDS]
    feasible = [(p, ref) for p, ref in drawn if ref is not None]
    assert len(feasible) >= 0.6 * len(drawn)
    moved = [ref for _, ref in feasible if ref.cost.mobility > 0]
    relayed = [ref for _, ref in feasible if ref.communications]
    assert len(moved) >= 0.3 * len(feasible)
    assert len(relayed) >= 0.8 * len(feasible)
    assert any(not set(r.id for r in p.robots) <= set(p.masters) for p, _ in feasible)
    assert any(set(r.id for r in p.robots) <= set(p.masters) for p, _ in feasible)
