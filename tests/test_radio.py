"""The radio medium: range at the sender's step, moves, fault injection with a seeded RNG, the decision log."""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cavex.errors import InvalidInput
from executive.comm.messages import BROADCAST, MessageFactory, encode
from executive.comm.zenoh_transport import MissionKeys, ZenohTransport
from sim.positions import PositionHistory, PositionReport
from sim.radio import REASONS, LinkFaults, LinkRule, Outage, Radio, RadioFaults, load_faults
from sim.world_service import WorldClient, WorldService, wait_for_world
from zenoh_helpers import chain_world, client, hub, new_mission, wait_until  # noqa: F401  (hub is a fixture)

ARRIVAL = 30.0
"""Seconds to wait for what must arrive (or be judged, or logged): it usually takes milliseconds, and a wait for
something that comes costs nothing more, so the bound only spares a loaded machine (CI's load: 2 s were too few)."""
RESEND_AFTER = 2.0
"""A copy not received by then is sent again (test_oneway_communication_arc_carries_one_direction_only)."""
RESEND_PROBE = 0.1
"""Seconds between the probes of :meth:`Setup._until_each_robot_is_reachable`."""


class Setup:
    """A radio on its own session, a position history the test controls, robot transports."""

    def __init__(self, stack: contextlib.ExitStack, endpoint: str, tmp: Path, faults: RadioFaults | None,
                 places: dict[str, str]) -> None:
        self.mission = new_mission()
        self.positions = PositionHistory()
        for robot, loc in places.items():
            self.positions.record(robot, 0, loc)
        self.log = tmp / "radio.jsonl"
        session = stack.enter_context(client(endpoint))
        self.radio = Radio(session, self.mission, chain_world().network, positions=self.positions,
                           faults=faults, log_path=self.log)
        stack.callback(self.radio.close)
        self.t = {r: stack.enter_context(ZenohTransport(r, self.mission, endpoint, liveliness=False)) for r in places}
        self.f = {r: MessageFactory(self.mission, r) for r in places}
        self._until_each_robot_is_reachable(endpoint)

    def _until_each_robot_is_reachable(self, endpoint: str) -> None:
        """Wait until the router routes to every robot's subscription (declared, it reaches the router a moment
        later: a copy the radio forwarded before was lost, under load). A session of its own (as the radio's)
        puts numbered probes on each robot's key, past the radio, until one arrives; then the robot takes the
        rest (in order, now that the route is there), so that none is left for the test."""
        keys, probe = MissionKeys(self.mission), MessageFactory(self.mission, "probe")
        with client(endpoint) as session:
            for robot, transport in self.t.items():
                put = 0
                got = None
                while got is None:
                    assert put < ARRIVAL / RESEND_PROBE, f"{robot} never became reachable"
                    put += 1
                    session.put(keys.rx(robot), encode(probe.info(robot, "probe", put, step=0)))
                    got = transport.recv(RESEND_PROBE)
                while got.payload != put:
                    got = transport.recv(ARRIVAL)
                    assert got is not None, f"probe {put} to {robot} never arrived"

    def send(self, sender: str, receiver: str, step: int | None = 0, payload: object = None) -> None:
        self.t[sender].send(self.f[sender].info(receiver, sender, payload, step=step))

    def settle(self, received: int, timeout: float = ARRIVAL) -> None:
        """Wait until the radio has judged ``received`` messages."""
        assert wait_until(lambda: self.radio.stats.received >= received, timeout)

    def log_lines(self) -> list[dict]:
        """The decision log, once it holds every decision counted so far.

        The radio forwards a copy before it writes the copy's log line, so a
        test that has just received a message waits for that line here.
        """
        def read() -> list[str]:
            return self.log.read_text().splitlines() if self.log.exists() else []

        stats = self.radio.stats
        wait_until(lambda: len(read()) >= stats.forwarded + stats.dropped, ARRIVAL)
        return [json.loads(line) for line in read()]


