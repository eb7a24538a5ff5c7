"""What one robot of a baseline knows: its own map, what it received, and what it was told of the others.

Every plan-less baseline decides only on a :class:`Knowledge`, never on the
world. A robot's map is the set of *sightings* it holds: what a robot standing
at a location saw there (:class:`executive.robot.walk_map.Sighting`, the same
sensor model as Algorithm 1), made by itself or received from a teammate in
radio range. From the sightings follow

* the known arcs (mobility and communication) and the locations seen;
* the *frontiers*: locations seen but not sensed from by anybody it knows of;
* the fewest moves between known locations (breadth-first, over known arcs).

Beside the map a robot keeps what it was told: each robot's latest claim on a
frontier and its latest whereabouts (location and role, with the step they
were true), and which sightings it knows the base station to hold. All of it
is merged when robots talk (:meth:`Knowledge.merge`): newer claims and
whereabouts win, sightings and "held at the base" are united.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from executive.robot.walk_map import Sighting
from planner.network import distances_to, location_order, shortest_way

__all__ = ["Knowledge", "Whereabouts"]


@dataclass(frozen=True)
class Whereabouts:
    """Where a robot was at ``step`` and what it did there (``explorer``, ``relay``, ``courier``, ``home``)."""

    step: int
    location: str
    role: str


@dataclass
class Knowledge:
    """One robot's knowledge (see the module docstring).

    ``sightings[x] = (step, sighting)``: what was seen from ``x``, first seen at
    ``step``. ``claims[r] = (step, frontier)``: robot r's latest claim as far
    as this robot knows (``frontier`` empty: no claim). ``at_base``: sensed
    locations whose sightings this robot knows the base station holds.
    """

    owner: str
    sightings: dict[str, tuple[int, Sighting]] = field(default_factory=dict)
    claims: dict[str, tuple[int, str]] = field(default_factory=dict)
    whereabouts: dict[str, Whereabouts] = field(default_factory=dict)
    at_base: set[str] = field(default_factory=set)
    succ: dict[str, set[str]] = field(default_factory=dict)
    pred: dict[str, set[str]] = field(default_factory=dict)
    comm: dict[str, set[str]] = field(default_factory=dict)
    seen: set[str] = field(default_factory=set)
    version: int = 0
    """Grows with every change: a teammate that heard this version already has nothing new to hear."""

    # ------------------------------------------------------------- the map
    def sense(self, sighting: Sighting, step: int) -> bool:
        """Add a sighting (own or received); whether it was new."""
        here = sighting.location.id
        if here in self.sightings:
            return False
        self.sightings[here] = (step, sighting)
        self.version += 1
        self.seen.add(here)
        self.seen.update(loc.id for loc in sighting.neighbours)
        for e in sighting.mobility_edges:
            for a, b in e.arcs():
                self.succ.setdefault(a, set()).add(b)
                self.pred.setdefault(b, set()).add(a)
                self.succ.setdefault(b, set())
                self.pred.setdefault(a, set())
        for c in sighting.communication_edges:
            for a, b in c.arcs():
                self.comm.setdefault(a, set()).add(b)
        return True

    @property
    def frontiers(self) -> list[str]:
        """Locations seen but not sensed from, in id order."""
        return sorted((x for x in self.seen if x not in self.sightings), key=location_order)

    def reaches(self, a: str, b: str) -> bool:
        """Whether a robot at ``a`` reaches one at ``b`` by radio, as far as the known arcs tell."""
        return a == b or b in self.comm.get(a, ())

    def distances_from(self, source: str) -> dict[str, int]:
        """Fewest known moves from ``source`` to every known location it can reach."""
        return distances_to(self.succ, source)  # the backward search over successors runs forwards

    def distances_to(self, target: str) -> dict[str, int]:
        """Fewest known moves from every known location that can reach ``target``."""
        return distances_to(self.pred, target)

    def step_towards(self, here: str, target: str) -> str:
        """The next location on a shortest known way from ``here`` to ``target`` (``here`` when there or without a way)."""
        if here == target:
            return here
        way = shortest_way(self.succ, self.pred, here, target) if here in self.succ else None
        return way[1] if way else here

    # ------------------------------------------------------------- data at the base
    def undelivered(self) -> list[str]:
        """Sensed locations whose sightings the base station lacks, as far as this robot knows."""
        return [x for x in self.sightings if x not in self.at_base]

    def oldest_undelivered(self) -> int | None:
        """The step of the oldest sighting the base station lacks (None: nothing undelivered)."""
        return min((self.sightings[x][0] for x in self.undelivered()), default=None)

    # ------------------------------------------------------------- talk
    def tell(self, robot: str, where: Whereabouts) -> None:
        """Note a robot's whereabouts when they are newer than what is known."""
        known = self.whereabouts.get(robot)
        if (robot == self.owner and known != where) or known is None or known.step < where.step:
            self.whereabouts[robot] = where
            self.version += 1

    def claim(self, robot: str, frontier: str, step: int) -> None:
        """Note a robot's claim (empty ``frontier``: none) when newer than what is known."""
        known = self.claims.get(robot)
        if (robot == self.owner and known != (step, frontier)) or known is None or known[0] < step:
            self.claims[robot] = (step, frontier)
            self.version += 1

    def merge(self, other: Knowledge) -> int:
        """Take in everything ``other`` knows; returns how many sightings were new."""
        new = 0
        for x in sorted(other.sightings.keys() - self.sightings.keys(), key=location_order):
            step, s = other.sightings[x]
            self.sense(s, step)
            new += 1
        for r, (step, f) in other.claims.items():
            if r != self.owner:
                self.claim(r, f, step)
        for r, w in other.whereabouts.items():
            if r != self.owner:
                self.tell(r, w)
        self.hold_at_base(other.at_base)
        return new

    def hold_at_base(self, locations: Iterable[str]) -> None:
        """Note that the base station holds the sightings of ``locations``."""
        more = set(locations) - self.at_base
        if more:
            self.at_base |= more
            self.version += 1

    def claimed_by_others(self, robot: str) -> dict[str, tuple[int, str]]:
        """Frontier -> (step, robot) of the claims of the other robots that are still frontiers."""
        open_ = set(self.frontiers)
        out: dict[str, tuple[int, str]] = {}
        for r, (step, f) in self.claims.items():
            if r != robot and f in open_:
                best = out.get(f)
                if best is None or (step, location_order(r)) < (best[0], location_order(best[1])):
                    out[f] = (step, r)
        return out

    def nearest(self, here: str, candidates: Iterable[str]) -> str | None:
        """The candidate fewest known moves from ``here`` (ties by id); None when none is reachable."""
        dist = self.distances_from(here)
        best = [(dist[c], location_order(c), c) for c in candidates if c in dist]
        return min(best)[2] if best else None

