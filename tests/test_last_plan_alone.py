"""A robot home after the mission's last plan, whose base station has ended, ends its own mission (issue 20: chaos seed 3).

bench/chaos.py seed 3 hung: under homeward cycles the mission's last plan had no
step to drive (everyone was home), and the base station ended the mission 0.6 s
after making it, once every check-in was in. r3 had been killed between its
check-in and the checkpoint of its acknowledgement. It restarted, sent its
check-in again to a base station that had ended, gave the base station up, handed
over what it held (unacknowledged), and then waited for a plan for ever; the
launcher waited for r3.

Here r1 runs the real diagram on an in-memory radio with its clock moved by hand.
The base station hands it the last plan and then is gone (its mission over): no
acknowledgement, no report ever comes. r1 must end its mission, at home, having
reported that it waits (a base station still up would count it home, not lost).
While the base station is heard it must wait on instead: it plans, or lingers.
And a base station still up counts such a robot home, or plans it home again: never lost.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import pytest

from executive.comm.messages import InfoMessage, Message, MessageFactory, PositionMessage
from executive.comm.store import union_fragments
from executive.comm.transport import InMemoryNetwork
from executive.robot.host import RobotHost
from executive.robot.operations import plan_finished
from executive.robot.runtime import RobotConfig, RobotRuntime
from last_plan import at_the_check_ins
from planner.cycle_plan import CyclePlan, Phase, Timing
from planner.homing import homecoming
from planner.problem import MASTER
from sim.body import SimulatedBody
from sim.cave import generate_cave
from sim.world import World

TEAM = ("base", "r1", "r2")
GRACE, LOST_AFTER = 1.0, 3.0
TURN = 0.25
"""Seconds of r1's clock per turn of its loop."""


class Clock:
    """A monotonic clock moved by hand."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class LastPlan(NamedTuple):
    """r1 holding the mission's last plan at its last step, its check-in sent; what the base station's radio heard."""

    rt: RobotRuntime
    host: RobotHost
    clock: Clock
    heard: list[Message]
    base: MessageFactory
    net: InMemoryNetwork


@pytest.fixture
def last_plan() -> Iterator[LastPlan]:
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    clock = Clock()
    heard: list[Message] = []
    net.attach("base", "m1").on_receive(heard.append)  # the base station's radio: it hears, but nobody answers
    cfg = RobotConfig(robot="r1", mission="m1", team=TEAM, step_seconds=0.001, lost_after=LOST_AFTER, grace_steps=0,
                      grace_seconds=GRACE, plan_wait_cycles=1, plan_wait_steps=0)
    rt = RobotRuntime(cfg, net.attach("r1", "m1"), SimulatedBody(world.network, "r1", world.base), clock=clock)
    host = RobotHost(rt)
    host.start()
    _turns(host, clock, net, 50, until=lambda: any(t.info.get("kind") == "plan" for t in host.engine.pending()))
    base = MessageFactory("m1", "base")
    rt.on_message(base.plan("r1", _last_plan(world, rt.cycle, rt.next_start), step=rt.next_start))
    assert rt.schedule is not None and rt.schedule.final
    try:
        yield LastPlan(rt, host, clock, heard, base, net)
    finally:
        net.close()


def _last_plan(world: World, cycle: int, start: int) -> dict[str, Any]:
    """The mission's last plan: everybody is home already, so it has no step to drive; its last step is the check-ins."""
    home = homecoming(world.network, dict.fromkeys(TEAM, world.base), {"base"}, {"base"}, world.base)
    T = home.plan.horizon
    last = CyclePlan(name="m1", cycle=cycle, base_robot="base", pre=Phase(problem=home.problem, plan=home.plan),
                     exploration=[], post=Phase(problem=home.problem, plan=None),
                     timing=Timing(pre_end=T, exploration_start=T, exploration_end=T, post_start=T, post_end=T))
    return {"plan": last.model_dump(mode="json", by_alias=True), "start": start, "final": True}


def _turns(host: RobotHost, clock: Clock, net: InMemoryNetwork, n: int, *, until: Callable[[], bool] = lambda: False,
           beat: MessageFactory | None = None) -> int:
    """Up to ``n`` turns of the robot's loop, each ``TURN`` seconds of its clock (``beat``: the base station reports)."""
    rt = host.runtime
    for i in range(n):
        if until() or host.engine.is_completed() or _ended(rt):
            return i
        clock.now += TURN
        if beat is not None:
            rt.on_message(beat.position("0", rt.global_step(), idle=True))
        rt.heartbeat.hurry()  # watch and report every turn (their pace is the wall clock's)
        host.step()
        net.flush()  # the radio carries what was sent (nothing is lost)
        time.sleep(0.002)  # the Action Timer (step_seconds) runs on the wall clock
    return n


def _ended(rt: RobotRuntime) -> bool:
    return getattr(rt, "ended_alone", None) is not None