@pytest.fixture
def make(hub: str, tmp_path: Path) -> Iterator:  # noqa: F811
    with contextlib.ExitStack() as stack:
        def build(places: dict[str, str], faults: RadioFaults | None = None) -> Setup:
            return Setup(stack, hub, tmp_path, faults, places)

        yield build


def test_same_location_and_communication_edge_forward_beyond_drops(make) -> None:
    s = make({"a": "A", "b": "A", "c": "B", "d": "C"})
    s.send("a", "b")  # same location
    s.send("a", "c")  # across the communication edge A~B
    s.send("a", "d")  # A and C: no edge
    s.settle(3)
    assert s.t["b"].recv(ARRIVAL) is not None and s.t["c"].recv(ARRIVAL) is not None
    assert s.t["d"].recv(0.2) is None
    reasons = {line["receiver"]: (line["decision"], line["reason"]) for line in s.log_lines()}
    assert reasons == {"b": ("forward", "in_range"), "c": ("forward", "in_range"), "d": ("drop", "out_of_range")}
    line = next(x for x in s.log_lines() if x["receiver"] == "d")
    assert (line["sender_at"], line["receiver_at"], line["step"]) == ("A", "C", 0)


def test_oneway_communication_arc_carries_one_direction_only(make) -> None:
    s = make({"e": "E", "c": "C"})
    s.send("c", "e")
    sent = 0
    while sent < 3:  # a copy forwarded before c's subscription reached the router is lost (CI once): resend
        s.send("e", "c")
        sent += 1
        if s.t["c"].recv(RESEND_AFTER) is not None:
            break
    else:
        pytest.fail("c never received e's message across the arc E -> C")
    s.settle(1 + sent)
    assert s.t["e"].recv(0.2) is None
    decisions = sorted((x["sender"], x["decision"], x["reason"]) for x in s.log_lines())
    assert decisions == [("c", "drop", "out_of_range")] + [("e", "forward", "in_range")] * sent


def test_judged_at_the_step_the_message_carries(make) -> None:
    s = make({"a": "A", "b": "A"})
    s.positions.record("b", 1, "B")
    s.positions.record("b", 2, "C")  # b has moved A -> B -> C already
    s.send("a", "b", step=0, payload="step0")  # sent before the moves: both at A
    s.send("a", "b", step=1, payload="step1")  # b at B: across the edge
    s.send("a", "b", step=2, payload="step2")  # b at C: out of range
    s.send("a", "b", step=9, payload="step9")  # b has no step 9 yet: judged at its latest (C)
    s.send("a", "b", step=None, payload="now")  # no step: the latest positions
    s.settle(5)
    got = [s.t["b"].recv(ARRIVAL).payload, s.t["b"].recv(ARRIVAL).payload]
    assert got == ["step0", "step1"] and s.t["b"].recv(0.2) is None
    assert [x["receiver_at"] for x in s.log_lines()] == ["A", "B", "C", "C", "C"]


def test_a_receiver_lagging_behind_is_judged_at_its_latest_step_before(make) -> None:
    s = make({"a": "A", "b": "E"})
    s.positions.record("a", 3, "C")
    s.positions.record("b", 2, "D")  # b's latest step is 2; a is at step 3
    s.send("a", "b", step=3)  # judged C -> D (in range), not C -> E (only E -> C exists) nor A -> D
    s.settle(1)
    line = s.log_lines()[0]
    assert (line["sender_at"], line["receiver_at"], line["reason"]) == ("C", "D", "in_range")
    assert s.t["b"].recv(ARRIVAL) is not None


