"""The runtime's components on their own: each owns its state, and works with real collaborators.

The couriers keep one numbering over the cycles and jump it after a restart;
the checkpoints gather every component's part and take it back in order; the
driver numbers the robot's own moves after each other, pushes the next cycle's
start, and drives home over the maps it is told of; the heartbeat paces the
reports.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx

from executive.comm.store import InformationStore, MapFragment
from executive.comm.transport import InMemoryNetwork
from executive.robot.checkpoint import CheckpointFile
from executive.robot.couriers import RESTART_SEQ_GAP, Couriers
from executive.robot.driving import Driver
from executive.robot.heartbeat import Heartbeat
from executive.robot.runtime import RobotConfig, RobotRuntime
from planner.network import Network
from sim.body import SimulatedBody
from sim.cave import World, generate_cave

TEAM = ("base", "r1", "r2")


def _runtime(world: World, robot: str = "r1", net: InMemoryNetwork | None = None) -> RobotRuntime:
    net = net or InMemoryNetwork()
    return RobotRuntime(RobotConfig(robot=robot, mission="m1", team=TEAM), net.attach(robot, "m1"),
                        SimulatedBody(world.network, robot, world.base))


def test_couriers_number_every_cycle_alike_and_keep_the_last_two_finished() -> None:
    net = InMemoryNetwork()
    couriers = Couriers(RobotConfig(robot="r1", mission="m1"), net.attach("r1", "m1"), time.monotonic, persist=lambda: None)
    first = couriers.open(InformationStore("r1"), None)
    first.factory.position("0", 0)  # numbers 0 and 1 go out in cycle 1
    first.factory.position("0", 1)
    second = couriers.open(InformationStore("r1"), (0, 5))
    third = couriers.open(InformationStore("r1"), (6, 9))
    fourth = couriers.open(InformationStore("r1"), (10, 12))
    assert first.factory is second.factory is third.factory is fourth.factory, "one numbering for the mission"
    assert fourth.factory.position("0", 13).seq == 2
    assert couriers.of_step(3) is None, "cycle 1's courier is no longer kept"
    assert couriers.of_step(7) is second and couriers.of_step(12) is third and couriers.of_step(13) is None
    assert couriers.current is fourth


def test_couriers_taken_back_from_a_checkpoint_number_past_the_restart_gap() -> None:
    net = InMemoryNetwork()
    config = RobotConfig(robot="r1", mission="m1")
    couriers = Couriers(config, net.attach("r1", "m1"), time.monotonic, persist=lambda: None)
    store = InformationStore("r1")
    couriers.open(store, None).factory.position("0", 0)
    part = couriers.checkpoint_part()
    assert part["seq"] == 1 and part["ledger"] is not None
    again = Couriers(config, InMemoryNetwork().attach("r1", "m1"), time.monotonic, persist=lambda: None)  # a new process
    again.take_back(part)
    resumed = again.resume(store, part["ledger"])
    assert again.factory is resumed.factory
    assert resumed.factory.position("0", 1).seq == 1 + RESTART_SEQ_GAP


def test_a_checkpoint_gathers_every_part_and_a_restart_takes_them_back(tmp_path: Path) -> None:
    world = generate_cave(12, seed=3)
    rt = _runtime(world)
    rt.new_cycle(1, 4)
    rt.driver.own_step(3)  # a drive of its own of 3 steps: the next cycle starts after it
    assert (rt.driver.walk_step, rt.driver.busy_until, rt.next_start) == (7, 7, 7)
    file = CheckpointFile(tmp_path, "r1", "m1")
    rt.checkpoints.attach(file)
    rt.save()
    assert file.writes == 0, "nothing is written before the engine's part is known"
    rt.checkpoints.keep_engine('{"engine": "text"}')
    rt.save()
    saved = file.load()
    assert saved is not None and saved.body["engine"] == '{"engine": "text"}'
    data = saved.body["runtime"]
    for key in ("restarts", "walk_step", "busy_until", "station", "seq", "ledger", "cycle", "next_start", "store"):
        assert key in data, key

    again = _runtime(world)  # the restarted process, on a radio of its own
    underway = again.restore(data)
    assert underway == {"move": None, "exploring": None}
    assert again.checkpoints.restarts == 1 and again.driver.resumed
    assert (again.cycle, again.next_start, again.driver.walk_step, again.driver.busy_until) == (1, 7, 7, 7)
    assert again.courier is not None and again.store is not None and again.store.holds("r1")
    assert again.couriers.factory is not None and again.couriers.factory.next_seq == data["seq"] + RESTART_SEQ_GAP
    later = again.snapshot()
    assert later["restarts"] == 1 and later["seq"] == data["seq"] + RESTART_SEQ_GAP
    assert {k: v for k, v in later.items() if k not in ("restarts", "seq")} == \
        {k: v for k, v in data.items() if k not in ("restarts", "seq")}, "the same state, taken back"


@dataclass
class _Course:
    """A course without a plan: the driver's moves are its own, on a known map, home at ``home_at``."""

    maps: list[Network | MapFragment]
    home_at: str
    next_start: int = 0
    schedule: Any = None
    mission_over: bool = False
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    saves: int = 0

    def global_step(self) -> int:
        return self.next_start

    def hold_start(self, step: int) -> None:
        self.next_start = max(self.next_start, step)

    def known_maps(self) -> list[Network | MapFragment]:
        return self.maps

    def home(self) -> str:
        return self.home_at

    def event(self, kind: str, **fields: Any) -> None:
        self.events.append((kind, fields))

    def save(self) -> None:
        self.saves += 1


