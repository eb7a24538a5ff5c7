"""A robot waiting for a plan while the base station plans longer than it expects (issue 20, found by bench/chaos.py).

On a loaded machine the base station planned cycle 2 of cave30 for 18 s.
Every robot gave up waiting after 17.5 s and drove home; the plan came, for
a step before the step their own drive had reached, and each robot took it
for a finished cycle's re-send: acknowledged, dropped, and the robots waited
for ever while the base station waited for them. Three fixes, each tested on
a hand-driven clock or a planner slowed on purpose:

* the base station reports its position while it plans;
* a robot waiting for a plan counts its wait from the last word of the base station;
* the plan of the cycle a robot waits for is taken whatever its step.
"""

from __future__ import annotations

import threading
import time

from executive.comm.messages import MessageFactory, PositionMessage
from executive.comm.transport import InMemoryNetwork
from executive.robot.operations import plan_finished
from executive.robot.runtime import RobotConfig, RobotRuntime
from executive.robot.vigil import plan_overdue
from planner.cycle import plan_cycle
from planner.cycle_plan import CyclePlan, Phase, Timing
from planner.homing import homecoming
from sim.body import SimulatedBody
from sim.cave import generate_cave
from sim.world import World

TEAM = ("base", "r1", "r2")


def _plan_of(world, cycle: int) -> CyclePlan:
    home = homecoming(world.network, {"base": world.base, "r1": world.base, "r2": world.base}, {"base"}, {"base"},
                      world.base)
    T = home.plan.horizon
    return CyclePlan(
        name="m1", cycle=cycle, base_robot="base", pre=Phase(problem=home.problem, plan=home.plan), exploration=[],
        post=Phase(problem=home.problem, plan=None),
        timing=Timing(pre_end=T, exploration_start=T, exploration_end=T, post_start=T, post_end=T),
    )


def test_the_plan_awaited_is_taken_though_the_robot_drove_steps_of_its_own_since(waiting) -> None:
    rt, world = waiting.rt, waiting.world
    start = rt.next_start
    with rt.lock:
        rt.next_start = start + 3  # three moves of its own (a drive home) since it began to wait
    base = MessageFactory("m1", "base")
    stale = _plan_of(world, rt.cycle - 1 if rt.cycle > 1 else 0)
    rt.on_message(base.plan("r1", {"plan": stale.model_dump(mode="json", by_alias=True), "start": start}, step=start))
    assert rt.schedule is None  # an earlier cycle's plan is a finished cycle's re-send: not taken
    plan = _plan_of(world, rt.cycle)
    rt.on_message(base.plan("r1", {"plan": plan.model_dump(mode="json", by_alias=True), "start": start}, step=start))
    assert rt.schedule is not None and rt.schedule.start == start and rt.cycle == plan.cycle


def test_a_robot_waiting_counts_its_wait_from_the_last_word_of_the_base_station(waiting) -> None:
    rt = waiting.rt
    now = rt.clock()
    rt.vigil.plan_since = now - 1000.0  # a long wait: overdue, unless the base station was heard
    rt.vigil.heard_at["base"] = now - 1000.0
    assert plan_overdue(rt.sight(), rt.vigil) is not None
    rt.vigil.plan_since = now - 1000.0
    rt.on_message(MessageFactory("m1", "base", first_seq=50).position("0", 0, idle=True))  # it is there, planning
    rt.vigil.heard_at["r2"] = now - 1000.0
    assert plan_overdue(rt.sight(), rt.vigil) is None


def test_a_robot_waiting_does_not_count_the_word_of_a_base_station_that_regroups_after_the_cycle_it_finished(waiting) -> None:
    """Found by bench/chaos.py (seed 12): r1 finished cycle 2 parked out of the base station's range, never hearing of
    r4's loss. The base station gave cycle 2 up and waited for every survivor's report; a rogue replayed its reports,
    fresh to r1, which took them for a base station planning, waited on, and was given up at regroup_timeout. (In
    the replay the rogue's round-robin brought r1 reports of the base station following the plan of cycle 2, from before
    the loss: no word of planning either.)"""
    rt = waiting.rt
    with rt.lock:
        rt.new_cycle(3, rt.next_start)  # it finished cycle 2, and waits for the plan of cycle 3
    base = MessageFactory("m1", "base", first_seq=100)
    now = rt.clock()
    rt.vigil.plan_since = now - 1000.0  # a long wait
    rt.on_message(base.position("0", 40, idle=False, lost=["r4"], gave_up=2))  # still in cycle 2, regrouping
    assert rt.vigil.silence("base", rt.clock()) < 1.0, "it is heard"
    assert plan_overdue(rt.sight(), rt.vigil) is not None, "but it waits for the survivors, this one too: drive home"
    rt.vigil.plan_since = now - 1000.0
    rt.on_message(base.position("0", 30, idle=False))  # (a relayed report from before the loss: following the plan)
    assert plan_overdue(rt.sight(), rt.vigil) is not None, "a base station following a plan does not plan this robot's"
    rt.vigil.plan_since = now - 1000.0
    rt.on_message(base.position("0", 40, idle=True, lost=["r4"], gave_up=2))  # it plans cycle 3 now
    assert plan_overdue(rt.sight(), rt.vigil) is None, "a base station planning is worth waiting for"


