"""Property tests of the checker: valid plans are accepted, and each kind of damage is rejected for its rule.

Valid plans come from the spec examples (tests/data/spec) and from a generator that builds
plans step by step so that they obey spec section 3 by construction (it tracks
possession, reach, information consistency and collisions itself, without the
checker). Each mutation then breaks exactly one thing; the declared numbers are
recomputed afterwards where the test wants to isolate the rule being broken.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner import MASTER, Plan, Problem, frontier_reward, load_plan, load_problem
from planner.check import check_plan, holdings
from tests.datafiles import spec_example

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# A small cave: 0 is the base; 3 and 5 are frontiers at the ends of two branches.
NETWORK: dict[str, Any] = {
    "locations": [{"id": str(i)} for i in range(7)],
    "mobility_edges": [
        {"u": "0", "v": "1", "cost": 1.0},
        {"u": "1", "v": "2", "cost": 1.5},
        {"u": "2", "v": "3", "cost": 1.0},
        {"u": "2", "v": "4", "cost": 2.0},
        {"u": "4", "v": "5", "cost": 1.0},
        {"u": "1", "v": "6", "cost": 0.5},
    ],
    "communication_edges": [
        {"u": "0", "v": "1", "cost": 0.01},
        {"u": "1", "v": "2", "cost": 0.01},
        {"u": "2", "v": "3", "cost": 0.02},
        {"u": "2", "v": "4", "cost": 0.01},
        {"u": "4", "v": "5", "cost": 0.03},
        {"u": "0", "v": "6", "cost": 0.05, "oneway": True},
    ],
}
ROBOTS: list[dict[str, Any]] = [
    {"id": "base", "start": "0", "static": True, "explorer": False},
    {"id": "r1", "start": "0"},
    {"id": "r2", "start": "0"},
    {"id": "r3", "start": "3"},
]
COLLISION = {"robots": ["r1", "r2"], "locations": ["1", "4"]}


@dataclass
class Case:
    """A valid plan with what the generator knows about it (independently of the checker)."""

    problem: Problem
    plan: Plan
    held: list[dict[str, frozenset[str]]] = field(default_factory=list)

    @property
    def T(self) -> int:
        return self.plan.horizon

    def at(self, rid: str, t: int) -> str:
        return self.plan.trajectories[rid][t]

    def before(self, rid: str, t: int) -> frozenset[str]:
        """H_r(t - 1): what a robot holds before step t."""
        if t > 0:
            return self.held[t - 1][rid]
        return frozenset({rid} | ({MASTER} if rid in self.problem.masters else set()))

    def reach(self, a: str, b: str, t: int) -> bool:
        pa, pb = self.at(a, t), self.at(b, t)
        return pa == pb or self.problem.network.communication.has_edge(pa, pb)

    def mobile(self) -> list[str]:
        return [r.id for r in self.problem.robots if not r.static]


def plan_data(problem: Problem, traj: dict[str, list[str]], comms: list[dict[str, Any]], held_T: dict[str, set[str]]) -> dict:
    """A plan file whose numbers are computed here, from the generator's own bookkeeping."""
    net = problem.network
    mobility = sum(
        net.mobility[a][b]["cost"] for path in traj.values() for a, b in pairwise(path) if a != b
    )
    communication = 0.0
    for c in comms:
        a, b = traj[c["from"]][c["t"]], traj[c["to"]][c["t"]]
        communication += problem.same_location_comm_cost if a == b else net.communication[a][b]["cost"]
    T = len(next(iter(traj.values()))) - 1
    reward = 0.0
    for f in problem.frontiers:
        k = sum(
            1
            for r in problem.robots
            if r.explores and traj[r.id][T] == f.location and (not problem.masters or MASTER in held_T[r.id])
        )
        reward += frontier_reward(f.reward, f.decay, k)
    total = mobility + communication
    return {
        "format": "cavex-plan/1",
        "problem": problem.name,
        "horizon": T,
        "trajectories": traj,
        "communications": comms,
        "cost": {"mobility": mobility, "communication": communication, "total": total},
        "reward": reward,
        "objective": reward - total,
    }


