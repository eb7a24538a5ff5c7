"""How a robot moves and senses: the interface the executive drives, and a simulated one.

The executive never moves a robot itself: the Transition Action, the
Exploration Action and Transit to Return Node call a :class:`Motion`.  In
tests and in the in-process demo that is :class:`SimulatedMotion`, over the
ground-truth world; in a multi-process mission it is the world service's client;
on a real robot it would wrap the robot's driver.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

from cavex.errors import ExecutiveError, TransportError
from executive.store import MapFragment
from planner.network import CommunicationEdge, Location, MobilityEdge, Network

__all__ = ["Motion", "SimulatedMotion", "WorldMotion", "sighting"]

log = logging.getLogger("cavex.motion")
_T = TypeVar("_T")


class Motion(Protocol):
    """Moves one robot and tells what it sees."""

    def position(self) -> str:
        """The location the robot stands at."""

    def move(self, to: str, step: int | None = None) -> None:
        """Drive along one mobility edge to ``to``, starting at plan step ``step``; blocks until there."""

    def sense(self) -> MapFragment:
        """What the robot sees where it stands: the location, its neighbours and the edges at it."""


def sighting(network: Network, at: str, robot: str | None = None) -> MapFragment:
    """The view from ``at`` in ``network``: ``at`` is explored, its unseen neighbours are frontiers."""
    locs = {loc.id: loc for loc in network.locations}
    mob = [e for e in network.mobility_edges if at in (e.u, e.v)]
    com = [e for e in network.communication_edges if at in (e.u, e.v)]
    near = sorted({x for e in mob + com for x in (e.u, e.v)} - {at})
    return MapFragment(
        robot=robot,
        locations=[Location(id=at, xy=locs[at].xy)] + [Location(id=n, xy=locs[n].xy) for n in near],
        mobility_edges=[MobilityEdge(u=e.u, v=e.v, cost=e.cost, oneway=e.oneway) for e in mob],
        communication_edges=[CommunicationEdge(u=e.u, v=e.v, cost=e.cost, oneway=e.oneway) for e in com],
        frontiers=[n for n in near if any(n in (e.u, e.v) for e in mob)],
        explored=[at],
    )


class SimulatedMotion:
    """A robot in a simulated world: moves take ``step_seconds`` of wall time along real edges.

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
    ) -> None:
        self.network = network
        self.robot = robot
        self.step_seconds = step_seconds
        self.positions = positions if positions is not None else {}
        self.lock = lock or threading.Lock()
        with self.lock:
            self.positions[robot] = start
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
        if self.step_seconds > 0:
            time.sleep(self.step_seconds)
        with self.lock:
            self.positions[self.robot] = to
        self.moves += 1

    def sense(self) -> MapFragment:
        return sighting(self.network, self.position(), self.robot)


class WorldMotion:
    """A robot of a multi-process mission: moves and senses through the world service over Zenoh.

    A request the world does not answer (its link or ours is down for a
    moment) is asked again until ``patience`` seconds have passed; a move is
    asked again only after checking where the robot is, so it is never driven
    twice. A refusal (no such edge, a stale step) is not retried.
    """

    def __init__(self, client: object, patience: float = 60.0) -> None:
        self.client = client  # sim.world_client.WorldClient
        self.moves = 0
        self.patience = patience
        self.last_known: str | None = None
        """Where the world last said the robot is (for position reports, without asking again)."""
        self.closing = False
        """Set when the process shuts down: unanswered requests are not asked again."""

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
        report = self._ask(self.client.position)  # type: ignore[attr-defined]
        self.last_known = report.moving_to or report.location
        return report

    def position(self) -> str:
        return self._report().location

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
                self.client.move(to, step or 0)  # type: ignore[attr-defined]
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
                raise ExecutiveError(f"robot {getattr(self.client, 'robot', '?')!r} is still moving after {timeout:g} s")
            time.sleep(0.02)

    def sense(self) -> MapFragment:
        seen = self._ask(self.client.sense)  # type: ignore[attr-defined]
        here = seen["location"]
        network = Network(
            locations=seen["locations"],
            mobility_edges=seen["mobility_edges"],
            communication_edges=seen["communication_edges"],
        )
        return sighting(network, here, getattr(self.client, "robot", None))