def _far(world: World) -> tuple[str, list[str]]:
    """The location farthest from the base (in hops), and the way from it home."""
    hops = nx.single_source_shortest_path(world.network.mobility, world.base)
    far = max(hops, key=lambda n: (len(hops[n]), n))
    return far, list(reversed(hops[far]))


def test_the_driver_drives_home_on_its_own_over_the_maps_it_is_told_of() -> None:
    import threading

    world = generate_cave(12, seed=3)
    far, way = _far(world)
    assert len(way) >= 3
    body = SimulatedBody(world.network, "r1", far)
    course = _Course([world.network], world.base, next_start=5)
    lock, wake = threading.RLock(), threading.Event()
    driver = Driver("r1", body, InMemoryNetwork().attach("r1", "m1"), course, lock, wake)
    assert driver.way_home() == way and driver.next_hop_home() == way[1]
    driver.walk_home()
    assert driver.home_walk is not None
    driver.home_walk.join(10)
    assert body.position() == world.base and not driver.walking_home()
    hops = len(way) - 1
    assert driver.moves == hops == body.moves
    assert [f["at"] for kind, f in course.events if kind == "walked_home"] == way[1:]
    assert course.next_start == 5 + hops == driver.walk_step, "its own moves, one after another, push the next cycle on"
    assert driver.next_hop_home() is None


def test_the_driver_knows_no_way_home_off_the_maps_it_is_told_of() -> None:
    import threading

    world = generate_cave(12, seed=3)
    far, _way = _far(world)
    body = SimulatedBody(world.network, "r1", far)
    course = _Course([], world.base)
    driver = Driver("r1", body, InMemoryNetwork().attach("r1", "m1"), course, threading.RLock(), threading.Event())
    assert driver.way_home() is None and driver.next_hop_home() is None
    driver.walk_home()
    assert driver.home_walk is not None
    driver.home_walk.join(10)
    assert body.position() == far and driver.moves == 0


def test_the_heartbeat_reports_once_per_beat_and_again_at_once_after_a_loss() -> None:
    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    rt = _runtime(world, net=net)
    listener = net.attach("r2", "m1")
    beat = Heartbeat(rt.config, rt, rt.couriers, rt.transport)
    assert beat.tick(), "time to watch the teammates"
    net.flush()
    assert listener.drain() == [], "but before its first cycle a robot has no numbering: it reports nothing"
    assert beat.until_next() == float("inf")
    rt.new_cycle(1, 0)
    beat.hurry()
    assert beat.tick()
    assert not beat.tick(), "the next look at the teammates is a quarter second away"
    net.flush()
    reports = [m for m in listener.drain() if m.kind == "position"]
    assert len(reports) == 1 and reports[0].sender == "r1"
    assert 0.0 < beat.until_next() <= rt.config.quiet_heartbeat_interval
    beat.hurry()
    assert beat.tick()
    net.flush()
    assert [m.kind for m in listener.drain()] == ["position"]