def test_the_base_station_reports_while_it_plans() -> None:
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork().start()  # delivered by its own thread, as a radio would
    heard: list[PositionMessage] = []
    listener = net.attach("r1", "m1")
    listener.on_receive(lambda m: heard.append(m) if isinstance(m, PositionMessage) else None)
    cfg = RobotConfig(robot="base", mission="m1", team=TEAM, heartbeat_interval=0.2)
    rt = RobotRuntime(cfg, net.attach("base", "m1"), SimulatedBody(world.network, "base", world.base))
    release = threading.Event()

    def slow_planner(*args, **kwargs):  # a planner held up on purpose: the machine is loaded
        release.wait(30)
        return plan_cycle(*args, **kwargs)

    try:
        rt.planning.initial_knowledge(list(TEAM))
        assert rt.station is not None
        rt.station.planner = slow_planner
        rt.new_cycle(1, 0)
        out: list[dict] = []
        planning = threading.Thread(target=lambda: out.append(rt.planning.plan()))
        planning.start()
        deadline = time.monotonic() + 30
        while len(heard) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        reports = len(heard)
        release.set()
        planning.join(60)
        assert reports >= 3, "position reports went out while the planner worked"
        assert out and out[0]["plan"]["cycle"] == 1
        time.sleep(0.5)
        after = len(heard)
        time.sleep(0.5)
        assert len(heard) == after, "the reports stop with the planning (the host loop sends them again)"
    finally:
        release.set()
        net.close()


def test_a_base_station_left_with_nobody_waits_for_a_robot_given_up_to_come_back() -> None:
    """Found by bench/chaos.py (seed 2): the world was down long enough for the base station to give up its last
    robot; it planned a cycle for nobody at once, learned nothing, and ended the mission with a frontier open."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    cfg = RobotConfig(robot="base", mission="m1", team=TEAM, regroup_timeout=60.0)
    rt = RobotRuntime(cfg, net.attach("base", "m1"), SimulatedBody(world.network, "base", world.base))
    try:
        rt.planning.initial_knowledge(list(TEAM))
        assert rt.station is not None
        rt.new_cycle(3, 40)
        rt.station.lose({"r1"}, 2, "silent")  # gone for good before
        rt.lose({"r2"}, "no sign of life over the radio while the plan expected contact")
        assert rt.station.team == [] and rt.regroup
        assert not rt.planning.regrouped()  # nobody to plan for: wait for one to come back
        r2 = MessageFactory("m1", "r2", first_seq=50)
        rt.on_message(r2.position(world.base, 45, idle=True))  # r2 heard again, waiting at home
        assert rt.station.team == ["r2"] and rt.planning.regrouped()
        rt.station.lose({"r2"}, 3, "silent again")
        rt.regroup_since = rt.clock() - 61.0  # and if none comes back within regroup_timeout, the mission ends
        assert rt.planning.regrouped()
    finally:
        net.close()


def test_a_last_plan_planned_again_is_not_given_up_by_the_reports_about_the_first() -> None:
    """Found by bench/chaos.py (seed 5): a last plan given up is planned again under the same cycle number; the
    robots' reports still named that cycle as given up (they had not taken the new plan yet), and the base
    station gave the new plan up at once, over and over, until the wall limit."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    rt = RobotRuntime(RobotConfig(robot="base", mission="m1", team=TEAM), net.attach("base", "m1"),
                      SimulatedBody(world.network, "base", world.base))
    try:
        with rt.lock:
            rt.new_cycle(7, 60)
            rt.adopt({"plan": _plan_of(world, 7).model_dump(mode="json", by_alias=True), "start": 60, "final": True})
        r1 = MessageFactory("m1", "r1", first_seq=10)
        rt.on_message(r1.position(world.base, 58, idle=True, gave_up=7))  # about the first plan of cycle 7
        assert not rt.regroup
        rt.on_message(r1.position(world.base, 61, gave_up=7))  # r1 gave up this one, at a step of it
        assert rt.regroup
    finally:
        net.close()


