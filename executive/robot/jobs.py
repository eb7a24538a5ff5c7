"""The jobs a robot runs on worker threads: a move, an exploration walk; and what its sensors report to Algorithm 1.

Each job records what a restart needs to pick it up again
(:meth:`executive.robot.host.RobotHost` restores them from the checkpoint).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

from executive.comm.store import MapFragment
from executive.robot.exploration import Exploration, location_order
from executive.robot.walk_map import Sighting

__all__ = ["ExplorationJob", "MoveJob", "sighting"]


def sighting(seen: MapFragment, location: str) -> Sighting:
    """What the robot's sensors report, in the form Algorithm 1 reads."""
    locs = {loc.id: loc for loc in seen.locations}
    near = sorted({e.v if e.u == location else e.u for e in seen.mobility_edges} - {location}, key=location_order)
    return Sighting(
        location=locs[location],
        neighbours=tuple(locs[n] for n in near if n in locs),
        mobility_edges=tuple(seen.mobility_edges),
        communication_edges=tuple(seen.communication_edges),
    )


@dataclass
class ExplorationJob:
    """An exploration running on its worker thread, with the log that lets a restart replay it.

    ``sightings`` (``{"at", "seen"}``), ``moves`` (``[to, step, done]``) and
    ``swaps`` are what the walk sensed, drove and heard so far; Algorithm 1 is
    deterministic, so a new walker fed the same sightings and swaps takes the
    same moves.
    """

    frontier: str
    index: int
    budget: int
    start_step: int
    thread: threading.Thread | None = None
    sightings: list[dict[str, Any]] = field(default_factory=list)
    moves: list[list[Any]] = field(default_factory=list)
    swaps: list[list[dict[str, Any]]] = field(default_factory=list)
    """Under swaps: what the walk heard at each of its rounds, in order."""
    result: Exploration | None = None
    error: BaseException | None = None
    done: bool = False

    def log(self) -> dict[str, Any]:
        return {"frontier": self.frontier, "index": self.index, "budget": self.budget, "start_step": self.start_step,
                "sightings": list(self.sightings), "moves": [list(m) for m in self.moves], "swaps": list(self.swaps)}


@dataclass
class MoveJob:
    """A move from ``origin`` to ``to`` for plan step ``step``, running on its worker thread."""

    to: str
    origin: str
    step: int
    thread: threading.Thread | None = None
    error: BaseException | None = None
    done: bool = False
