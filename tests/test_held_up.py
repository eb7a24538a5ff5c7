"""A teammate held up by a silent partner is not given up for it (issue 20: the CI failure of the lossy-team mission).

tests/test_lost_robot_processes.py failed once: the base station gave up r3
as well as r2, killed for good. r3 was alive: its plan had it wait for r2,
out of the base station's range, then give r2 up and drive home. The base
station, expecting r3's delivery meanwhile, put r3's loss off only once, by
the grace and ``lost_after``: on a loaded machine the drive home alone took
longer (17 s for seven moves in the runs measured). Here the base station's
clock is driven by hand and r3's report arrives late on purpose.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest

from executive.comm.messages import MessageFactory
from executive.comm.transport import InMemoryNetwork
from executive.robot.runtime import RobotConfig, RobotRuntime
from executive.robot.vigil import keep_watch
from last_plan import at_the_check_ins
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from sim.body import SimulatedBody

TEAM = ("base", "r1", "r2", "r3")
GRACE, LOST_AFTER, REGROUP = 1.0, 3.0, 60.0


class Clock:
    """A monotonic clock moved by hand."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


Station = tuple[RobotRuntime, Clock]
"""What the fixture yields: the base station's runtime and its clock."""


def _corridor() -> Network:
    edges = [(i, i + 1) for i in range(5)]
    return Network(
        locations=[Location(id=str(i)) for i in range(6)],
        mobility_edges=[MobilityEdge(u=str(a), v=str(b)) for a, b in edges],
        communication_edges=[CommunicationEdge(u=str(a), v=str(b)) for a, b in edges],
    )


@contextlib.contextmanager
def _station(positions: dict[str, str]) -> Iterator[Station]:
    """The base station at 0 at the last step of a last plan (a homing plan on a corridor 0-5), awaiting check-ins."""
    net_radio = InMemoryNetwork()
    clock = Clock()
    cfg = RobotConfig(robot="base", mission="m1", team=TEAM, lost_after=LOST_AFTER, grace_steps=0,
                      grace_seconds=GRACE, regroup_timeout=REGROUP)
    net = _corridor()
    rt = RobotRuntime(cfg, net_radio.attach("base", "m1"), SimulatedBody(net, "base", "0"), clock=clock)
    try:
        rt.planning.initial_knowledge(list(TEAM))
        at_the_check_ins(rt, net, {"base": "0", **positions}, "0")  # the base station expects every robot of the plan now
        yield rt, clock
    finally:
        net_radio.close()


@pytest.fixture
def station() -> Iterator[Station]:
    """The plan has the base station hand the plan to r3 at 1, and r3 hand it on to r2 at 3: r3 waits for r2, out
    of the base station's range, before it comes home. r1 (not in this plan) is home, and heard."""
    with _station({"r3": "1", "r2": "3"}) as (rt, clock):
        assert rt.schedule is not None
        assert {(c.sender, c.receiver) for c in rt.schedule.messages(1).communications} == {("r3", "r2")}
        yield rt, clock


def _watch(rt: RobotRuntime, clock: Clock, until: float, *, heard: tuple[str, ...] = ()) -> None:
    """Keep watch, a turn every 0.25 s, until ``until`` seconds after the start; ``heard`` report at every turn."""
    start = 1000.0
    factories = [MessageFactory("m1", r, first_seq=int(clock.now * 1000)) for r in heard]  # newer each call
    while clock.now < start + until:
        clock.now += 0.25
        for f in factories:
            rt.on_message(f.position("0", rt.global_step()))
        with rt.lock:
            for decision in keep_watch(rt.sight(), rt.vigil):  # vigil decides, the runtime acts
                rt.act(decision)


def _lost(rt: RobotRuntime) -> set[str]:
    assert rt.station is not None
    return set(rt.station.lost)


def test_a_teammate_held_up_by_a_silent_partner_is_not_given_up_while_it_may_still_be_driving_home(station: Station) -> None:
    rt, clock = station
    # r2 is dead, r3 waits for it: both silent to the base station; r1 is home and heard
    _watch(rt, clock, 4 * (GRACE + LOST_AFTER), heard=("r1",))  # twice what the old single put-off allowed
    assert _lost(rt) == set(), "r3 may be held up by r2, and r2 by r3: neither is given up yet"
    # r3 gave r2 up, drove home at a loaded machine's pace, and says so
    r3 = MessageFactory("m1", "r3", first_seq=10**9)
    rt.on_message(r3.position("0", rt.global_step(), lost=["r2"], gave_up=3))
    assert _lost(rt) == {"r2"}, "r2 is taken over on r3's word: nobody else may hold it up"
    assert rt.regroup and "r3" not in rt.lost


