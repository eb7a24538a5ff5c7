"""The benchmark's problem builders (bench.cases) and the case list of bench/planner.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bench.cases import BASE, post_exploration_case, pre_exploration_case, source_tips
from cavex.errors import InvalidInput
from planner.files import dump_model
from planner.problem import MASTER, Problem
from planner.validation import parse_model
from sim import World, generate_cave, tunnel_frontiers

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cave30() -> World:
    return generate_cave(30, seed=0)


@pytest.fixture(scope="module")
def cave100() -> World:
    return generate_cave(100, seed=0)


def round_trip(problem: Problem) -> Problem:
    """The problem as a file would carry it, validated again from scratch."""
    return parse_model(Problem, dump_model(problem), "case")


# ------------------------------------------------------------------ pre-exploration
def test_pre_exploration_team_masters_and_frontiers(cave30: World) -> None:
    problem = round_trip(pre_exploration_case(cave30, robots=5, horizon=12))
    assert problem.robot_ids == [BASE, "r1", "r2", "r3", "r4", "r5"]
    base = problem.by_id[BASE]
    assert base.static and not base.explores and base.start == cave30.base
    assert all(r.start == cave30.base and not r.static and r.explores for r in problem.robots[1:])
    assert problem.masters == [BASE]
    tips = tunnel_frontiers(cave30)
    assert [f.location for f in problem.frontiers] == tips
    assert {(f.reward, f.decay) for f in problem.frontiers} == {(100.0, 0.4)}
    assert problem.connectivity == [] and problem.final_positions == {}
    assert problem.horizon == 12
    assert problem.network == cave30.network
    assert problem.labels == [MASTER]


def test_pre_exploration_names_differ_per_case(cave30: World) -> None:
    names = {pre_exploration_case(cave30, n, h).name for n in (3, 5) for h in (8, 12)}
    assert len(names) == 4


# ------------------------------------------------------------------ post-exploration
def test_post_exploration_sources_at_distinct_tips_all_masters(cave30: World) -> None:
    problem = round_trip(post_exploration_case(cave30, sources=4, horizon=12))
    sources = ["r1", "r2", "r3", "r4"]
    assert problem.robot_ids == [BASE, *sources]
    assert problem.by_id[BASE].static and problem.by_id[BASE].start == cave30.base
    starts = [problem.by_id[r].start for r in sources]
    assert len(set(starts)) == 4 and set(starts) <= set(tunnel_frontiers(cave30))
    assert set(problem.masters) == {BASE, *sources}
    assert [(c.src, c.snk) for c in problem.connectivity] == [(sources, [BASE])]
    assert problem.required_labels == {BASE: set(sources)}
    assert problem.labels == [MASTER, *sources]
    assert problem.frontiers == []


def _way_home(world: World, tip: str) -> int:
    contact = {world.base} | set(world.network.communication.predecessors(world.base))
    return min(world.network.hops[tip][c] for c in contact)


def test_sources_prefer_tips_that_can_reach_the_base_in_time(cave100: World) -> None:
    horizon = 12
    tips = tunnel_frontiers(cave100)
    in_time = [t for t in tips if _way_home(cave100, t) <= horizon]
    assert 3 <= len(in_time) < len(tips)  # the 100-location cave has both kinds
    chosen = source_tips(cave100, 3, horizon)
    assert set(chosen) <= set(in_time)
    assert _way_home(cave100, chosen[0]) == max(_way_home(cave100, t) for t in in_time)  # spread from the deepest
    everything = source_tips(cave100, len(tips), horizon)
    assert sorted(everything) == sorted(tips)
    assert set(everything[: len(in_time)]) == set(in_time)


def test_too_many_sources_or_no_robots_are_input_errors(cave30: World) -> None:
    with pytest.raises(InvalidInput) as exc:
        post_exploration_case(cave30, sources=len(tunnel_frontiers(cave30)) + 1, horizon=12)
    assert [e.path for e in exc.value.errors] == ["sources"]
    with pytest.raises(InvalidInput) as exc:
        pre_exploration_case(cave30, robots=0, horizon=12)
    assert [e.path for e in exc.value.errors] == ["robots"]


# ------------------------------------------------------------------ bench/planner.py
def test_benchmark_cases_cover_the_issue_targets() -> None:
    from bench.planner import FULL, QUICK, Case

    assert Case(30, 5, 12, "pre", target_seconds=5.0) in QUICK
    assert Case(30, 4, 12, "post", target_seconds=10.0) in QUICK
    assert {c.locations for c in QUICK} == {30}
    assert {c.locations for c in FULL} == {30, 60, 100}
    assert min(c.robots for c in FULL) == 3 and max(c.robots for c in FULL) == 10
    assert min(c.horizon for c in FULL) == 8 and max(c.horizon for c in FULL) == 16
    assert {c.phase for c in FULL} == {"pre", "post"}
    assert len({c.name for c in FULL}) == len(FULL)


def test_every_benchmark_case_builds_a_valid_problem() -> None:
    from bench.planner import CAVE_SEED, FULL

    worlds = {n: generate_cave(n, seed=CAVE_SEED) for n in {c.locations for c in FULL}}
    for case in FULL:
        problem = round_trip(case.problem(worlds[case.locations]))
        assert problem.horizon == case.horizon
        assert len(problem.robots) == case.robots + 1  # and the base station
        assert bool(problem.frontiers) == (case.phase == "pre")
        assert bool(problem.connectivity) == (case.phase == "post")


def test_benchmark_row_from_a_real_solve() -> None:
    from bench.planner import COLUMNS, Case, run_case

    world = generate_cave(8, seed=1)  # two branch tips, both 6 moves from the base
    assert sorted(world.network.hops[world.base][t] for t in tunnel_frontiers(world)) == [6, 6]
    row = run_case(Case(8, 2, 6, "pre", target_seconds=60.0), world, "highs", time_limit=30.0, gap=None)
    assert set(COLUMNS) <= set(row)
    assert row["status"] == "optimal"
    assert row["variables"] > 0 and row["constraints"] > 0
    assert row["objective"] == pytest.approx(2 * 100.0 - 2 * 6 * 1.0)  # one robot per tip
    assert row["target"] is True and row["seconds"] >= row["solve_seconds"] > 0


def test_benchmark_script_runs_as_a_script() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "planner.py"), "--help"], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert "--quick" in done.stdout and "--solvers" in done.stdout