def test_unknown_robots_and_undecodable_bytes_are_logged_and_dropped(make, hub: str) -> None:  # noqa: F811
    s = make({"a": "A"})
    s.send("a", "ghost")
    s.settle(1)
    s.t["a"].send_raw("b", b"\x00 not a message")
    s.settle(2)
    # A valid message whose envelope names another sender than its key does.
    forged = encode(MessageFactory(s.mission, "z").heartbeat("a", step=0))
    s.t["a"].send_raw("a", forged)
    s.settle(3)
    lines = s.log_lines()
    assert [x["reason"] for x in lines] == ["unknown_robot", "undecodable", "undecodable"]
    assert "ghost" in lines[0]["detail"]
    assert "not UTF-8" in lines[1]["detail"] or "not JSON" in lines[1]["detail"]
    assert "disagrees with its key" in lines[2]["detail"]
    assert s.radio.stats.dropped == 3 and s.radio.stats.forwarded == 0


def test_broadcast_judges_every_other_robot(make) -> None:
    s = make({"a": "B", "b": "A", "c": "C", "d": "D"})
    s.t["a"].send(s.f["a"].heartbeat(BROADCAST, step=0))
    s.settle(1)
    assert s.t["b"].recv(ARRIVAL).kind == "heartbeat" and s.t["c"].recv(ARRIVAL).kind == "heartbeat"
    assert s.t["d"].recv(0.1) is None and s.t["a"].recv(0.05) is None
    assert sorted((x["receiver"], x["reason"]) for x in s.log_lines()) == [
        ("b", "in_range"), ("c", "in_range"), ("d", "out_of_range")
    ]


def test_a_message_stamped_before_a_move_is_judged_at_the_old_location(hub: str, tmp_path: Path) -> None:  # noqa: F811
    """Real moves in the world process: the message reaches the radio after the move, stamped with the step before."""
    mission = new_mission()
    with contextlib.ExitStack() as stack:
        session = stack.enter_context(client(hub))
        world = stack.enter_context(
            WorldService(session, chain_world(), mission, time_scale=0.02, robots=["a", "b"], log_dir=tmp_path)
        )
        a = stack.enter_context(ZenohTransport("a", mission, hub))
        b = stack.enter_context(ZenohTransport("b", mission, hub))
        fa = MessageFactory(mission, "a")
        wait_for_world(b.session, mission, timeout=10.0)  # the world's queryables have reached b
        mover = WorldClient(b.session, mission, "b")
        mover.move("B", 0)
        mover.move("C", 1)  # b is now at C (step 2), out of a's range
        assert world.position("b").location == "C"
        a.send(fa.info("b", "a", "old", step=0))  # stamped at step 0: both at A
        a.send(fa.info("b", "a", "new", step=2))  # stamped at step 2: A and C
        assert b.recv(ARRIVAL).payload == "old"
        assert b.recv(0.2) is None
        lines = [json.loads(x) for x in (tmp_path / "radio.jsonl").read_text().splitlines()]
        assert [(x["step"], x["receiver_at"], x["reason"]) for x in lines] == [(0, "A", "in_range"), (2, "C", "out_of_range")]


def reasons_for(faults: RadioFaults, hub: str, n: int = 60) -> list[tuple[str, int]]:  # noqa: F811
    """The decisions a radio with ``faults`` makes on ``n`` messages a -> b (judged in-process)."""
    positions = PositionHistory()
    positions.record("a", 0, "A")
    positions.record("b", 0, "A")
    mission = new_mission()
    data = [encode(MessageFactory(mission, "a").heartbeat("b", step=0)) for _ in range(n)]
    with client(hub) as session, Radio(session, mission, chain_world().network, positions=positions, faults=faults) as r:
        key = MissionKeys(mission).tx("a", "b")
        return [(d.reason, d.copy) for msg in data for d in r.handle(key, msg)]


def test_faults_follow_the_seed(hub: str) -> None:  # noqa: F811
    faults = RadioFaults(seed=3, default=LinkFaults(loss=0.4, duplicate=0.3))
    first = reasons_for(faults, hub)
    assert first == reasons_for(faults, hub)
    assert first != reasons_for(faults.model_copy(update={"seed": 4}), hub)
    assert {r for r, _ in first} == {"in_range", "loss"}
    assert any(c == 2 for _, c in first)  # some messages were duplicated


