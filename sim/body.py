"""The bodies of simulated robots: in process over the ground truth, or over the world service.

Both implement :class:`executive.robot.body.Body`. :class:`WorldBody` is what a
robot process of ``cavex run`` drives; :func:`world_body` makes it and is
registered as the ``world`` entry point of ``cavex.bodies``.
:class:`SimulatedBody` moves a robot of the in-process team.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from cavex.errors import ExecutiveError, TransportError
from executive.comm.store import MapFragment
from executive.robot.body import BodyContext
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from sim.positions import PositionHistory, inside_passage
from sim.world_client import WorldClient, wait_for_world

__all__ = ["SimulatedBody", "WorldBody", "sighting", "world_body"]

log = logging.getLogger("cavex.body")
_T = TypeVar("_T")


def sighting(network: Network, at: str, robot: str | None = None) -> MapFragment:
    """The view from ``at`` in ``network``: ``at`` is explored, its unseen neighbours are frontiers."""
    locs = {loc.id: loc for loc in network.locations}
    mob = [e for e in network.mobility_edges if at in (e.u, e.v)]
    com = [e for e in network.communication_edges if at in (e.u, e.v)]
    return _view(locs, at, mob, com, robot)


def _view(locs: dict[str, Location], at: str, mob: list[MobilityEdge], com: list[CommunicationEdge],
          robot: str | None) -> MapFragment:
    """The fragment of one sighting: ``at`` and its neighbours along ``mob``; ``com`` ends elsewhere unseen."""
    near = sorted({x for e in mob for x in (e.u, e.v)} - {at})  # a radio link does not show where it leads
    return MapFragment(
        robot=robot,
        locations=[Location(id=at, xy=locs[at].xy)] + [Location(id=n, xy=locs[n].xy) for n in near],
        mobility_edges=[MobilityEdge(u=e.u, v=e.v, cost=e.cost, oneway=e.oneway, length=e.length, steps=e.steps) for e in mob],
        communication_edges=[CommunicationEdge(u=e.u, v=e.v, cost=e.cost, oneway=e.oneway) for e in com],
        frontiers=near,
        explored=[at],
    )


class SimulatedBody:
    """A robot in an in-process simulated world: moves take ``step_seconds`` of wall time along real edges.

    For tests and the in-process team (:mod:`sim.team`): it reads the ground
    truth directly, which only the simulator may.

    Robots of one world share a :class:`threading.Lock`-protected position table
    (``positions``), which tests read to see where everyone is.
    """

    def __init__(
        self,
        network: Network,
        robot: str,
        start: str,
        step_seconds: float = 0.0,
        positions: dict[str, str] | None = None,
        lock: threading.Lock | None = None,
        history: PositionHistory | None = None,
    ) -> None:
        self.network = network
        self.robot = robot
        self.step_seconds = step_seconds
        self.positions = positions if positions is not None else {}
        self.lock = lock or threading.Lock()
        self.history = history
        """Where the robot stood at each step, when given: the in-process team's radio rounds read it."""
        with self.lock:
            self.positions[robot] = start
        if history is not None and history.latest(robot) is None:
            history.record(robot, 0, start)
        self.moves = 0

    def position(self) -> str:
        with self.lock:
            return self.positions[self.robot]

    def move(self, to: str, step: int | None = None) -> None:
        here = self.position()
        if to == here:
            return
        if not self.network.mobility.has_edge(here, to):
            raise ExecutiveError(f"robot {self.robot!r} cannot drive from {here!r} to {to!r}: no mobility edge")
        if self.history is not None and step is not None:
            steps: int = self.network.mobility[here][to].get("steps", 1)
            self.history.record(self.robot, step, here)
            if steps > 1:
                self.history.record(self.robot, step + 1, inside_passage(self.robot))
            self.history.record(self.robot, step + steps, to)
        if self.step_seconds > 0:
            time.sleep(self.step_seconds)
        with self.lock:
            self.positions[self.robot] = to
        self.moves += 1

    def sense(self) -> MapFragment:
        return sighting(self.network, self.position(), self.robot)

    def close(self) -> None:
        """Nothing to give back."""


