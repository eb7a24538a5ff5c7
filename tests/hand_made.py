"""Small hand-made worlds for the exploration tests: a tree of forks, and the map a robot carries into it."""

from __future__ import annotations

from executive.robot.exploration import location_order
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from sim.world import World

__all__ = ["TREE", "entrance", "world"]

TREE = [("0", "1"), ("1", "2")] + [
    e for x in "abc" for e in ((("2", f"{x}1")), (f"{x}1", f"{x}2"), (f"{x}2", f"{x}3"), (f"{x}2", f"{x}4"))
]
"""0 - 1 - 2; at 2 three branches a, b, c; each x1 - x2, and at x2 a fork into x3 and x4."""


def world(
    edges: list[tuple[str, str]], comm: list[tuple[str, str]] | None = None, oneway: set[tuple[str, str]] = frozenset()
) -> World:
    """A world of ``edges`` (base ``0``), the radio along ``comm`` (default: the edges), ``oneway`` arcs one way only."""
    ids = sorted({v for e in edges for v in e}, key=location_order)
    locs = [Location(id=v, xy=(float(i), 0.0)) for i, v in enumerate(ids)]
    mob = [MobilityEdge(u=a, v=b, oneway=(a, b) in oneway) for a, b in edges]
    com = [CommunicationEdge(u=a, v=b) for a, b in (comm if comm is not None else edges)]
    return World(format="cavex-world/1", name="hand-made", base="0",
                 network=Network(locations=locs, mobility_edges=mob, communication_edges=com))


def entrance(w: World) -> Network:
    """The base map a robot carries: the base and frontier 1, with the edge between them."""
    xy = {loc.id: loc.xy for loc in w.network.locations}
    return Network(locations=[Location(id="0", xy=xy["0"]), Location(id="1", xy=xy["1"])],
                   mobility_edges=[MobilityEdge(u="0", v="1")])
