"""The map an explorer keeps while it walks: what it carried, saw and heard, and its ways over it.

:class:`Sighting` is what a robot sees where it stands; :class:`WalkMap`
records sightings and teammates' maps, and answers the explorer's questions
(what is open, how far, which move takes how long). The rule that uses it is
:mod:`executive.robot.exploration`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from executive.comm.store import MapFragment
from planner.network import CommunicationEdge, Location, MobilityEdge, Network, distances_to, location_order

__all__ = ["Sighting", "WalkMap"]


@dataclass(frozen=True)
class Sighting:
    """What a robot standing at ``location`` sees.

    ``neighbours`` are the locations joined to it by a mobility edge (either
    direction), with coordinates; the edges are every mobility and
    communication edge with ``location`` as an end.
    """

    location: Location
    neighbours: tuple[Location, ...]
    mobility_edges: tuple[MobilityEdge, ...]
    communication_edges: tuple[CommunicationEdge, ...]


class WalkMap:
    """The robot's map while it explores: arcs, coordinates, what is explored, what it saw itself."""

    def __init__(self, known: Network | None, frontiers: Iterable[str]) -> None:
        self.succ: dict[str, set[str]] = {}
        self.pred: dict[str, set[str]] = {}
        self.explored: set[str] = set()
        self.steps: dict[tuple[str, str], int] = {}
        """Arcs whose move takes more than one step: how many."""
        if known is not None:
            for e in known.mobility_edges:  # the arcs themselves: building ``known.mobility`` would load networkx
                for a, b in e.arcs():
                    self._arc(a, b, e.steps)
            open_ = set(frontiers)
            self.explored = {lid for lid in known.ids if lid not in open_}
        self.carried = set(known.ids) if known is not None else set()
        self.sensed: list[str] = []
        self.seen: dict[str, Location] = {}
        self.mobility: dict[tuple[str, str, bool], MobilityEdge] = {}
        self.communication: dict[tuple[str, str, bool], CommunicationEdge] = {}
        self.heard: dict[str, Location] = {}
        """Locations known only from teammates' swaps (:meth:`merge`), kept apart from what the robot saw itself."""
        self.heard_edges: dict[tuple[str, str, bool], MobilityEdge] = {}
        self.heard_links: dict[tuple[str, str, bool], CommunicationEdge] = {}
        self.heard_explored: set[str] = set()

    def _arc(self, a: str, b: str, steps: int = 1) -> None:
        if steps > 1:
            self.steps[(a, b)] = steps
        self.succ.setdefault(a, set()).add(b)
        self.pred.setdefault(b, set()).add(a)
        self.succ.setdefault(b, set())
        self.pred.setdefault(a, set())

    def record(self, s: Sighting) -> None:
        here = s.location.id
        self.sensed.append(here)
        self.explored.add(here)
        self.seen.setdefault(here, s.location)
        for loc in s.neighbours:
            self.seen.setdefault(loc.id, loc)
        for e in s.mobility_edges:
            self.mobility.setdefault((e.u, e.v, e.oneway), e)
            for a, b in e.arcs():
                self._arc(a, b, e.steps)
        for c in s.communication_edges:
            self.communication.setdefault((c.u, c.v, c.oneway), c)

    def merge(self, known: MapFragment) -> bool:
        """Add what a teammate knows (:class:`~executive.robot.swaps.Swap`); True if anything was new."""
        before = len(self.explored), len(self.heard), len(self.heard_edges)
        for loc in known.locations:
            if loc.id not in self.seen:
                self.heard.setdefault(loc.id, loc)
        for e in known.mobility_edges:
            key = (e.u, e.v, e.oneway)
            if key not in self.mobility and key not in self.heard_edges:
                self.heard_edges[key] = e
                for a, b in e.arcs():
                    self._arc(a, b, e.steps)
        for c in known.communication_edges:
            if (c.u, c.v, c.oneway) not in self.communication:
                self.heard_links.setdefault((c.u, c.v, c.oneway), c)
        self.heard_explored.update(x for x in known.explored if x not in self.explored)
        self.explored.update(known.explored)
        return (len(self.explored), len(self.heard), len(self.heard_edges)) != before

    def knowledge(self, robot: str) -> MapFragment:
        """Everything known beyond the carried map, own and heard: what a :class:`~executive.robot.swaps.Swap` carries."""
        locs = {**self.heard, **self.seen}
        ids = sorted((x for x in locs if x not in self.carried), key=location_order)
        edges = {**self.heard_edges, **self.mobility}
        links = {**self.heard_links, **self.communication}
        return MapFragment(
            robot=robot,
            locations=[locs[x] for x in ids],
            mobility_edges=[e for e in edges.values() if not (e.u in self.carried and e.v in self.carried)],
            communication_edges=[c for c in links.values() if not (c.u in self.carried and c.v in self.carried)],
            explored=sorted((x for x in self.explored if x not in self.carried), key=location_order),
        )

    def carried_fragment(self, robot: str) -> MapFragment:
        """What the robot carries home under swaps: what it saw and what it heard (it mules its teammates' data)."""
        locs = {**self.heard, **self.seen}
        ids = sorted(locs, key=location_order)
        return MapFragment(
            robot=robot,
            locations=[locs[x] for x in ids],
            mobility_edges=list({**self.heard_edges, **self.mobility}.values()),
            communication_edges=list({**self.heard_links, **self.communication}.values()),
            frontiers=[x for x in ids if x not in self.explored],
            explored=list(dict.fromkeys([*self.sensed, *sorted(self.heard_explored, key=location_order)])),
        )

    def open(self) -> list[str]:
        """Every location known, own or heard, that nobody known has explored."""
        return sorted((x for x in (*self.seen, *self.heard) if x not in self.explored), key=location_order)

    def distances_to(self, target: str) -> dict[str, int]:
        """Fewest steps from every known location to ``target`` (each move taking its steps)."""
        return distances_to(self.pred, target, self.steps)

    def distances_from(self, source: str) -> dict[str, int]:
        """Fewest steps from ``source`` to every known location it can reach."""
        return distances_to(self.succ, source, {(b, a): k for (a, b), k in self.steps.items()})

    def move_steps(self, a: str, b: str) -> int:
        """How many steps the move from ``a`` to ``b`` takes."""
        return self.steps.get((a, b), 1)

    def fragment(self, robot: str) -> MapFragment:
        """What the robot saw itself, under ``robot``'s label."""
        return MapFragment(
            robot=robot,
            locations=[self.seen[lid] for lid in sorted(self.seen, key=location_order)],
            mobility_edges=list(self.mobility.values()),
            communication_edges=list(self.communication.values()),
            frontiers=[lid for lid in sorted(self.seen, key=location_order) if lid not in self.explored],
            explored=list(dict.fromkeys(self.sensed)),
        )