def collision_trouble(problem: Problem, traj: dict[str, list[str]], t: int) -> set[str]:
    """Collision robots whose move into time ``t`` takes part in a collision at ``t`` (empty: none)."""
    col = problem.collision
    if col is None:
        return set()
    robots, places = col.robots, set(col.locations)
    movers = {r for r in robots if traj[r][t - 1] != traj[r][t]}
    bad: set[str] = set()
    for s in places:
        there = [r for r in robots if traj[r][t] == s]
        since_start = [r for r in robots if all(p == s for p in traj[r][: t + 1])]
        if len(there) > max(1, len(since_start)):
            bad |= {r for r in movers if s in (traj[r][t - 1], traj[r][t])}
    crossing: dict[frozenset[str], list[str]] = defaultdict(list)
    for r in movers:
        edge = frozenset((traj[r][t - 1], traj[r][t]))
        if edge & places:
            crossing[edge].append(r)
    for rs in crossing.values():
        if len(rs) > 1:
            bad |= set(rs)
    return bad


@st.composite
def cases(draw: st.DrawFn, min_T: int = 0, masters: list[list[str]] | None = None, collision: bool | None = None) -> Case:
    """A random plan that is valid by construction."""
    chosen_masters = draw(st.sampled_from(masters if masters is not None else [["base"], [], ["base", "r3"]]))
    with_collision = draw(st.booleans()) if collision is None else collision
    T = draw(st.integers(min_T, 5))
    problem = Problem.model_validate(
        {
            "format": "cavex-problem/1",
            "name": "gen",
            "network": NETWORK,
            "robots": ROBOTS,
            "masters": chosen_masters,
            "frontiers": [{"location": "3", "reward": 50.0, "decay": 0.5}, {"location": "5", "reward": 30.0, "decay": 1.0}],
            **({"collision": COLLISION} if with_collision else {}),
            "same_location_comm_cost": 0.005,
            "horizon": T,
        }
    )
    ids = problem.robot_ids
    consistent = bool(chosen_masters)
    comm = problem.network.communication
    held = {r: {r} | ({MASTER} if r in chosen_masters else set()) for r in ids}
    traj = {r.id: [r.start] for r in problem.robots}
    comms: list[dict[str, Any]] = []
    history: list[dict[str, frozenset[str]]] = []
    for t in range(T + 1):
        for _ in range(draw(st.integers(0, 3))):
            options = [
                (a, b, x)
                for a in ids
                if not consistent or MASTER in held[a]
                for x in sorted(held[a])
                for b in ids
                if b != a and x not in held[b] and (traj[a][t] == traj[b][t] or comm.has_edge(traj[a][t], traj[b][t]))
            ]
            if not options:
                break
            a, b, x = options[draw(st.integers(0, len(options) - 1))]
            comms.append({"t": t, "from": a, "to": b, "info": x})
            held[b].add(x)
        history.append({r: frozenset(h) for r, h in held.items()})
        if t == T:
            break
        for r in problem.robots:
            here = traj[r.id][t]
            if r.static or (consistent and MASTER not in held[r.id]):
                traj[r.id].append(here)
                continue
            options_to = [here, *sorted(problem.network.mobility.successors(here))]
            traj[r.id].append(options_to[draw(st.integers(0, len(options_to) - 1))])
        while bad := collision_trouble(problem, traj, t + 1):
            for r in bad:
                traj[r][t + 1] = traj[r][t]
    plan = Plan.model_validate(plan_data(problem, traj, comms, held))
    return Case(problem, plan, history)


def example_case(name: str) -> Case:
    problem_file, plan_file = spec_example(name)
    problem, plan = load_problem(problem_file), load_plan(plan_file)
    return Case(problem, plan, holdings(problem, plan))