def test_a_robot_taken_back_after_the_last_plan_was_made_is_planned_home_too() -> None:
    """Found by bench/chaos.py (seed 15): r2 came back just after the base station made the last plan; the base
    station ended the mission at that plan's end, and r2 waited for a plan until the wall limit."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    rt = RobotRuntime(RobotConfig(robot="base", mission="m1", team=TEAM), net.attach("base", "m1"),
                      SimulatedBody(world.network, "base", world.base))
    try:
        rt.planning.initial_knowledge(list(TEAM))
        assert rt.station is not None
        home = homecoming(world.network, {"base": world.base, "r1": world.base}, {"base"}, {"base"}, world.base)
        T = home.plan.horizon
        last = CyclePlan(name="m1", cycle=3, base_robot="base", pre=Phase(problem=home.problem, plan=home.plan),
                         exploration=[], post=Phase(problem=home.problem, plan=None),
                         timing=Timing(pre_end=T, exploration_start=T, exploration_end=T, post_start=T, post_end=T))
        rt.station.lose({"r2"}, 2, "silent")
        with rt.lock:
            rt.new_cycle(3, 40)
            rt.adopt({"plan": last.model_dump(mode="json", by_alias=True), "start": 40, "final": True})
        rt.station.rejoin("r2", world.base)  # back while the last plan runs: it is not in it
        assert rt.schedule is not None and "r2" not in rt.schedule.robots
        rt.k = rt.schedule.last
        out = plan_finished(rt, step=rt.k)
        assert out["mission_over"] is False and "r2" in rt.station.team  # the base station plans it home
    finally:
        net.close()


def _base_in_cycle_2(world: World) -> tuple[RobotRuntime, InMemoryNetwork]:
    """The base station of team (base, r1, r2) on ``world``, holding the plan of cycle 2 it made, from step 20.

    Under the ``paper`` policy, whose timed cycles leave robots where the post plan ends (a homeward one
    brings every robot home).
    """
    net = InMemoryNetwork()
    rt = RobotRuntime(RobotConfig(robot="base", mission="m1", team=TEAM, policy="paper"), net.attach("base", "m1"),
                      SimulatedBody(world.network, "base", world.base))
    rt.planning.initial_knowledge(list(TEAM))
    with rt.lock:
        rt.new_cycle(2, 20)
        rt.adopt(rt.planning.plan())
    return rt, net


def test_a_robot_that_drove_home_during_a_cycle_is_planned_from_home() -> None:
    """Found by tests/test_crash_processes.py on a loaded machine: r3, parked out of the plans' reach, gave up
    waiting for a plan and drove home while cycle 4 ran; its reports from home reached the base station before
    the cycle ended, and the base station counted only reports after it: it planned r3 from where it had
    parked, its relay looked for it there, gave it up, and the mission lasted until the plans of the others ran out."""
    world = generate_cave(12, seed=3)
    rt, net = _base_in_cycle_2(world)
    try:
        assert rt.station is not None
        rt.planning.planned_at -= rt.config.heartbeat_interval + rt.vigil.grace + 1.0  # the reports come later in the cycle
        r1, r2 = MessageFactory("m1", "r1", first_seq=10), MessageFactory("m1", "r2", first_seq=10)
        rt.on_message(r1.position(world.base, 13, idle=True))  # home, at a step of its own before cycle 2 began
        rt.on_message(r2.position(world.base, 20, idle=True))  # waiting for cycle 2's plan: it took it later
        with rt.lock:
            rt.planning.absorb()  # the cycle ends: the base station notes where its plans leave each robot
        left = dict(rt.station.positions)
        assert left["r1"] != world.base and left["r2"] != world.base, "the plans leave r1 and r2 elsewhere"
        with rt.lock:
            rt.new_cycle(3, 40)
            rt.planning.plan()
        assert rt.station.positions["r1"] == world.base
        assert rt.station.positions["r2"] == left["r2"]
    finally:
        net.close()


def test_a_report_sent_just_before_the_plan_reached_the_robot_does_not_move_it_home() -> None:
    """Found by CI (the comeback test): r1's last report, "waiting at home", was in flight when the base station
    planned; r1 took the plan and drove off out of range, and the base station planned the next cycle from home."""
    world = generate_cave(12, seed=3)
    rt, net = _base_in_cycle_2(world)
    try:
        assert rt.station is not None
        r1 = MessageFactory("m1", "r1", first_seq=10)
        rt.on_message(r1.position(world.base, 13, idle=True))  # arrives right after the plan was made
        with rt.lock:
            rt.planning.absorb()
        left = dict(rt.station.positions)
        with rt.lock:
            rt.new_cycle(3, 40)
            rt.planning.plan()
        assert left["r1"] != world.base and rt.station.positions["r1"] == left["r1"]
    finally:
        net.close()
