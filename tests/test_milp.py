"""The MILP on the spec's examples and on hand-made problems: optimal, valid, leader-friendly."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from bruteforce import best_plan
from cavex.errors import InfeasibleProblem
from planner import Problem, load_problem
from planner.check import check_plan
from planner.milp import build_model, solve
from planner.problem import MASTER


def _chain(n: int, robots: list[dict], horizon, radio: bool = True, **extra) -> Problem:
    return Problem.model_validate(
        {
            "format": "cavex-problem/1",
            "name": f"chain{n}",
            "network": {
                "locations": [{"id": str(i), "xy": [50.0 * i, 0.0]} for i in range(n)],
                "mobility_edges": [{"u": str(i), "v": str(i + 1)} for i in range(n - 1)],
                "communication_edges": [{"u": str(i), "v": str(i + 1)} for i in range(n - 1)] if radio else [],
            },
            "robots": robots,
            "horizon": horizon,
            **extra,
        }
    )


@pytest.mark.parametrize("solver", ["highs", "cbc"])
@pytest.mark.parametrize("name,objective", [("fork-pre", 194.0), ("fork-post", -2.03)])
def test_spec_examples_reach_their_optimum(examples: Path, solver: str, name: str, objective: float) -> None:
    problem = load_problem(examples / f"{name}.problem.json")
    plan = solve(problem, solver=solver)
    assert plan.objective == pytest.approx(objective, abs=1e-6)
    assert plan.solver is not None and plan.solver.status == "optimal" and plan.solver.name == solver
    report = check_plan(problem, plan)
    assert report.valid, report.violations
    assert report.objective == pytest.approx(objective, abs=1e-6)


def _leader_friendly(problem: Problem, plan) -> None:
    """Spec section 4: cross-location messages leader to leader, same-location ones involve the leader."""
    sent = Counter()
    for c in plan.communications:
        t = c.t
        here = {}
        for r, path in plan.trajectories.items():
            here.setdefault(path[t], []).append(r)
        named = (plan.leaders or {}).get(str(t), {})
        leader = {v: named.get(v, min(rs)) for v, rs in here.items()}
        u, w = plan.at(c.sender, t), plan.at(c.receiver, t)
        if u != w:
            assert c.sender == leader[u] and c.receiver == leader[w], c
        else:
            assert leader[u] in (c.sender, c.receiver), c
        sent[(c.receiver, c.info)] += 1
    assert all(n == 1 for n in sent.values()), "a label was sent twice to the same robot"


def test_relay_chain_in_one_step_and_leader_friendly() -> None:
    # base at 0 holds m; four robots at 0..; data of r4 (at 4) must reach base at T=0: only a relay works
    robots = [{"id": "base", "start": "0", "static": True, "explorer": False}] + [
        {"id": f"r{i}", "start": str(i), "static": True} for i in range(1, 5)
    ]
    p = _chain(5, robots, 0, masters=["base", "r1", "r2", "r3", "r4"], connectivity=[{"src": ["r4"], "snk": ["base"]}])
    plan = solve(p)
    assert check_plan(p, plan).valid
    assert [(c.sender, c.receiver) for c in plan.communications] == [("r4", "r3"), ("r3", "r2"), ("r2", "r1"), ("r1", "base")]
    assert plan.cost.communication == pytest.approx(0.04)
    _leader_friendly(p, plan)


def test_robot_without_m_waits_for_it() -> None:
    # r2 starts at 2 without the plan; base (master) at 0 can only reach it by r1 carrying m
    robots = [
        {"id": "base", "start": "0", "static": True, "explorer": False},
        {"id": "r1", "start": "0"},
        {"id": "r2", "start": "3"},
    ]
    p = Problem.model_validate(
        {
            "format": "cavex-problem/1",
            "name": "wait-m",
            "network": {
                "locations": [{"id": str(i)} for i in range(5)],
                "mobility_edges": [{"u": str(i), "v": str(i + 1)} for i in range(4)],
            },
            "robots": robots,
            "masters": ["base"],
            "frontiers": [{"location": "4", "reward": 10.0, "decay": 1.0}],
            "horizon": 4,
        }
    )
    plan = solve(p)
    assert check_plan(p, plan).valid
    # r1 needs 3 moves to meet r2 at 3 (hands m over at t=3); both reach 4 at t=4: 5 moves, reward 2 x 10
    got_m = {c.receiver: c.t for c in plan.communications if c.info == MASTER}
    r2 = plan.trajectories["r2"]
    first_move = next(t for t in range(4) if r2[t] != r2[t + 1])
    assert got_m["r2"] <= first_move
    assert plan.objective == pytest.approx(20.0 - 5.0)


def test_only_explorers_earn_rewards() -> None:
    robots = [
        {"id": "a", "start": "0", "explorer": False},
        {"id": "b", "start": "0", "explorer": False},
    ]
    p = _chain(2, robots, 1, frontiers=[{"location": "1", "reward": 50.0, "decay": 0.5}])
    plan = solve(p)
    assert plan.objective == 0.0 and plan.reward == 0.0
    assert plan.trajectories == {"a": ["0", "0"], "b": ["0", "0"]}


def test_decreasing_marginal_reward() -> None:
    robots = [{"id": f"r{i}", "start": "0"} for i in range(3)]
    # moving costs 1; the 3rd robot earns 100 * 0.4**2 = 16 > 1, so all three go
    p = _chain(2, robots, 1, frontiers=[{"location": "1", "reward": 100.0, "decay": 0.4}])
    plan = solve(p)
    assert plan.reward == pytest.approx(100 + 40 + 16)
    # with decay 0.005 the second earns 0.5 < 1: only one goes
    p2 = _chain(2, robots, 1, frontiers=[{"location": "1", "reward": 100.0, "decay": 0.005}])
    assert solve(p2).reward == pytest.approx(100.0)


def test_collision_locations_are_exclusive() -> None:
    robots = [{"id": "a", "start": "0"}, {"id": "b", "start": "0"}]
    p = _chain(
        3,
        robots,
        2,
        frontiers=[{"location": "2", "reward": 100.0, "decay": 1.0}],
        collision={"robots": ["a", "b"], "locations": ["2"]},
    )
    plan = solve(p)
    assert check_plan(p, plan).valid
    ends = [plan.trajectories[r][-1] for r in ("a", "b")]
    assert ends.count("2") == 1
    assert plan.reward == pytest.approx(100.0)


def test_final_positions_and_infeasible_horizon() -> None:
    robots = [{"id": "a", "start": "0"}]
    p = _chain(4, robots, 2, final_positions={"a": "3"})
    with pytest.raises(InfeasibleProblem) as err:
        solve(p)
    assert "horizon 2" in str(err.value)
    plan = solve(p.with_horizon(3))
    assert plan.trajectories["a"] == ["0", "1", "2", "3"]


def test_auto_horizon_finds_the_reward() -> None:
    robots = [{"id": "base", "start": "0", "static": True, "explorer": False}, {"id": "r", "start": "0"}]
    p = _chain(4, robots, "auto", masters=["base"], frontiers=[{"location": "3", "reward": 100.0, "decay": 0.5}])
    plan = solve(p)
    assert plan.horizon == 3
    assert plan.objective == pytest.approx(97.0)


def test_time_limit_reports_status() -> None:
    robots = [{"id": "base", "start": "0", "static": True, "explorer": False}, {"id": "r", "start": "0"}]
    p = _chain(4, robots, 3, masters=["base"], frontiers=[{"location": "3", "reward": 100.0, "decay": 0.5}])
    plan = solve(p, time_limit=30)
    assert plan.solver.status in ("optimal", "time_limit")
    assert plan.solver.seconds >= 0


def test_model_is_pruned_by_reach() -> None:
    # a robot lacking m far from the masters cannot move: it gets no move variables at all
    robots = [
        {"id": "base", "start": "0", "static": True, "explorer": False},
        {"id": "far", "start": "9"},
    ]
    p = _chain(10, robots, 3, masters=["base"])
    model = build_model(p)
    assert not any(k[0] == "far" for k in model.x)
    # a carrier can bring m within radio range of 9 at t = 8 at the earliest
    robots.append({"id": "carrier", "start": "0"})
    model = build_model(_chain(10, robots, 10, masters=["base"]))
    assert model.reach.m_arrival["far"] == 8
    assert all(model.reach.positions["far"][t] == {"9"} for t in range(9))
    assert model.reach.positions["far"][10] == {"9", "8", "7"}


def test_relay_chains_in_the_pruning_pass_each_robot_once() -> None:
    # r1's data (at 4) could only be at 1 after one step by a chain r1@3 -> r2@2 -> r2@1: r2 twice
    robots = [
        {"id": "base", "start": "0", "static": True, "explorer": False},
        {"id": "r1", "start": "4"},
        {"id": "r2", "start": "2"},
    ]
    p = _chain(7, robots, 2, masters=["base", "r1", "r2"], connectivity=[{"src": ["r1"], "snk": ["base"]}])
    model = build_model(p)
    sites = model.reach.label_sites["r1"]
    assert sites[0] == {"4"}
    assert sites[1] == {"2", "3"}  # not 4 or 5: from there nothing reaches the base by T
    assert "1" in sites[2] and "0" in sites[2]
    plan = model.solve()
    assert check_plan(p, plan).valid
    # r1 steps to 3 and hands its data to r2 at 2, which steps to 1 and relays it to the base
    assert plan.objective == pytest.approx(-2.02)
    assert plan.trajectories["r1"] == ["4", "3", "3"] and plan.trajectories["r2"] == ["2", "2", "1"]


def test_every_robot_a_master_leaves_m_out_of_the_model() -> None:
    robots = [
        {"id": "base", "start": "0", "static": True, "explorer": False},
        {"id": "r1", "start": "3"},
        {"id": "r2", "start": "5"},
    ]
    p = _chain(6, robots, 4, masters=["base", "r1", "r2"], connectivity=[{"src": ["r1", "r2"], "snk": ["base"]}])
    model = build_model(p)
    assert model.labels == ["r1", "r2"]
    assert not any(key[0] == MASTER for key in model.G)
    plan = model.solve()
    assert check_plan(p, plan).valid
    # r2 steps to 4 and relays to r1, which walks to 1 and relays both labels to the base
    assert plan.objective == pytest.approx(-3.03)
    assert plan.objective == pytest.approx(best_plan(p).objective)


def _post_case(sources: int, horizon: int) -> Problem:
    from bench.cases import post_exploration_case
    from sim.cave import generate_cave

    return post_exploration_case(generate_cave(30, seed=0), sources, horizon)


def test_lp_relaxation_of_data_muling_is_nearly_tight() -> None:
    # Without the custody cuts (arrivals per robot stay, one capacity per move) the LP bound of
    # this case was -7.78 against an optimum of -13.03: fractions of robots met in instalments.
    import pulp

    p = _post_case(2, 8)
    relaxed = build_model(p)
    relaxed.lp.solve(pulp.HiGHS(msg=False, mip=False))
    bound = pulp.value(relaxed.lp.objective)
    plan = build_model(p).solve()
    assert plan.solver.status == "optimal" and check_plan(p, plan).valid
    assert plan.objective - 1e-6 <= bound <= plan.objective + 0.05


def test_highs_start_agrees_with_cbc_on_a_post_exploration_case() -> None:
    # HiGHS 1.16 given a start with presolve on called -22.06 optimal here; the optimum is -18.06
    p = _post_case(3, 8)
    highs, cbc = solve(p, solver="highs"), solve(p, solver="cbc")
    assert highs.solver.status == "optimal" and cbc.solver.status == "optimal"
    assert highs.objective == pytest.approx(cbc.objective, abs=1e-6)
    assert check_plan(p, highs).valid


def test_cli_plan_writes_checked_plan(tmp_path: Path, examples: Path) -> None:
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    cavex = Path(sys.executable).with_name("cavex")
    r = subprocess.run(
        [str(cavex), "plan", str(examples / "fork-post.problem.json"), "-o", str(out), "--png", str(png)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["objective"] == pytest.approx(-2.03)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    chk = subprocess.run(
        [str(cavex), "check", str(examples / "fork-post.problem.json"), str(out)], capture_output=True, text=True
    )
    assert chk.returncode == 0, chk.stdout + chk.stderr


def test_cli_plan_infeasible_exits_3(tmp_path: Path, examples: Path) -> None:
    data = json.loads((examples / "fork-post.problem.json").read_text())
    data["horizon"] = 1
    f = tmp_path / "p.json"
    f.write_text(json.dumps(data))
    cavex = Path(sys.executable).with_name("cavex")
    r = subprocess.run([str(cavex), "plan", str(f)], capture_output=True, text=True)
    assert r.returncode == 3
    assert "infeasible" in r.stderr and "horizon 1" in r.stderr
    assert "Traceback" not in r.stderr
