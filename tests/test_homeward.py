"""Homeward cycles (the ``cavex`` policy): every robot heads home once its part is done, on its own clock."""

from __future__ import annotations

import pytest

from executive.robot.exploration import explore
from planner.check import check_plan, holdings
from planner.phases import homeward_plan
from planner.schedule import CycleSchedule
from sim.cave import generate_cave
from sim.mission import Mission
from sim.sensing import WorldSensing


@pytest.fixture(scope="module", params=["off", 2], ids=["whole", "clustered"])
def mission(request):
    world = generate_cave(locations=40, seed=4)
    sim = Mission(world, 4, clusters=request.param, time_limit=5)
    result = sim.run()
    assert result.complete and result.robots_home
    assert sim.station.cycles and all(c.homeward for c in sim.station.cycles if c.post.plan is not None)
    return world, sim


def _walks(world, cyc) -> dict[str, int]:
    """Each explorer's walk, as the simulator and a robot walk it (deterministic)."""
    sched = CycleSchedule(cyc)
    problem = cyc.pre.problem
    frontiers = [f.location for f in problem.frontiers]
    return {a.robot: explore(WorldSensing(world), a.robot, a.frontier, a.index, a.steps, known=problem.network,
                             frontiers=frontiers, group=sched.group(a.robot)).end for a in cyc.exploration}


def test_the_homeward_post_plan_is_valid_and_only_robots_to_the_base_station_talk(mission) -> None:
    _world, sim = mission
    for cyc in sim.station.cycles:
        if cyc.post.plan is None:
            continue
        problem, plan = cyc.post.problem, cyc.post.plan
        assert check_plan(problem, plan).valid
        assert plan.solver is not None and plan.solver.name == "homeward"
        assert all(c.receiver == cyc.base_robot and c.info == c.sender for c in plan.communications)
        held = holdings(problem, plan)[-1][cyc.base_robot]
        assert {a.robot for a in cyc.exploration} <= held, "every explorer's label reaches the base station"
        home = problem.by_id[cyc.base_robot].start
        for r in problem.robots:
            if r.id in problem.masters and not r.static:
                assert plan.trajectories[r.id][-1] == home
        assert homeward_plan(problem, [a.robot for a in cyc.exploration], cyc.base_robot) == plan


def _homeward_cycles(mission):
    """Each homeward cycle of the mission with its explorers' walks."""
    world, sim = mission
    return [(cyc, _walks(world, cyc)) for cyc in sim.station.cycles if cyc.homeward]


def test_an_explorer_rejoins_right_after_its_walk_and_the_cycle_ends_when_the_last_robot_is_home(mission) -> None:
    for cyc, walks in _homeward_cycles(mission):
        bound, actual = CycleSchedule(cyc), CycleSchedule(cyc, start=7, walks=walks)
        assert actual.last <= bound.last <= cyc.timing.post_end  # the timing's latest moments bound the cycle
        home = cyc.post.problem.by_id[cyc.base_robot].start
        for r in actual.robots:
            a = cyc.explorer(r)
            rejoin = a.start + max(1, walks[r]) if a is not None else actual.pre_done(r) + 1
            assert actual.rejoin(r) == rejoin and actual.post_offset(r) == rejoin
            post = cyc.post.plan.trajectories[r]
            for t, at in enumerate(post):
                assert actual.position(r, rejoin + t) == at
            assert actual.done_at(r) <= actual.last and actual.end_for(r) <= actual.end
            if r != cyc.base_robot:
                assert actual.end_for(r) == 7 + actual.done_at(r)
                assert actual.position(r, actual.done_at(r)) == post[-1]
            if a is not None and post[-1] == home:
                assert actual.done_at(r) <= rejoin + len(post) - 1
        assert actual.last == max(actual.done_at(r) for r in actual.robots)
        assert actual.end_for(cyc.base_robot) == actual.end


def test_the_base_station_tells_each_walk_from_when_its_label_arrived(mission) -> None:
    for cyc, walks in _homeward_cycles(mission):
        actual = CycleSchedule(cyc, start=40, walks=walks)
        arrived = {label: 40 + k for label, k in actual.arrivals(cyc.base_robot).items()}
        told = actual.walks_from(arrived)
        assert CycleSchedule(cyc, start=40, walks=told).last == actual.last
        assert {r: max(1, w) for r, w in told.items()} == {r: max(1, w) for r, w in walks.items()}
        one = next(iter(walks))
        assert CycleSchedule(cyc).with_walk(one, walks[one]).rejoin(one) == actual.rejoin(one)


def test_messages_run_on_their_senders_clocks(mission) -> None:
    for cyc, walks in _homeward_cycles(mission):
        s = CycleSchedule(cyc, walks=walks)
        got = sorted((k, c.sender, c.receiver, c.info) for k in range(s.last + 1) for c in s.messages(k).communications)
        pre = sorted((c.t, c.sender, c.receiver, c.info) for c in cyc.pre.plan.communications)
        post = sorted((s.post_offset(c.sender) + c.t, c.sender, c.receiver, c.info) for c in cyc.post.plan.communications)
        assert got == sorted(pre + post)


def test_the_paper_policy_keeps_its_timed_cycles() -> None:
    world = generate_cave(locations=30, seed=2)
    sim = Mission(world, 3, time_limit=5, policy="paper")
    sim.run()
    assert sim.station.cycles and not any(c.homeward for c in sim.station.cycles)
    assert all(c.post.plan is None or c.post.plan.solver.name != "homeward" for c in sim.station.cycles)
