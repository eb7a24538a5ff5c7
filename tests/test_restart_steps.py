"""A robot restarted after a move its checkpoint does not know starts its next move no earlier than the world has it.

Found by bench/chaos.py (seed 22): r2 was killed as a move began ("kill r2
c3 on move_started") and restarted; the world had made the move (step 105 to
106), its checkpoint had not recorded it. Regrouping, it drove home from where
the world said it stood, at the step of its checkpoint: the world refused
("step 105 is before the robot's latest step 106") and its process failed.
Here the real world service made the move before the runtime (the restarted
process) exists.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import pytest

from executive.comm.transport import InMemoryNetwork
from executive.robot.runtime import RobotConfig, RobotRuntime
from sim.body import WorldBody
from sim.world_client import WorldClient
from sim.world_service import WorldService, wait_for_world
from zenoh_helpers import chain_world, client, hub, new_mission  # noqa: F401  (hub is a fixture)

World = tuple[WorldService, WorldClient]
"""What the fixture yields: the world service and r1's client of it."""


@pytest.fixture
def world(hub: str) -> Iterator[World]:  # noqa: F811
    mission = new_mission()
    with contextlib.ExitStack() as stack:
        session = stack.enter_context(client(hub))
        robot_session = stack.enter_context(client(hub))
        service = stack.enter_context(WorldService(session, chain_world(), mission, time_scale=0.02, robots=["r1"]))
        wait_for_world(robot_session, mission, timeout=10.0)
        yield service, WorldClient(robot_session, mission, "r1", timeout=2.0)


def _restarted(c: WorldClient) -> tuple[RobotRuntime, InMemoryNetwork]:
    """r1's runtime as a restarted process builds it: its checkpoint knows no move (it was killed as the first began)."""
    radio = InMemoryNetwork()
    rt = RobotRuntime(RobotConfig(robot="r1", mission="m1", team=("base", "r1")), radio.attach("r1", "m1"),
                      WorldBody(c, step_seconds=0.02))
    return rt, radio


def _wait(rt: RobotRuntime) -> None:
    deadline = time.monotonic() + 10.0
    while not rt.driver.move_finished():
        assert time.monotonic() < deadline, "the move never ended"
        time.sleep(0.02)


def test_a_move_after_a_restart_starts_at_the_step_the_world_has_the_robot_at(world: World) -> None:
    service, c = world
    c.move("B", 0)  # the process that was killed: the world made the move, A at 0 -> B at 1
    rt, radio = _restarted(c)
    try:
        assert rt.global_step() == 0 and rt.body.position() == "B"
        rt.driver.start_move("C", "B")  # its next move, from where the world says it stands
        _wait(rt)  # before: "step 0 is before the robot's latest step 1"
        assert service.history.records("r1")[-2:] == [(1, "B"), (2, "C")]
    finally:
        radio.close()


def test_a_drive_of_its_own_after_a_restart_starts_at_the_step_the_world_has_the_robot_at(world: World) -> None:
    service, c = world
    c.move("B", 0)
    c.move("C", 1)
    rt, radio = _restarted(c)
    try:
        rt.body.position()
        step = rt.driver.own_step()
        assert step == 2
        rt.body.move("D", step)
        assert service.history.records("r1")[-1] == (3, "D")
    finally:
        radio.close()


def test_a_plan_move_made_before_the_restart_and_run_again_costs_no_step(world: World) -> None:
    """Found by bench/chaos.py (seed 26): r2 was killed as its plan's first move began; the world made it. Restarted
    at the same plan step, it ran the move again (a move done: it stood there already), but counted its step once more:
    each later move, and then its exploration, came a step behind the plan, and the world refused the walk's first move."""
    service, c = world
    c.move("B", 0)  # the process that was killed: the plan's move of step 0, A -> B, made by the world
    rt, radio = _restarted(c)
    try:
        with rt.lock:
            rt.driver.take_back({"busy_until": 1})  # what its checkpoint says: the move had begun
        rt.driver.start_move("B", "A")  # the plan's step 0 again, after the restart
        _wait(rt)
        rt.next_start = 1  # the plan's step 1
        rt.driver.start_move("C", "B")
        _wait(rt)
        assert service.history.records("r1")[-2:] == [(1, "B"), (2, "C")], "step 1's move leaves at step 1, as planned"
    finally:
        radio.close()