def examples_or_generated(**kw: Any) -> st.SearchStrategy[Case]:
    """The two spec examples and generated plans."""
    return st.one_of(st.sampled_from(["fork-pre", "fork-post"]).map(example_case), cases(**kw))


# ------------------------------------------------------------------ helpers
def with_plan(case: Case, **changes: Any) -> Plan:
    data = case.plan.dump()
    data.update(changes)
    return Plan.model_validate(data)


def with_problem(case: Case, **changes: Any) -> Problem:
    data = case.problem.model_dump(mode="json", by_alias=True, exclude_none=True)
    data.update(changes)
    return Problem.model_validate(data)


def renumbered(problem: Problem, plan: Plan) -> Plan:
    """The plan with the declared numbers the checker recomputes (so only the other rules remain)."""
    r = check_plan(problem, plan)
    data = plan.dump()
    data.update(cost=r.cost.model_dump(), reward=r.reward, objective=r.objective)
    return Plan.model_validate(data)


def added(case: Case, *messages: tuple[int, str, str, str]) -> Plan:
    extra = [{"t": t, "from": a, "to": b, "info": x} for t, a, b, x in messages]
    return with_plan(case, communications=[*case.plan.dump()["communications"], *extra])


def moved(case: Case, rid: str, positions: list[str]) -> Plan:
    return with_plan(case, trajectories={**case.plan.trajectories, rid: positions})


def pick(data: st.DataObject, options: list[Any]) -> Any:
    assume(options)
    return data.draw(st.sampled_from(options))


def texts(report: Any) -> list[str]:
    return [str(v) for v in report.violations]


# -------------------------------------------------------------- properties
@FAST
@given(case=cases())
def test_generated_valid_plans_are_accepted_with_the_same_numbers(case: Case) -> None:
    report = check_plan(case.problem, case.plan)
    assert report.valid, texts(report)
    assert report.cost.mobility == pytest.approx(case.plan.cost.mobility)
    assert report.cost.communication == pytest.approx(case.plan.cost.communication)
    assert report.reward == pytest.approx(case.plan.reward)
    assert report.objective == pytest.approx(case.plan.objective)
    assert holdings(case.problem, case.plan) == case.held


@FAST
@given(case=examples_or_generated(min_T=1), data=st.data())
def test_teleport_is_rule_1(case: Case, data: st.DataObject) -> None:
    rid = pick(data, case.mobile())
    t = data.draw(st.integers(1, case.T))
    came_from = case.at(rid, t - 1)
    allowed = {came_from, *case.problem.network.mobility.successors(came_from)}
    far = pick(data, [s for s in case.problem.network.ids if s not in allowed])
    path = list(case.plan.trajectories[rid])
    path[t] = far
    report = check_plan(case.problem, moved(case, rid, path))
    assert any(
        v.rule == 1 and v.robots == (rid,) and v.t == t - 1 and v.locations == (came_from, far) for v in report.violations
    ), texts(report)


