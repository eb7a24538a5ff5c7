"""What exploring robots tell each other under swaps: a :class:`Swap` and the claims it carries.

The rule the explorers follow with them is the *Swaps* section of
:mod:`executive.robot.exploration`; the radio's side on the real stack is
:mod:`sim.rounds`, in the simulator :mod:`sim.field`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from executive.comm.store import MapFragment
from planner.network import CommunicationEdge, Location, MobilityEdge, location_order

__all__ = ["Claim", "Swap", "news"]


Claim = tuple[int, str, int]
"""A robot's claim: the cycle step it was made, the location claimed ("" for none), the step it is due there."""


@dataclass(frozen=True)
class Swap:
    """What an exploring robot tells the teammates its radio reaches, directly or through others, at one step.

    ``known`` is its map beyond the one the cycle plan carried, its own and
    what it heard, with every location explored that it knows of; ``claims``
    has each robot's latest claim that it knows of, its own among them.
    """

    robot: str
    at: str
    """Where it stands."""
    known: MapFragment
    claims: dict[str, Claim]

    def to_json(self) -> dict[str, object]:
        """The swap as JSON, for a radio."""
        return {"robot": self.robot, "at": self.at, "known": self.known.model_dump(mode="json", exclude_defaults=True),
                "claims": {r: list(c) for r, c in sorted(self.claims.items())}}

    @classmethod
    def from_json(cls, data: dict[str, object]) -> Swap:
        """Read :meth:`to_json`'s output back."""
        claims = data.get("claims", {})
        assert isinstance(claims, dict)
        return cls(robot=str(data["robot"]), at=str(data["at"]), known=MapFragment.model_validate(data["known"]),
                   claims={str(r): (int(t), str(x), int(d)) for r, (t, x, d) in claims.items()})


def news(heard: Iterable[Swap], known: MapFragment) -> list[Swap]:
    """What ``heard`` tells a robot that knows ``known`` (its own swap's): fewer swaps, taken in alike.

    Hearing them (:meth:`~executive.robot.exploration.Explorer.hear`) leaves the robot as hearing ``heard`` would.
    The first carries the heard maps' union less what the robot knew and
    every claim; each further one only who stood where. Hearing is a union,
    so the robot ends in the same state; a walk's log keeps this instead of
    every teammate's whole map at every step.
    """
    heard = list(heard)
    if not heard:
        return []
    ids = {loc.id for loc in known.locations}
    arcs = {(e.u, e.v, e.oneway) for e in known.mobility_edges}
    links = {(c.u, c.v, c.oneway) for c in known.communication_edges}
    done = set(known.explored)
    locs: dict[str, Location] = {}
    mob: dict[tuple[str, str, bool], MobilityEdge] = {}
    com: dict[tuple[str, str, bool], CommunicationEdge] = {}
    explored: set[str] = set()
    claims: dict[str, Claim] = {}
    for sw in heard:
        locs.update((x.id, x) for x in sw.known.locations if x.id not in ids)
        mob.update(((e.u, e.v, e.oneway), e) for e in sw.known.mobility_edges if (e.u, e.v, e.oneway) not in arcs)
        com.update(((c.u, c.v, c.oneway), c) for c in sw.known.communication_edges if (c.u, c.v, c.oneway) not in links)
        explored.update(x for x in sw.known.explored if x not in done)
        for r, c in sw.claims.items():
            if c[0] > claims.get(r, (-1, "", 0))[0]:
                claims[r] = c
    first, *rest = heard
    delta = MapFragment(robot=first.robot, locations=[locs[x] for x in sorted(locs, key=location_order)],
                        mobility_edges=list(mob.values()), communication_edges=list(com.values()),
                        explored=sorted(explored, key=location_order))
    return [Swap(first.robot, first.at, delta, claims), *(Swap(sw.robot, sw.at, MapFragment(robot=sw.robot), {}) for sw in rest)]
