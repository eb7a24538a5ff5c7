"""Vigil decides, the runtime acts: the rules read a Sight (values) and return decisions, on a hand-driven clock.

The rules are called here without any runtime: a :class:`~executive.robot.vigil.Sight` made by hand, the robot's
:class:`~executive.robot.vigil.Vigil` and real messages. Then, on a real base station's runtime, the rules leave every
part of the runtime's state as it was, and only :meth:`~executive.robot.runtime.RobotRuntime.act` changes it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from executive.comm.messages import MessageFactory
from executive.comm.transport import InMemoryNetwork
from executive.robot.runtime import RobotRuntime
from executive.robot.state import RobotConfig
from executive.robot.vigil import (
    Loss,
    MissionOver,
    Returned,
    Roster,
    Sight,
    Suspect,
    Vigil,
    first_step,
    hear,
    keep_watch,
    waiting_since,
)
from sim.body import SimulatedBody
from sim.cave import generate_cave

TEAM = ("base", "r1", "r2")
CONFIG = RobotConfig(robot="r1", mission="m1", team=TEAM, lost_after=3.0, grace_steps=0, grace_seconds=2.0)


def _sight(now: float, *, at_home: Callable[[], bool] = lambda: False, **fields: object) -> Sight:
    """r1 waiting for a plan (no schedule), past its first cycle, at ``now``; ``fields`` change any of that."""
    base = Sight(robot="r1", is_base=False, settings=CONFIG, now=now, cycle=2, schedule=None, awaited={},
                 lost=frozenset(), regroup=False, mission_over=False, mission_ended=False, numbered=True,
                 longest_planning=0.5, base_planning_at=None, at_home=at_home)
    return dataclasses.replace(base, **fields)


def _vigil(now: float = 0.0) -> Vigil:
    return Vigil("r1", TEAM, grace=2.0, lost_after=3.0, now=now)


def _due() -> float:
    """How long r1 waits for a plan before it drives home (plan_overdue's bound, from CONFIG)."""
    planning = min(CONFIG.time_limit, 2 * 0.5)
    return CONFIG.plan_wait_cycles * (planning + CONFIG.plan_wait_steps * CONFIG.step_seconds) + 2.0 + 3.0


def test_a_robot_that_waits_too_long_for_a_plan_is_told_to_give_the_wait_up_and_names_nobody() -> None:
    v = _vigil()
    assert keep_watch(_sight(100.0), v) == [], "the wait begins"
    assert keep_watch(_sight(100.0 + _due() - 0.1), v) == []
    decisions = keep_watch(_sight(100.0 + _due() + 0.1), v)
    assert decisions == [Loss(frozenset(), f"no plan for cycle 2 within {_due():.3g} s of waiting")]


def test_home_after_the_last_plan_the_same_wait_ends_the_mission_and_the_home_is_asked_only_then() -> None:
    asked: list[float] = []

    def at_home() -> bool:
        asked.append(1.0)
        return True

    v = _vigil()
    assert keep_watch(_sight(100.0, at_home=at_home, mission_over=False), v) == []
    assert asked == [], "a robot that has a last plan to wait for is not asked where it stands"
    decisions = keep_watch(_sight(100.0 + _due() + 0.1, at_home=at_home, mission_over=True), v)
    assert len(decisions) == 1 and isinstance(decisions[0], MissionOver)
    assert "home after the mission's last plan" in decisions[0].reason


def test_a_teammate_given_up_and_heard_again_is_returned_and_the_sight_is_left_as_it_was() -> None:
    v = _vigil()
    sight = _sight(50.0, lost=frozenset({"r2"}), regroup=True)
    decisions = hear(sight, v, MessageFactory("m1", "r2").position("A", 7))
    assert decisions == [Returned("r2")]
    assert sight.lost == {"r2"}, "a Sight is a value: the runtime acts on the decision"
    assert v.silence("r2", 50.0) == 0.0, "what was heard is the rule's own memory"


def test_a_report_of_a_cycle_given_up_is_news_of_a_loss_of_the_cycle_only_when_nobody_is_silent() -> None:
    v = _vigil()
    base = MessageFactory("m1", "base")
    assert hear(_sight(1.0), v, base.position("0", 3, lost=["r2"], gave_up=2)) == [
        Loss(frozenset(), "base gave cycle 2 up")], "r2 was heard 1 s ago: not taken over"
    decisions = hear(_sight(10.0), v, base.position("0", 4, lost=["r2"], gave_up=2))
    assert decisions == [Loss(frozenset({"r2"}), "given up by base, and silent to r1 for over 3 s")]
    assert hear(_sight(10.0, regroup=True), v, base.position("0", 5, gave_up=2)) == [], "already regrouping"
    assert hear(_sight(10.0), v, base.position("0", 6, gave_up=1)) == [], "an earlier cycle"


def test_the_base_station_takes_a_robot_back_only_once_it_waits_on_the_map() -> None:
    asked: list[int] = []

    def mapped() -> frozenset[str]:
        asked.append(1)
        return frozenset({"0", "1"})

    roster = Roster(team=("r1",), lost=frozenset({"r2"}), mapped=mapped)
    v = Vigil("base", TEAM, grace=2.0, lost_after=3.0, now=0.0)
    sight = _sight(5.0, robot="base", is_base=True, lost=frozenset({"r2"}), roster=roster)
    r2 = MessageFactory("m1", "r2")
    assert hear(sight, v, r2.position("1", 9)) == [], "still driving home: judged when it waits"
    assert asked == [], "the map is not merged for that"
    assert hear(sight, v, r2.position("7", 9, idle=True)) == [], "waiting off the map"
    assert hear(sight, v, r2.position("1", 9, idle=True)) == [Returned("r2", at="1", step=9)]
    assert hear(dataclasses.replace(sight, mission_ended=True), v, r2.position("1", 9, idle=True)) == []


def test_the_base_station_plans_from_the_reports_of_its_team_on_its_map() -> None:
    roster = Roster(team=("r1", "r2"), lost=frozenset(), mapped=lambda: frozenset({"0", "1"}))
    reports = {"r1": ("1", 12, True, 30.0), "r2": ("9", 20, True, 31.0), "r3": ("0", 40, True, 32.0)}
    assert waiting_since(roster, reports, 30.5) == {}, "r2 waits off the map; r1 reported before"
    assert waiting_since(roster, reports, 30.0) == {"r1": "1"}
    assert first_step(roster, reports, 10) == 20, "not before r2's step: r3 is not of the team"
    assert first_step(None, reports, 10) == 10


def test_the_rules_leave_the_runtime_as_it_was_and_acting_on_their_decisions_gives_the_teammate_up() -> None:
    """A robot's runtime whose step's exchange waits for r2: r2 silent for the grace and lost_after is lost."""
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    clock = [1000.0]
    cfg = dataclasses.replace(CONFIG)
    rt = RobotRuntime(cfg, net.attach("r1", "m1"), SimulatedBody(world.network, "r1", world.base), clock=lambda: clock[0])
    try:
        rt.new_cycle(1, 0)
        sight = rt.sight()
        assert sight.now == 1000.0 and sight.numbered and sight.schedule is None and sight.lost == set()
        assert keep_watch(sight, rt.vigil) == [], "the wait for the plan begins"
        before = rt.snapshot()
        clock[0] += _due() + 1.0
        decisions = keep_watch(rt.sight(), rt.vigil)
        assert [type(d) for d in decisions] == [Loss] and not decisions[0].robots
        assert rt.snapshot() == before and not rt.regroup, "deciding changed nothing of the runtime"
        rt.act(decisions[0])
        assert rt.regroup and rt.lost == set(), "it gave the wait up, and names nobody lost"
        report = MessageFactory("m1", "base", first_seq=10).position(world.base, 0, lost=["r2"], gave_up=1)
        before = rt.snapshot()
        decisions = hear(rt.sight(), rt.vigil, report)
        assert decisions == [Loss(frozenset({"r2"}), "given up by base, and silent to r1 for over 3 s")]
        assert rt.snapshot() == before and rt.lost == set(), "r2 is not lost until the runtime acts"
        rt.act(Suspect("r2", 2.5))
        assert rt.snapshot() == before, "a suspicion is only logged"
        rt.act(decisions[0])
        assert rt.lost == {"r2"} and rt.snapshot()["lost"] == ["r2"]
        rt.act(Returned("r2"))
        assert rt.lost == set(), "heard again: counted on again"
    finally:
        net.close()