def test_loss_and_duplication_reach_the_receiver(make) -> None:
    s = make({"a": "A", "b": "A", "c": "A"}, RadioFaults(
        seed=1, links=[LinkRule(sender="a", receiver="b", duplicate=1.0), LinkRule(sender="a", receiver="c", loss=1.0)]
    ))
    for i in range(5):
        s.send("a", "b", payload=i)
        s.send("a", "c", payload=i)
    s.settle(10)
    got = sorted(m.payload for m in iter(lambda: s.t["b"].recv(0.3), None))
    assert got == sorted(list(range(5)) * 2)
    assert s.t["c"].recv(0.1) is None
    assert s.radio.stats.duplicated == 5 and s.radio.stats.reasons["loss"] == 5


def test_delay_holds_messages_back(make) -> None:
    s = make({"a": "A", "b": "A"}, RadioFaults(default=LinkFaults(delay=0.25, jitter=0.05)))
    start = time.monotonic()
    s.send("a", "b")
    assert s.t["b"].recv(ARRIVAL) is not None
    assert 0.25 <= time.monotonic() - start < 1.0
    assert 0.25 <= s.log_lines()[0]["delay"] <= 0.30


def test_reordering_lets_later_messages_overtake(make) -> None:
    s = make({"a": "A", "b": "A"}, RadioFaults(seed=2, default=LinkFaults(reorder=0.5, reorder_delay=0.1)))
    for i in range(20):
        s.send("a", "b", payload=i)
    got = [s.t["b"].recv(ARRIVAL).payload for _ in range(20)]
    assert sorted(got) == list(range(20)) and got != list(range(20))


def test_scheduled_outages_by_step_by_time_and_by_link(make) -> None:
    faults = RadioFaults(outages=[
        Outage(robot="b", start=1, end=3, unit="steps"),
        Outage(link=("a", "c"), start=0, end=0.3),
    ])
    s = make({"a": "A", "b": "A", "c": "A"}, faults)
    for step in (0, 1, 2, 3):
        s.send("a", "b", step=step, payload=step)
    s.settle(4)
    s.send("c", "a", payload="early")  # the a-c link is out for the first 0.3 s, both ways
    s.settle(5)
    assert [s.t["b"].recv(ARRIVAL).payload, s.t["b"].recv(ARRIVAL).payload] == [0, 3]
    assert s.t["a"].recv(0.05) is None
    time.sleep(max(0.0, 0.32 - (s.radio.clock() - s.radio._t0)))
    s.send("c", "a", payload="late")
    assert s.t["a"].recv(ARRIVAL).payload == "late"
    lines = s.log_lines()
    assert [x["reason"] for x in lines] == ["in_range", "outage", "outage", "in_range", "outage", "in_range"]
    assert "robot b" in lines[1]["detail"] and "link" in lines[4]["detail"]


def test_every_decision_is_logged_and_counted(make) -> None:
    s = make({"a": "A", "b": "A", "c": "C"}, RadioFaults(seed=5, default=LinkFaults(loss=0.5)))
    for i in range(30):
        s.send("a", "b" if i % 2 else "c", payload=i)
    s.t["a"].send_raw("b", b"junk")
    s.settle(31)
    lines = s.log_lines()
    stats = s.radio.stats
    assert len(lines) == stats.forwarded + stats.dropped == 31
    assert all(x["reason"] in REASONS for x in lines)
    counted = {r: sum(1 for x in lines if x["reason"] == r) for r in REASONS}
    assert {r: n for r, n in counted.items() if n} == dict(stats.reasons)
    assert counted["out_of_range"] == 15 and counted["undecodable"] == 1
    assert counted["loss"] + counted["in_range"] == 15 and counted["loss"] > 0
    assert all(x["decision"] == ("forward" if x["reason"] == "in_range" else "drop") for x in lines)


