"""A robot whose plan starts it elsewhere than it stands says so and gives the cycle up (issue 20).

The base station may plan a robot from a place it has left: r3 of the issue
waited at 1, gave up waiting, drove home to 0, and was then handed a plan that
started it at 1. It tried 0 -> 2, which is no passage, and its process failed.
Here a runtime holds such a plan, on a hand-set body position: it must not
make the plan's move, but give the cycle up (its reports say so, its
teammates give up the cycle too, the base station replans from where each
reports it waits) and drive home over what it knows.
"""

from __future__ import annotations

import json
from io import StringIO

import pytest

from executive.comm.transport import InMemoryNetwork
from executive.robot.operations import communicate, transition
from executive.robot.runtime import RobotConfig, RobotRuntime
from executive.workflow.registry import Pending
from planner.cycle_plan import CyclePlan, Phase, Timing
from planner.homing import homecoming
from sim.body import SimulatedBody
from sim.cave import generate_cave


def _far_location(world, hops: int) -> str:
    """A location ``hops`` mobility hops from the base."""
    return next(v for v, d in sorted(world.network.hops[world.base].items()) if d == hops)


def _homing_plan(world, start: str) -> CyclePlan:
    """A plan home for r1 standing at ``start`` (it holds the plan from the first step)."""
    home = homecoming(world.network, {"base": world.base, "r1": start}, {"base", "r1"}, {"base"}, world.base)
    T = home.plan.horizon
    return CyclePlan(
        name="m", cycle=2, base_robot="base", pre=Phase(problem=home.problem, plan=home.plan), exploration=[],
        post=Phase(problem=home.problem, plan=None),
        timing=Timing(pre_end=T, exploration_start=T, exploration_end=T, post_start=T, post_end=T),
    )


@pytest.fixture
def robot():
    """r1 holding a plan that starts it 3 hops out, while its body stands at the base (it drove home on its own)."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    log = StringIO()
    body = SimulatedBody(world.network, "r1", world.base)
    rt = RobotRuntime(RobotConfig(robot="r1", mission="m1", team=("base", "r1", "r2")), net.attach("r1", "m1"), body,
                      log_file=log)
    planned_at = _far_location(world, 3)
    cyc = _homing_plan(world, planned_at)
    with rt.lock:
        rt.new_cycle(2, 40)
        rt.adopt({"plan": cyc.model_dump(mode="json", by_alias=True), "start": 40})
        rt.k = 0
    assert rt.schedule is not None and rt.schedule.position("r1", 0) == planned_at != body.position()
    try:
        yield rt, world, log, planned_at
    finally:
        net.close()


def _events(log: StringIO) -> list[dict]:
    return [json.loads(x) for x in log.getvalue().splitlines()]


def test_a_robot_not_where_its_plan_starts_it_gives_the_cycle_up_instead_of_moving(robot) -> None:
    rt, world, log, planned_at = robot
    out = transition(rt, step=0)
    assert rt.driver.move_job is None and rt.body.position() == world.base  # no move of the plan (0 -> 2 is no passage)
    assert out == {}  # it stands home already: driving home takes no move
    assert rt.regroup and rt.gave_up == 2  # its position reports say it gave cycle 2 up: teammates follow
    off = [e for e in _events(log) if e["kind"] == "off_plan"]
    assert len(off) == 1 and off[0]["at"] == world.base and off[0]["planned"] == planned_at
    assert any(e["kind"] == "regroup" and planned_at in e["reason"] for e in _events(log))


def test_the_check_comes_before_the_first_exchange_too(robot) -> None:
    rt, _world, log, planned_at = robot
    communicate(rt, step=0)
    assert rt.regroup and rt.gave_up == 2
    assert [e["planned"] for e in _events(log) if e["kind"] == "off_plan"] == [planned_at]
    transition(rt, step=0)  # once per cycle: nothing more to say
    assert len([e for e in _events(log) if e["kind"] == "off_plan"]) == 1


def test_a_robot_where_its_plan_starts_it_follows_the_plan(robot) -> None:
    rt, _world, log, planned_at = robot
    rt.body.positions["r1"] = planned_at
    out = transition(rt, step=0)
    assert isinstance(out, Pending) and out.info["kind"] == "move" and not rt.regroup
    rt.driver.move_job.thread.join(5)
    assert rt.driver.move_finished() and rt.body.position() == rt.schedule.position("r1", 1)
    assert not [e for e in _events(log) if e["kind"] == "off_plan"]


def test_driving_home_after_a_loss_waits_for_a_drive_of_its_own_to_end(robot) -> None:
    """Found by bench/chaos.py (seed 22): a robot still on a drive of its own (its steps ahead of the plan's)
    started the plan's drive home beside it, at an earlier step; the world refused it and the robot failed."""
    rt, _world, _log, planned_at = robot
    rt.body.positions["r1"] = planned_at
    rt.body.step_seconds = 0.3  # each move of the walk takes a while
    rt.lose(set(), "a teammate gave the cycle up")
    with rt.lock:
        rt.schedule, held = None, rt.schedule  # the walk of its own runs while it holds no plan ...
    rt.driver.walk_home()
    assert rt.driver.home_walk is not None and rt.driver.home_walk.is_alive()
    with rt.lock:
        rt.schedule = held  # ... and a plan arrives while the walk is on its way
    out = transition(rt, step=0)
    assert not rt.driver.home_walk.is_alive(), "the plan's drive began after the walk's move ended"
    if isinstance(out, Pending):
        assert rt.driver.move_job is not None and rt.driver.move_job.step >= rt.driver.walk_step - 1
        rt.driver.move_job.thread.join(5)
        assert rt.driver.move_finished()


def test_a_robot_restarted_after_its_first_move_was_made_follows_the_plan(robot) -> None:
    """Found by CI (the crash test): r2, killed by hand as its first move began, was restored at that step; the world
    had made the move meanwhile, and the robot took the move's destination for being off its plan."""
    rt, _world, log, _planned_at = robot
    to = rt.schedule.move("r1", 0)
    assert to is not None
    rt.body.positions["r1"] = to  # the move of step 0 made while the process was down
    out = transition(rt, step=0)
    assert not rt.regroup and not [e for e in _events(log) if e["kind"] == "off_plan"]
    assert isinstance(out, Pending) and out.info["kind"] == "move"