class WorldBody:
    """A robot of a multi-process mission: moves and senses through the world service over Zenoh.

    A request the world does not answer (its link or ours is down for a
    moment) is asked again until ``patience`` seconds have passed; a move is
    asked again only after checking where the robot is, so it is never driven
    twice. A refusal (no such edge, a stale step) is not retried.
    """

    def __init__(self, client: WorldClient, step_seconds: float, patience: float = 60.0) -> None:
        self.client = client
        self.step_seconds = step_seconds
        self.moves = 0
        self.patience = patience
        self.last_known: str | None = None
        """Where the world last said the robot is (for position reports, without asking again)."""
        self.latest_step = 0
        """The latest step the world last said the robot is at (its arrival, during a move): no move starts before it.

        After a restart the robot's checkpoint may not know a move the world made
        (the process was killed as the move began): the runtime starts a move
        of its own at this step at the earliest (bench/chaos.py seed 22)."""
        self.closing = False
        """Set when the process shuts down: unanswered requests are not asked again."""

    def close(self) -> None:
        """A request the world does not answer is not asked again."""
        self.closing = True

    def _ask(self, what: Callable[[], _T]) -> _T:
        deadline = time.monotonic() + self.patience
        while True:
            try:
                return what()
            except TransportError as exc:
                if self.closing or time.monotonic() > deadline:
                    raise
                log.warning("no answer from the world (%s); asking again", exc)
                time.sleep(0.5)

    def _report(self) -> Any:
        report = self._ask(self.client.position)
        self.last_known = report.moving_to or report.location
        arrives = (report.arrival or report.step + 1) if report.moving_to is not None else report.step
        self.latest_step = max(self.latest_step, arrives)
        return report

    def position(self) -> str:
        location: str = self._report().location
        return location

    def move(self, to: str, step: int | None = None) -> None:
        """Drive to ``to``; already there (a move a restarted robot made before its crash) is a move done."""
        deadline = time.monotonic() + self.patience
        while True:
            report = self._report()
            if report.moving_to is not None:  # still driving a move begun before a restart or a lost answer
                self.settle()
                report = self._report()
            if to == report.location:
                return
            try:
                self.client.move(to, step or 0)
            except TransportError as exc:
                if self.closing or time.monotonic() > deadline:
                    raise
                log.warning("no answer to a move to %s (%s); checking where we are", to, exc)
                time.sleep(0.5)
                continue
            self.moves += 1
            self.last_known = to
            return

    def settle(self, timeout: float = 60.0) -> None:
        """Wait until a move the world is still driving (begun before a restart) has ended."""
        deadline = time.monotonic() + timeout
        while self._report().moving_to is not None:
            if time.monotonic() > deadline:
                raise ExecutiveError(f"robot {self.client.robot!r} is still moving after {timeout:g} s")
            time.sleep(0.02)

    def sense(self) -> MapFragment:
        seen = self._ask(self.client.sense)
        locs = {loc.id: loc for loc in (Location.model_validate(x) for x in seen["locations"])}
        mob = [MobilityEdge.model_validate(e) for e in seen["mobility_edges"]]
        com = [CommunicationEdge.model_validate(e) for e in seen["communication_edges"]]
        return _view(locs, seen["location"], mob, com, self.client.robot)


def world_body(context: BodyContext) -> WorldBody:
    """The ``world`` body: waits for the mission's world service, whose pace sets the plan step."""
    info = wait_for_world(context.session, context.mission, timeout=context.timeout)
    step = max(0.005, float(info["step_seconds"]) * float(info["time_scale"]))
    client = WorldClient(context.session, context.mission, context.robot, timeout=context.timeout)
    return WorldBody(client, step_seconds=step)