def test_a_message_counts_as_received_once_its_decisions_are_logged(make) -> None:
    s = make({"a": "A", "b": "A", "d": "D"})
    for i in range(1, 21):
        s.send("a", "b" if i % 2 else "d", payload=i)
        s.settle(i)
        written = s.log.read_text().splitlines()  # read at once: no waiting for the log
        assert len(written) == i and json.loads(written[-1])["receiver"] == ("b" if i % 2 else "d")
    assert [s.t["b"].recv(ARRIVAL).payload for _ in range(10)] == list(range(1, 21, 2))
    s.radio.close()
    s.send("a", "b")  # a closed radio neither judges nor forwards
    assert s.t["b"].recv(0.2) is None and s.radio.stats.received == 20


def test_a_standalone_radio_follows_the_world_position_reports(hub: str) -> None:  # noqa: F811
    mission = new_mission()
    keys = MissionKeys(mission)
    with client(hub) as session, Radio(session, mission, chain_world().network) as radio:
        for robot, loc, to in (("a", "A", None), ("b", "B", "C")):
            session.put(keys.pos(robot), PositionReport(robot=robot, location=loc, step=0, moving_to=to).model_dump_json())
        session.put(keys.pos("b"), b"not a report")
        assert wait_until(lambda: radio.positions.robots() == ["a", "b"])
        assert radio.positions.at("b", 0) == "B" and radio.positions.at("b", 1) == "C"


def test_fault_rules_apply_in_order_and_files_are_checked(tmp_path: Path) -> None:
    faults = RadioFaults(default=LinkFaults(delay=0.1, loss=0.2), links=[
        LinkRule(sender="a", loss=0.9),
        LinkRule(sender="a", receiver="b", oneway=True, delay=0.5),
    ])
    assert faults.for_link("a", "b") == LinkFaults(delay=0.5, loss=0.9)
    assert faults.for_link("b", "a") == LinkFaults(delay=0.1, loss=0.9)  # rule 1 matches both ways
    assert faults.for_link("c", "d") == LinkFaults(delay=0.1, loss=0.2)
    good = tmp_path / "faults.json"
    good.write_text(
        json.dumps({"seed": 7, "default": {"loss": 0.1}, "outages": [{"robot": "r1", "start": 2, "end": 5, "unit": "steps"}]})
    )
    assert load_faults(good).outages[0].robot == "r1"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"default": {"loss": 1.5}, "outages": [{"robot": "r1", "link": ["a", "b"], "start": 3, "end": 1}]}))
    with pytest.raises(InvalidInput) as info:
        load_faults(bad)
    text = str(info.value)
    assert "default.loss" in text and "outages[0]" in text and "exactly one" in text and "end" in text


def test_a_silence_of_some_seconds_begins_at_the_first_copy_of_its_step() -> None:
    """``seconds`` with ``unit: steps``: load-independent timing for the lost-robot tests (issue 20)."""
    from sim.radio import Outage

    o = Outage(robot="r2", start=57, unit="steps", seconds=2.5)
    assert not o.covers("r1", "r2", 100.0, 56)  # before the step: nothing yet, however late
    assert not o.covers("r1", "r3", 101.0, 60)  # others' copies neither start nor meet it
    assert o.covers("r1", "r2", 102.0, 57)  # the first copy at step 57 starts it ...
    assert o.covers("r2", "base", 104.4, 58) and o.covers("r2", "base", 104.4, 3)  # ... for 2.5 s, whatever the step
    assert not o.covers("r2", "base", 104.5, 59)
    assert "2.5 seconds from step 57 (from 102.00 s)" in o.window()


def test_an_outage_gives_end_or_seconds_and_seconds_only_with_steps() -> None:
    import pytest

    from cavex.errors import InvalidInput
    from planner.validation import parse_model
    from sim.radio import Outage

    for bad, field in (({"start": 1}, "end"), ({"start": 1, "end": 3, "unit": "steps", "seconds": 2}, "end"),
                       ({"start": 1, "seconds": 2}, "seconds")):
        with pytest.raises(InvalidInput, match=field):
            parse_model(Outage, {"robot": "r2", **bad}, "faults.json")
