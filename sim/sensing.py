"""Ground-truth sensing: what a simulated robot sees, read off the world (the simulator's; a real robot has sensors).

:class:`WorldSensing` is a :class:`~executive.robot.exploration.Sensing`, the
interface Algorithm 1 explores through.
"""

from __future__ import annotations

from cavex.errors import FieldError, InvalidInput
from executive.robot.exploration import location_order
from executive.robot.walk_map import Sighting
from planner.network import CommunicationEdge, MobilityEdge
from sim.world import World

__all__ = ["WorldSensing"]


class WorldSensing:
    """Sensing over the ground truth: a simulated robot sees the world's network around it.

    Parameters
    ----------
    world
        The ground truth.
    """

    def __init__(self, world: World) -> None:
        network = world.network
        self.name = world.name or "world"
        self._locations = {loc.id: loc for loc in network.locations}
        self._mobility: dict[str, list[MobilityEdge]] = {lid: [] for lid in self._locations}
        self._communication: dict[str, list[CommunicationEdge]] = {lid: [] for lid in self._locations}
        for e in network.mobility_edges:
            self._mobility[e.u].append(e)
            self._mobility[e.v].append(e)
        for c in network.communication_edges:
            self._communication[c.u].append(c)
            self._communication[c.v].append(c)

    def sense(self, location: str) -> Sighting:
        """What a robot at ``location`` sees; :class:`InvalidInput` for a location the world lacks."""
        if location not in self._locations:
            raise InvalidInput(f"sensing in world {self.name!r}", [FieldError("location", f"unknown location {location!r}")])
        edges = self._mobility[location]
        near = sorted({e.v if e.u == location else e.u for e in edges}, key=location_order)
        return Sighting(
            location=self._locations[location],
            neighbours=tuple(self._locations[n] for n in near),
            mobility_edges=tuple(edges),
            communication_edges=tuple(self._communication[location]),
        )