def test_teammates_held_up_by_each_other_are_given_up_when_a_survivor_would_have_come_home(station: Station) -> None:
    rt, clock = station
    _watch(rt, clock, GRACE + LOST_AFTER + REGROUP - 1.0, heard=("r1",))
    assert _lost(rt) == set()
    _watch(rt, clock, GRACE + LOST_AFTER + REGROUP + 1.0, heard=("r1",))
    assert _lost(rt) == {"r2", "r3"}, "the wait is bounded: a mission never hangs on two silent robots"


def test_a_teammate_held_up_is_given_up_lost_after_once_its_partner_is_heard(station: Station) -> None:
    rt, clock = station
    _watch(rt, clock, 2 * (GRACE + LOST_AFTER), heard=("r1",))
    assert _lost(rt) == set()
    _watch(rt, clock, 2 * (GRACE + LOST_AFTER) + LOST_AFTER + 0.5, heard=("r1", "r3"))  # r3 is back: r2's silence is its own
    assert _lost(rt) == {"r2"}


def test_a_loss_reported_by_a_partner_is_not_taken_over_for_robots_that_may_hold_each_other_up(station: Station) -> None:
    rt, clock = station
    _watch(rt, clock, GRACE, heard=("r1",))
    clock.now += LOST_AFTER + 1.0  # r2 and r3 silent to the base station for over lost_after, as planned
    r1 = MessageFactory("m1", "r1", first_seq=10**9)
    rt.on_message(r1.position("0", rt.global_step(), lost=["r2", "r3"], gave_up=3))
    assert rt.regroup, "r1 gave the cycle up: so does the base station"
    assert _lost(rt) == set(), "r3 may be waiting for r2 out of range, or r2 for r3: one partner's view is not enough"
    r3 = MessageFactory("m1", "r3", first_seq=10**9)
    rt.on_message(r3.position("0", rt.global_step(), idle=True, lost=["r2"], gave_up=3))  # r3 home, alive
    assert _lost(rt) == {"r2"}


def test_a_loss_reported_is_taken_over_though_another_partner_of_the_lost_robot_is_still_on_its_way(station: Station) -> None:
    rt, clock = station
    _watch(rt, clock, GRACE, heard=("r1",))
    clock.now += LOST_AFTER + 1.0  # r3, alive, still drives home out of range: silent to the base station too
    r1 = MessageFactory("m1", "r1", first_seq=10**9)
    rt.on_message(r1.position("0", rt.global_step(), lost=["r2"], gave_up=3))
    assert _lost(rt) == {"r2"}, "nobody given up may hold r2 up: r1's word and the base station's own silence suffice"


def test_a_teammate_heard_whose_exchange_never_completes_is_given_up_in_the_end() -> None:
    """Found by bench/chaos.py (seed 8): the radio carried r1's reports but not the plan the base station re-sent to
    it; each heard the other, and the mission hung. Here r1 is heard all along and never checks in."""
    with _station({"r1": "0"}) as (rt, clock):
        stall = GRACE + LOST_AFTER + REGROUP  # what the base station gives a held-up robot, after the grace and lost_after
        _watch(rt, clock, stall - 1.0, heard=("r1",))
        assert _lost(rt) == set() and not rt.regroup
        _watch(rt, clock, stall + 1.0, heard=("r1",))
        assert _lost(rt) == {"r1"} and rt.regroup
        assert "one way" in rt.station.lost["r1"][1]


def test_a_replayed_report_is_no_sign_of_life_and_no_word_of_where_a_robot_waits(station: Station) -> None:
    """Found by bench/chaos.py (seeds 12 and 20, with a rogue replaying what it overheard): a dead robot stayed
    'heard', and a robot's old report 'waiting at 1' made every plan start it where it no longer stood."""
    rt, clock = station
    r2 = MessageFactory("m1", "r2", first_seq=10)
    old = r2.position("1", 30, idle=True)
    rt.on_message(old)
    rt.on_message(r2.position("0", 35, idle=True))  # then it drove home and said so
    clock.now += 20.0
    rt.on_message(old)  # the rogue's replay of the first (a valid signature: it is a copy)
    assert rt.teammates.reports["r2"][0] == "0"
    assert rt.vigil.silence("r2", clock.now) >= 20.0


def test_a_teammate_waiting_for_one_that_is_held_up_in_turn_is_not_given_up() -> None:
    """CI again: r3 waited for r1, which waited for r2 (killed); the base station heard r1 and gave r3 up while r3
    was on its way home. The base station hands the plan to r3, r3 to r1, r1 to r2, along the corridor."""
    with _station({"r3": "1", "r1": "3", "r2": "5"}) as (rt, clock):
        assert rt.schedule is not None
        hands = {(c.sender, c.receiver) for k in range(rt.schedule.last + 1) for c in rt.schedule.messages(k).communications
                 if c.info == "m"}
        assert {("r3", "r1"), ("r1", "r2")} <= hands, hands
        _watch(rt, clock, 2 * (GRACE + LOST_AFTER), heard=("r1",))  # r1 is heard: it is r2 that holds the chain up
        assert "r3" not in _lost(rt), "r3 may wait for r1, which waits for r2"