@FAST
@given(case=examples_or_generated(min_T=1), data=st.data())
def test_moving_a_static_robot_is_rule_1(case: Case, data: st.DataObject) -> None:
    rid = pick(data, [r.id for r in case.problem.robots if r.static])
    t = data.draw(st.integers(0, case.T - 1))
    here = case.at(rid, t)
    there = pick(data, sorted(case.problem.network.mobility.successors(here)))
    path = list(case.plan.trajectories[rid])
    path[t + 1 :] = [there] * (case.T - t)
    report = check_plan(case.problem, renumbered(case.problem, moved(case, rid, path)))
    assert any(v.rule == 1 and v.robots == (rid,) and "static" in v.message and v.t == t for v in report.violations), texts(
        report
    )


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_message_out_of_reach_is_rule_2(case: Case, data: st.DataObject) -> None:
    ids = case.problem.robot_ids
    t, a, b = pick(data, [(t, a, b) for t in range(case.T + 1) for a in ids for b in ids if a != b and not case.reach(a, b, t)])
    report = check_plan(case.problem, added(case, (t, a, b, a)))
    assert [v.rule for v in report.violations if v.rule != 4] == [2], texts(report)
    [v] = [v for v in report.violations if v.rule == 2]
    assert (v.t, v.robots, v.locations) == (t, (a, b), (case.at(a, t), case.at(b, t)))


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_sending_a_label_not_held_is_rule_3(case: Case, data: st.DataObject) -> None:
    p = case.problem
    labels = [*p.robot_ids, MASTER]
    received = {(c.t, c.receiver, c.info) for c in case.plan.communications}
    options = [
        (t, a, b, x)
        for t in range(case.T + 1)
        for a in p.robot_ids
        if not p.consistent or MASTER in case.held[t][a]
        for x in labels
        if x not in case.before(a, t) and (t, a, x) not in received
        for b in p.robot_ids
        if b != a and case.reach(a, b, t)
    ]
    t, a, b, x = pick(data, options)
    report = check_plan(p, renumbered(p, added(case, (t, a, b, x))))
    assert report.rules == {3}, texts(report)
    [v] = report.violations
    assert (v.t, v.robots) == (t, (a, b)) and "does not hold" in v.message
    assert holdings(p, added(case, (t, a, b, x))) == case.held  # nothing was delivered


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_relay_cycle_within_a_step_is_rule_3(case: Case, data: st.DataObject) -> None:
    p = case.problem
    ids = p.robot_ids
    options = [
        (t, a, b, x)
        for t in range(case.T + 1)
        for a in ids
        for b in ids
        if a < b
        and case.reach(a, b, t)
        and case.reach(b, a, t)
        and (not p.consistent or (MASTER in case.held[t][a] and MASTER in case.held[t][b]))
        for x in sorted(case.before(a, t))
    ]
    t, a, b, x = pick(data, options)
    plan = added(case, (t, a, b, x), (t, b, a, x))
    report = check_plan(p, renumbered(p, plan))
    assert report.rules == {3}, texts(report)
    [v] = report.violations
    assert v.t == t and {a, b} <= set(v.robots) and "cycle" in v.message


@FAST
@given(case=examples_or_generated(masters=[["base"], ["base", "r3"]]), data=st.data())
def test_acting_before_holding_m_is_rule_4(case: Case, data: st.DataObject) -> None:
    p = case.problem
    plan = case.plan

    def first_action(rid: str) -> int | None:
        times = [c.t for c in plan.communications if c.sender == rid]
        times += [t for t in range(case.T) if case.at(rid, t) != case.at(rid, t + 1)]
        return min(times, default=None)

    options = [(r, first_action(r)) for r in p.robot_ids if r not in p.masters and first_action(r) is not None]
    rid, t = pick(data, options)
    kept = [c.model_dump(by_alias=True) for c in plan.communications if not (c.receiver == rid and c.info == MASTER and c.t <= t)]
    report = check_plan(p, with_plan(case, communications=kept))
    assert any(v.rule == 4 and v.t == t and v.robots[0] == rid for v in report.violations), texts(report)


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_dropping_a_message_needed_for_connectivity_is_rule_5(case: Case, data: st.DataObject) -> None:
    msgs = case.plan.communications
    deliveries = defaultdict(int)
    for c in msgs:
        deliveries[(c.receiver, c.info)] += 1
    options = [i for i, c in enumerate(msgs) if c.info not in (MASTER, c.receiver) and deliveries[(c.receiver, c.info)] == 1]
    i = pick(data, options)
    c = msgs[i]
    problem = with_problem(
        case, connectivity=[*case.problem.model_dump()["connectivity"], {"src": [c.info], "snk": [c.receiver]}]
    )
    assert check_plan(problem, case.plan).valid
    kept = [d.model_dump(by_alias=True) for j, d in enumerate(msgs) if j != i]
    report = check_plan(problem, with_plan(case, communications=kept))
    assert any(v.rule == 5 and v.robots == (c.receiver, c.info) and v.t == case.T for v in report.violations), texts(report)