def _waits_for_a_plan(rt: RobotRuntime) -> bool:
    """Whether ``rt`` gave the last plan up (the base station silent) and waits for the next one."""
    return rt.schedule is None and rt.gave_up is not None and rt.mission_over


def test_a_robot_home_after_the_last_plan_ends_its_mission_when_the_base_station_is_gone(last_plan: LastPlan) -> None:
    rt, host, clock, heard = last_plan.rt, last_plan.host, last_plan.clock, last_plan.heard
    home = rt.home_location
    n = _turns(host, clock, last_plan.net, 800)  # 200 s of its clock: many times what it waits for anything
    assert _ended(rt), f"r1 still waits after {n * TURN:g} s: {[t.info for t in host.engine.pending()]}"
    assert rt.body.position() == home and rt.mission_over
    mine = [m for m in heard if m.sender == "r1"]
    assert any(isinstance(m, InfoMessage) and m.label == "r1" for m in mine), "it checked in (handed over its label)"
    idle = [m for m in mine if isinstance(m, PositionMessage) and m.idle and m.location == home]
    assert len(idle) >= 3, "it said it waits at home, several times, before it ended (a base station up counts it home)"
    assert host.run(timeout=5.0), "its loop ends at once: the mission is over for it"


def test_a_robot_that_still_hears_the_base_station_waits_on(last_plan: LastPlan) -> None:
    rt, host, clock = last_plan.rt, last_plan.host, last_plan.clock
    _turns(host, clock, last_plan.net, 800, until=lambda: _waits_for_a_plan(rt))
    assert _waits_for_a_plan(rt) and not _ended(rt), "r1 gave the base station and the last plan up, and waits"
    _turns(host, clock, last_plan.net, 800, beat=last_plan.base)  # the base station is back (restarted, planning): it reports
    assert not _ended(rt) and not host.engine.is_completed(), "a base station that is heard may still plan it home"
    n = _turns(host, clock, last_plan.net, 800)  # silent again
    assert _ended(rt) and n * TURN < 100, "it ends once the base station is silent for the wait for a plan"


def test_a_base_station_still_up_counts_home_a_robot_that_gave_the_last_plan_up() -> None:
    """The other side: r2 gave the last plan up (it lost the base station while that restarted), and says from home
    that it waits. The base station does not give it up: it plans it home once more (a plan r2 takes, waiting), and
    counts r1, whose check-in arrived, done."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    cfg = RobotConfig(robot="base", mission="m1", team=TEAM, lost_after=LOST_AFTER, grace_steps=0, grace_seconds=GRACE)
    rt = RobotRuntime(cfg, net.attach("base", "m1"), SimulatedBody(world.network, "base", world.base), clock=Clock())
    try:
        rt.planning.initial_knowledge(list(TEAM))
        at_the_check_ins(rt, world.network, dict.fromkeys(TEAM, world.base), world.base)  # the check-ins
        step = rt.global_step()
        r1, r2 = MessageFactory("m1", "r1"), MessageFactory("m1", "r2")
        rt.on_message(r1.info("base", "r1", union_fragments("r1", []).model_dump(mode="json"), step=step))
        assert rt.planning.checked_in() == {"r1"}
        for _ in range(2):  # it gave the plan up and waits at home (its reports since the base station regrouped count)
            rt.on_message(r2.position(world.base, step, idle=True, lost=["base"], gave_up=3))
        assert rt.regroup, "r2 gave the last plan up: so does the base station"
        assert plan_finished(rt, rt.k) == {"step": rt.k, "mission_over": False}
        assert rt.station is not None
        assert rt.station.finished == ["r1"] and rt.station.team == ["r2"] and not rt.station.lost
        again = rt.planning.plan()
        assert again["final"] and "r2" in again["plan"]["pre"]["plan"]["trajectories"] and not again["lost"]
    finally:
        net.close()


def test_a_robot_restarted_as_it_took_the_last_plan_knows_it_is_the_last() -> None:
    """Found by bench/chaos.py (seed 20): r2 was killed as it received the last plan, after m was stored and saved but
    before it was adopted. Restarted, it took the 'mission over' of the plan before (no) over the plan it held: it ran
    the last plan as any, and then waited for a next one for ever."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    try:
        cfg = RobotConfig(robot="r1", mission="m1", team=TEAM)
        rt = RobotRuntime(cfg, net.attach("r1", "m1"), SimulatedBody(world.network, "r1", world.base))
        with rt.lock:
            rt.new_cycle(4, 60)
            assert rt.store is not None
            rt.store.add(MASTER, _last_plan(world, 4, 60), source="base", step=60)  # stored (and saved), not adopted yet
            saved = rt.snapshot()
        assert saved["schedule"] is None and not saved["mission_over"]
        rt.transport.close()
        again = RobotRuntime(cfg, net.attach("r1", "m1"), SimulatedBody(world.network, "r1", world.base))
        again.restore(saved)
        assert again.schedule is not None and again.schedule.final
        assert again.mission_over, "the plan it holds is the mission's last"
    finally:
        net.close()
