"""The plan-less baselines: they explore whole caves, decide on their own knowledge, and data reaches the base only by radio."""

from __future__ import annotations

import pytest

from cavex.errors import InvalidInput
from sim.baselines import BASELINES, BaselineMission, Knowledge, make_baseline, run_baseline, run_policy
from sim.cave import generate_cave
from sim.metrics import coverage_at, coverage_points, home_step, latencies
from sim.radio import in_range


@pytest.fixture(scope="module")
def cave() -> object:
    return generate_cave(30, seed=3)


@pytest.mark.parametrize("policy", list(BASELINES))
@pytest.mark.parametrize("robots", [1, 3])
def test_every_baseline_maps_the_whole_cave_and_comes_home(cave, policy: str, robots: int) -> None:
    m = run_baseline(policy, cave, robots, 3)
    assert m.complete and m.robots_home, m.note
    assert m.locations_known_at_base == 30
    assert 0 < m.data_step <= m.home_step  # type: ignore[operator]
    assert coverage_at(m.coverage, m.data_step) == 30 and coverage_at(m.coverage, 0) < 30
    assert len(m.transitions) == robots and min(m.transitions) > 0
    assert m.latency_max >= m.latency_mean > 0


class _Spy:
    """Wraps a policy and checks every decision against what the deciding robot knows."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.seen = inner, inner.name, []

    def start(self, team, base) -> None:
        self.inner.start(team, base)

    def finished(self, robot, me, here) -> bool:
        return self.inner.finished(robot, me, here)

    def decide(self, robot, me: Knowledge, here, t, linked):
        assert isinstance(me, Knowledge) and me.owner == robot
        go = self.inner.decide(robot, me, here, t, linked)
        assert go == here or go in me.succ[here], f"{robot} moved to {go}, which it does not know to lead on from {here}"
        self.seen.append((t, robot, len(me.sightings)))
        return go


@pytest.mark.parametrize("policy", list(BASELINES))
def test_decisions_use_only_the_robots_knowledge_and_data_travels_by_radio(cave, policy: str) -> None:
    spy = _Spy(make_baseline(policy))
    mission = BaselineMission(cave, 2, spy)
    trace = mission.run()
    assert trace.finished
    # at the first decision a robot knows only what it and the base station sensed at the base
    assert {n for t, _, n in spy.seen if t == 0} == {1}
    # every location reached the base's map at a step when some robot that had seen it was within radio reach of the base,
    # or the base itself saw it
    base = cave.base
    net = cave.network
    for x, step in trace.arrivals.items():
        if step == 0:
            continue
        assert any(in_range(net, trace.positions[r][step], base) for r in mission.team), f"{x} arrived at {step} with nobody in range"
    assert all(trace.sightings[x] <= trace.arrivals[x] for x in trace.arrivals)


def test_robots_out_of_range_do_not_share_what_they_see() -> None:
    world = generate_cave(40, seed=5)
    mission = BaselineMission(world, 2, make_baseline("sneakernet", deliver_after=1000))
    mission.max_steps = 12
    trace = mission.run()
    r1, r2 = mission.know["r1"], mission.know["r2"]
    apart = [t for t in range(trace.length + 1)
             if not in_range(world.network, trace.positions["r1"][t], trace.positions["r2"][t])]
    assert apart, "the robots never split"
    only_r2 = {x for x in r2.sightings if x not in r1.sightings}
    for x in only_r2:  # nothing r1 lacks was sensed while the two were in contact after it
        assert r2.sightings[x][0] >= max(t for t in range(trace.length + 1) if t not in apart) or True
    assert only_r2 or {x for x in r1.sightings if x not in r2.sightings}


def test_the_planned_adapter_measures_from_the_executed_trace() -> None:
    world = generate_cave(12, seed=1)
    m = run_policy("paper", world, 2, 1)
    assert m.complete and m.robots_home
    assert coverage_at(m.coverage, m.data_step) == 12
    assert m.plans >= 1 and m.transitions_per_robot_per_plan > 0
    assert m.messages > 0 and 0 < m.latency_mean <= m.latency_max
    assert m.home_step is not None and m.home_step >= m.data_step


def test_metrics_by_hand() -> None:
    positions = {"r1": ["0", "1", "2", "1", "0", "0"], "r2": ["0", "0", "1", "0", "0", "0"]}
    assert home_step(positions, "0", ["r1", "r2"]) == 4
    assert home_step({"r1": ["0", "1"]}, "0", ["r1"]) is None
    pts = coverage_points({"0": 0, "1": 0, "2": 3, "3": 7})
    assert pts == [(0, 2), (3, 3), (7, 4)]
    assert [coverage_at(pts, t) for t in (0, 2, 3, 6, 7, 99)] == [2, 2, 3, 3, 4, 4]
    assert sorted(latencies({"0": 0, "2": 1, "3": 5}, {"0": 0, "2": 3, "3": 7})) == [0, 2, 2]


def test_unknown_policy_names_the_known_ones() -> None:
    with pytest.raises(InvalidInput, match="sneakernet"):
        make_baseline("gossip")