NUMBERS = ["cost.mobility", "cost.communication", "cost.total", "reward", "objective"]


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_wrong_declared_numbers_are_rule_8(case: Case, data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(NUMBERS))
    factor = data.draw(st.floats(1e-5, 1.0)) * data.draw(st.sampled_from([-1, 1]))
    dumped = case.plan.dump()
    section, _, key = name.rpartition(".")
    target = dumped[section] if section else dumped
    old = target[key]
    target[key] = old + factor * max(abs(old), 1.0)
    report = check_plan(case.problem, Plan.model_validate(dumped))
    assert report.rules == {8}, texts(report)
    [v] = report.violations
    assert f"declared {name} " in v.message


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_numbers_within_tolerance_are_accepted(case: Case, data: st.DataObject) -> None:
    dumped = case.plan.dump()
    for name in NUMBERS:
        section, _, key = name.rpartition(".")
        target = dumped[section] if section else dumped
        old = target[key]
        nudge = data.draw(st.floats(-0.5e-6, 0.5e-6))
        target[key] = old + nudge * abs(old) if old else nudge * 1e-3  # relative, or absolute near zero
    report = check_plan(case.problem, Plan.model_validate(dumped))
    assert report.valid, texts(report)


@FAST
@given(case=cases(min_T=2, collision=True), data=st.data())
def test_following_another_collision_robot_is_rule_7(case: Case, data: st.DataObject) -> None:
    col = case.problem.collision
    assert col is not None
    places = set(col.locations)
    options = [
        (a, b)
        for a in col.robots
        for b in col.robots
        if a != b
        and case.problem.by_id[a].start == case.problem.by_id[b].start
        and any(case.at(a, t) in places and any(case.at(a, u) != case.at(a, t) for u in range(t)) for t in range(case.T + 1))
    ]
    a, b = pick(data, options)
    report = check_plan(case.problem, moved(case, b, list(case.plan.trajectories[a])))
    assert any(v.rule == 7 and {a, b} <= set(v.robots) for v in report.violations), texts(report)


@FAST
@given(case=examples_or_generated(), data=st.data())
def test_useless_legal_message_changes_only_the_cost(case: Case, data: st.DataObject) -> None:
    p = case.problem
    ids = p.robot_ids
    edges = defaultdict(set)
    for c in case.plan.communications:
        edges[(c.t, c.info)].add((c.sender, c.receiver))

    def path(t: int, x: str, src: str, dst: str) -> bool:
        seen, todo = {src}, [src]
        while todo:
            u = todo.pop()
            if u == dst:
                return True
            for a, b in edges[(t, x)]:
                if a == u and b not in seen:
                    seen.add(b)
                    todo.append(b)
        return False

    options = [
        (t, a, b, x)
        for t in range(case.T + 1)
        for a in ids
        if not p.consistent or MASTER in case.held[t][a]
        for b in ids
        if b != a and case.reach(a, b, t)
        for x in sorted(case.before(a, t))
        if x in case.before(b, t) and not path(t, x, b, a)
    ]
    t, a, b, x = pick(data, options)
    plan = added(case, (t, a, b, x))
    pa, pb = case.at(a, t), case.at(b, t)
    price = p.same_location_comm_cost if pa == pb else p.network.communication[pa][pb]["cost"]
    before = check_plan(p, case.plan)
    report = check_plan(p, plan)
    assert report.cost.communication == pytest.approx(before.cost.communication + price)
    assert report.cost.mobility == pytest.approx(before.cost.mobility)
    assert report.reward == pytest.approx(before.reward)
    assert holdings(p, plan) == holdings(p, case.plan)
    if price > 0:
        assert report.rules == {8}, texts(report)
        assert {v.message.split()[1] for v in report.violations} == {"cost.communication", "cost.total", "objective"}
    assert check_plan(p, renumbered(p, plan)).valid
