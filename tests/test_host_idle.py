"""A robot waiting for a plan (conftest's `waiting`) naps until its next heartbeat; anything under way keeps the short nap."""

from __future__ import annotations

from executive.comm.messages import MessageFactory
from executive.robot.host import RobotHost


def test_a_robot_waiting_for_a_plan_naps_until_its_heartbeat(waiting) -> None:
    rt, host = waiting.rt, waiting.host
    assert rt.schedule is None and rt.heartbeat.quiet()
    rt.heartbeat.hurry()
    rt.watch()  # sends the first heartbeat
    nap = host._idle_wait()
    assert 0.5 < nap <= RobotHost.QUIET_WAIT, nap


def test_something_under_way_keeps_the_short_nap(waiting) -> None:
    rt, host = waiting.rt, waiting.host
    rt.regroup = True
    assert not rt.heartbeat.quiet()
    assert host._idle_wait() <= RobotHost.IDLE_WAIT


def test_only_messages_that_matter_wake_a_quiet_robot(waiting) -> None:
    rt = waiting.rt
    factory = MessageFactory("m1", "r2")
    rt.wake.clear()
    rt.on_message(factory.position("A", 0, idle=True))
    assert not rt.wake.is_set() and rt.teammates.reports["r2"][0] == "A"  # recorded, read at the next turn
    rt.on_message(factory.heartbeat("r1", step=0))
    assert rt.wake.is_set()
    rt.wake.clear()
    rt.regroup = True  # the base station waits for the survivors' reports: they wake it
    rt.on_message(factory.position("A", 1, idle=True))
    assert rt.wake.is_set()


def test_a_waiting_robot_reports_less_often_but_well_within_lost_after(waiting) -> None:
    rt = waiting.rt
    rt.heartbeat.hurry()
    rt.watch()
    assert 2.5 < rt.heartbeat.until_next() <= rt.config.quiet_heartbeat_interval
    rt.regroup = True  # under way again: every heartbeat_interval
    rt.heartbeat.hurry()
    rt.watch()
    assert rt.heartbeat.until_next() <= rt.config.heartbeat_interval
    rt.regroup = False
    rt.config.lost_after = 4.5  # a short lost_after caps the quiet interval at a third of it
    rt.heartbeat.hurry()
    rt.watch()
    assert rt.heartbeat.until_next() <= 1.5
