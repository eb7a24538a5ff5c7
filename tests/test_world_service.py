"""The world process over Zenoh: moves along edges, refused moves, sensing, published positions, joining."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cavex.errors import TransportError
from executive.comm.zenoh_transport import MissionKeys, ZenohTransport
from sim.positions import PositionReport
from sim.world_service import WorldClient, WorldRefused, WorldService, wait_for_world
from zenoh_helpers import chain_world, client, hub, new_mission, wait_until  # noqa: F401  (hub is a fixture)

ROOT = Path(__file__).resolve().parents[1]

MOVE = 0.1
"""Seconds one move takes in these tests (step_seconds 1.0, time_scale 0.1)."""


class Setup:
    def __init__(self, stack: contextlib.ExitStack, endpoint: str) -> None:
        self.mission = new_mission()
        self.keys = MissionKeys(self.mission)
        self.session = stack.enter_context(client(endpoint))
        self.reports: list[PositionReport] = []
        self.robot_session = stack.enter_context(client(endpoint))
        sub = self.robot_session.declare_subscriber(
            self.keys.pos("*"), lambda s: self.reports.append(PositionReport.model_validate_json(s.payload.to_bytes()))
        )
        stack.callback(sub.undeclare)
        self.world = stack.enter_context(
            WorldService(self.session, chain_world(), self.mission, time_scale=MOVE, robots=["r1"])
        )
        wait_for_world(self.robot_session, self.mission, timeout=10.0)  # its queryables have reached the robot's session
        self.r1 = WorldClient(self.robot_session, self.mission, "r1", timeout=2.0)


@pytest.fixture
def w(hub: str) -> Iterator[Setup]:  # noqa: F811
    with contextlib.ExitStack() as stack:
        yield Setup(stack, hub)


def test_move_along_an_edge_takes_the_step_time_and_is_published(w: Setup) -> None:
    assert w.r1.position().location == "A"
    start = time.monotonic()
    w.r1.move("B", 0)
    took = time.monotonic() - start
    assert MOVE <= took < MOVE + 0.5
    here = w.r1.position()
    assert (here.location, here.step, here.moving_to) == ("B", 1, None)
    assert w.world.history.records("r1") == [(0, "A"), (1, "B")]
    assert wait_until(lambda: bool(w.reports) and w.reports[-1].location == "B")
    assert [(r.location, r.step, r.moving_to) for r in w.reports[-2:]] == [("A", 0, "B"), ("B", 1, None)]


def test_position_during_a_move_names_the_target(w: Setup) -> None:
    mover = threading.Thread(target=w.r1.move, args=("B", 0))
    mover.start()
    try:
        assert wait_until(lambda: w.world.position("r1").moving_to == "B", timeout=1.0)
        during = w.r1.position()
        assert (during.location, during.step, during.moving_to) == ("A", 0, "B")
        with pytest.raises(WorldRefused, match="already moving"):
            w.r1.move("B", 0)
        with pytest.raises(WorldRefused, match="cannot sense while moving"):
            w.r1.sense()
    finally:
        mover.join(timeout=2.0)
    assert w.r1.position().location == "B"


@pytest.mark.parametrize(
    "to, step, reason",
    [
        ("C", 0, "no mobility edge from 'A' to 'C'"),
        ("Q", 0, "unknown location 'Q'"),
        ("B", -1, "step must be a whole number"),
    ],
)
def test_refused_moves_say_why(w: Setup, to: str, step: int, reason: str) -> None:
    with pytest.raises(WorldRefused) as info:
        w.r1.move(to, step)
    assert reason in info.value.reason and info.value.operation == "move" and info.value.robot == "r1"
    assert w.r1.position().location == "A"


def test_oneway_edges_and_stale_steps_are_refused(w: Setup) -> None:
    w.world.time_scale = 0.0  # instant moves for this walk
    for step, to in enumerate("BCE"):  # C -> E is a oneway shortcut
        w.r1.move(to, step)
    assert w.r1.position().location == "E"
    with pytest.raises(WorldRefused, match="no mobility edge from 'E' to 'C'"):
        w.r1.move("C", 3)
    with pytest.raises(WorldRefused, match="step 1 is before the robot's latest step 3"):
        w.r1.move("D", 1)
    w.r1.move("D", 7)  # a robot may have waited: a later step is fine
    assert w.world.history.records("r1")[-2:] == [(7, "E"), (8, "D")]


def test_waiting_in_place_is_answered_at_once(w: Setup) -> None:
    start = time.monotonic()
    w.r1.move("A", 0)
    assert time.monotonic() - start < MOVE
    assert w.world.history.records("r1") == [(0, "A")]


def test_sensing_shows_the_neighbourhood(w: Setup) -> None:
    w.world.time_scale = 0.0
    w.r1.move("B", 0)
    w.r1.move("C", 1)
    seen = w.r1.sense()
    assert (seen["robot"], seen["location"], seen["step"]) == ("r1", "C", 2)
    assert [loc["id"] for loc in seen["locations"]] == ["B", "C", "D", "E"]
    assert {(e["u"], e["v"], e["oneway"]) for e in seen["mobility_edges"]} == {
        ("B", "C", False), ("C", "D", False), ("C", "E", True)
    }
    assert {(e["u"], e["v"], e["oneway"]) for e in seen["communication_edges"]} == {
        ("B", "C", False), ("C", "D", False), ("E", "C", True)
    }
    assert seen["locations"][0]["xy"] == [50.0, 0.0]


def test_robots_join_at_the_base_by_liveliness_or_first_request(w: Setup, hub: str) -> None:  # noqa: F811
    with ZenohTransport("r7", w.mission, hub):
        assert wait_until(lambda: "r7" in w.world.robots())
    assert w.world.position("r7").location == "A"
    late = WorldClient(w.robot_session, w.mission, "r9")
    assert late.sense()["location"] == "A"
    assert w.world.robots() == ["r1", "r7", "r9"]
    info = w.r1.info()
    assert info["base"] == "A" and info["move_seconds"] == pytest.approx(MOVE) and info["mission"] == w.mission
    assert wait_for_world(w.robot_session, w.mission)["world"] == "test-chain"


def test_all_positions_at_once_and_bad_requests(w: Setup) -> None:
    got = {}
    for reply in w.robot_session.get(w.keys.world("position", "*"), timeout=2.0):
        report = PositionReport.model_validate_json(reply.ok.payload.to_bytes())
        got[report.robot] = report.location
    assert got == {"r1": "A"}
    for payload, reason in ((b"not json", "not JSON"), (b"[1]", "JSON object"), (b'{"to": "B"}', "move needs")):
        replies = list(w.robot_session.get(w.keys.world("move", "r1"), payload=payload, timeout=2.0))
        assert len(replies) == 1 and replies[0].err is not None
        assert reason in replies[0].err.payload.to_string()


def test_no_world_is_a_transport_error(hub: str) -> None:  # noqa: F811
    with client(hub) as session:
        lonely = WorldClient(session, new_mission(), "r1", timeout=0.2)
        with pytest.raises(TransportError, match="no answer to sense"):
            lonely.sense()
        with pytest.raises(TransportError, match="no world answers"):
            wait_for_world(session, new_mission(), timeout=0.2)


def test_closing_refuses_a_move_under_way(hub: str) -> None:  # noqa: F811
    mission = new_mission()
    with client(hub) as session, client(hub) as robot:
        world = WorldService(session, chain_world(), mission, time_scale=5.0, robots=["r1"])
        errors: list[BaseException] = []
        wait_for_world(robot, mission, timeout=10.0)
        mover = WorldClient(robot, mission, "r1", timeout=1.0)
        mover.info()

        def move() -> None:
            try:
                mover.move("B", 0)
            except BaseException as exc:  # any error: collected for the assertion
                errors.append(exc)

        thread = threading.Thread(target=move)
        thread.start()
        assert wait_until(lambda: world.position("r1").moving_to == "B")
        world.close()
        thread.join(timeout=3.0)
        assert len(errors) == 1 and isinstance(errors[0], WorldRefused) and "shutting down" in str(errors[0])


@pytest.mark.slow
def test_cavex_hub_and_world_commands_serve_and_stop_on_signals(tmp_path) -> None:
    world_file = tmp_path / "world.json"
    world_file.write_text(chain_world().model_dump_json())
    cavex = [sys.executable, "-m", "cavex"]
    procs: list[subprocess.Popen[str]] = []
    try:
        hub_proc = subprocess.Popen([*cavex, "hub"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(hub_proc)
        endpoint = hub_proc.stdout.readline().strip()  # type: ignore[union-attr]
        assert endpoint.startswith("tcp/127.0.0.1:")
        mission = new_mission()
        world_proc = subprocess.Popen(
            [*cavex, "world", str(world_file), "--mission", mission, "--connect", endpoint, "--time-scale", "0",
             "--robot", "r1", "--log-dir", str(tmp_path / "logs")],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        procs.append(world_proc)
        assert f"for mission {mission}" in world_proc.stdout.readline()  # type: ignore[union-attr]
        with client(endpoint) as session:
            wait_for_world(session, mission, timeout=10.0)
            robot = WorldClient(session, mission, "r1")
            robot.move("B", 0)
            assert robot.position().location == "B"
        world_proc.send_signal(signal.SIGINT)
        _, err = world_proc.communicate(timeout=5.0)
        assert world_proc.returncode == 0 and "world stopped" in err
        hub_proc.send_signal(signal.SIGTERM)
        _, err = hub_proc.communicate(timeout=5.0)
        assert hub_proc.returncode == 0 and f"hub {endpoint} stopped" in err
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def _swap(w: Setup, robot: str, body: dict[str, object]) -> list[object]:
    """One swap query as a robot's transport asks it: the answer, or the world's refusal as WorldRefused."""
    out: list[object] = []
    for reply in w.robot_session.get(w.keys.world("swap", robot), payload=json.dumps(body).encode(), timeout=10.0):
        if reply.ok is None:
            raise WorldRefused(robot, "swap", reply.err.payload.to_string() if reply.err is not None else "?")
        out.append(json.loads(reply.ok.payload.to_bytes()))
    return out


def test_a_round_of_swaps_over_zenoh_answers_each_explorer_with_the_other_s(w: Setup) -> None:
    w.world.place("r2")
    got: dict[str, list[object]] = {}
    other = threading.Thread(target=lambda: got.setdefault("r2", _swap(w, "r2", {"step": 0, "peers": {"r1": 0},
                                                                                   "swap": {"robot": "r2"}})))
    other.start()
    got["r1"] = _swap(w, "r1", {"step": 0, "peers": {"r2": 0}, "swap": {"robot": "r1"}})
    other.join(10.0)
    assert got == {"r1": [[{"robot": "r2"}]], "r2": [[{"robot": "r1"}]]}
    assert _swap(w, "r1", {"step": 1, "leave": True}) == [[]]


@pytest.mark.parametrize("body, reason", [
    ({"step": -1, "leave": True}, "swap needs a whole step >= 0"),
    ({"step": 0, "peers": ["r2"], "swap": {}}, 'swap needs {"step": k, "peers"'),
    ({"step": 0, "peers": {"r2": 0}}, 'swap needs {"step": k, "peers"'),
])
def test_a_malformed_swap_is_refused_and_says_why(w: Setup, body: dict[str, object], reason: str) -> None:
    with pytest.raises(WorldRefused) as info:
        _swap(w, "r1", body)
    assert reason in info.value.reason
    assert w.world.rounds.waiting() == 0 and not w.world.rounds.posts
