"""Communication-free exploration beyond a frontier: Algorithm 1 of the mission cycle.

A robot that the cycle plan sends to frontier ``f`` with index ``i`` and a
budget of ``steps`` explores on its own, without any radio, and is back at
``f`` when the budget ends, so the post-exploration plan can collect its data
from there. Robots sent to the same frontier carry different indices and split
at forks, without talking to each other.

Definitions (what :func:`explore` does, step by step):

*Map.* The robot starts with the map it carried (the base station's map of the
cycle plan, optional) and adds what it senses. A location is *explored* when
somebody has stood there and sensed its surroundings: for the carried map,
every known location that is not one of its ``frontiers``; then every location
the robot itself senses from.

*Sensing.* On arriving at a location it has not sensed from yet (including
``f`` at step 0), the robot senses (:class:`Sensing`): the locations joined to
it by a mobility edge (its neighbours, with coordinates) and every mobility and
communication edge incident to it. Sensing takes no time.

*Unexplored choice.* At location ``p``, a mobility successor ``w`` of ``p`` that
is not explored (its surroundings are unknown to the robot: going there can
reveal something) and that the budget still allows: after the move at step
``t`` the robot can still get back to ``f`` over known locations in time,
``s(p, w) + d(w, f) <= steps - t``, with ``s(p, w)`` the steps the move takes
(1 unless the passage is long, :mod:`planner.durations`) and ``d`` the fewest
steps over the robot's map. A move of several steps fills that many entries of
the path (the location it left, then where it arrives).
Choices are ordered by location id (numbers by value), which every robot at
the same place sees alike, so robots with different indices split
consistently.

*Fork rule.* With ``c >= 1`` choices at ``p`` the robot moves to choice
``i mod c`` and carries on with index ``i div c`` (``c = 1`` leaves ``i``
unchanged). The rule applies at every decision, also at a fork the robot comes
back to after a dead end.

*Dead end and backtracking.* With no choice at ``p`` (a dead end, everything
around explored, or nothing affordable) the robot steps back along the way it
came (depth first), as long as some location on that way still has an
unexplored successor. When none has, or the way back is longer than the budget
allows (both only possible where tunnels form loops: in a tree the way back is
the shortest one), it takes the first move of a shortest known path to ``f``
instead ("Transit to Return Node").

*Return.* Every move keeps ``d(position, f) <= steps - t``, so the robot is at
``f`` at step ``steps``; once it is back at ``f`` with no choice left it waits
there (for good: the walk's :attr:`~Exploration.end`).

*Groups.* With ``group`` (the number of robots sent to ``f`` together, in a
homeward cycle) the siblings split every fork among them for good: each
robot keeps out of the branches its siblings took (:meth:`Explorer.step`),
so no two explore one branch, and one that is done comes back instead of
exploring a sibling's share again. Without it (the paper's Algorithm 1) a
robot done with its branch explores the others too. The walk is deterministic: the same map, frontier, index and budget give
the same path.

The robot records what it saw as a :class:`~executive.comm.store.MapFragment` under
its own label: every location sensed from (``explored``), every location seen
(``locations``, with coordinates), the incident edges, and as ``frontiers`` the
locations seen but not explored.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Protocol, runtime_checkable

from cavex.errors import ExecutiveError, FieldError, InvalidInput
from executive.comm.store import MapFragment
from planner.network import CommunicationEdge, Location, MobilityEdge, Network, distances_to, location_order, shortest_way

__all__ = ["Exploration", "Explorer", "Fork", "Sensing", "Sighting", "explore", "location_order"]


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


@runtime_checkable
class Sensing(Protocol):
    """A robot's sensors: what can be seen from a location."""

    def sense(self, location: str) -> Sighting:
        """What a robot standing at ``location`` sees."""
        ...


@dataclass(frozen=True)
class Fork:
    """One fork-rule decision: at ``location`` at step ``t`` the robot chose among ``choices``."""

    t: int
    location: str
    choices: tuple[str, ...]
    taken: str
    index: int
    """The index before the decision (``taken = choices[index % len(choices)]``)."""


@dataclass
class Exploration:
    """The outcome of :func:`explore`.

    ``path`` has ``steps + 1`` locations, ``path[0] == path[-1] == frontier``;
    ``forks`` lists every decision with at least two choices.
    """

    robot: str
    frontier: str
    index: int
    steps: int
    path: list[str]
    fragment: MapFragment
    forks: list[Fork] = field(default_factory=list)
    settled_at: int | None = None
    """The step of the walk's first wait: it is back at its frontier for good (None: it moved to the budget's end)."""

    @property
    def moves(self) -> int:
        """Mobility moves made (waiting is not a move)."""
        return sum(1 for a, b in pairwise(self.path) if a != b)

    @property
    def end(self) -> int:
        """Steps until the walk is back at its frontier for good: its first wait (a walk waits only there, once
        nothing is left to explore within the budget), or the whole budget; 0 if it never left."""
        return self.settled_at if self.settled_at is not None else len(self.path) - 1


class _Map:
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
        self.sensed: list[str] = []
        self.seen: dict[str, Location] = {}
        self.mobility: dict[tuple[str, str, bool], MobilityEdge] = {}
        self.communication: dict[tuple[str, str, bool], CommunicationEdge] = {}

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

    def distances_to(self, target: str) -> dict[str, int]:
        """Fewest steps from every known location to ``target`` (each move taking its steps)."""
        return distances_to(self.pred, target, self.steps)

    def move_steps(self, a: str, b: str) -> int:
        """How many steps the move from ``a`` to ``b`` takes."""
        return self.steps.get((a, b), 1)

    def fragment(self, robot: str) -> MapFragment:
        return MapFragment(
            robot=robot,
            locations=[self.seen[lid] for lid in sorted(self.seen, key=location_order)],
            mobility_edges=list(self.mobility.values()),
            communication_edges=list(self.communication.values()),
            frontiers=[lid for lid in sorted(self.seen, key=location_order) if lid not in self.explored],
            explored=list(dict.fromkeys(self.sensed)),
        )


class Explorer:
    """Algorithm 1 one step at a time, for an executive that moves a real (or simulated) robot.

    The robot stands at ``frontier``. Before each decision the executive hands
    in what the robot sees where it stands whenever :attr:`needs_sighting`
    (:meth:`see`); :meth:`step` then returns where to go next (the current
    location to wait), and the executive drives there. After ``steps``
    decisions the robot is back at ``frontier`` (:attr:`done`).

    Parameters
    ----------
    robot
        The robot's id: the label of its fragment.
    frontier
        Where it starts and must be again at step ``steps``.
    index
        Its index among the robots sent to this frontier (0, 1, ...).
    steps
        The budget: steps out and back.
    known
        The map it carried (the cycle plan's network); ``None``: nothing known.
    frontiers
        The frontiers of ``known``: its locations not yet explored.
    group
        How many robots were sent to ``frontier`` together, who split its
        forks among them for good (module docstring, *Groups*); 0: the
        paper's split by index alone.

    Raises
    ------
    InvalidInput
        For a negative index or budget, an index outside its group, or a
        frontier outside the carried map.
    """

    def __init__(
        self,
        robot: str,
        frontier: str,
        index: int,
        steps: int,
        known: Network | None = None,
        frontiers: Iterable[str] = (),
        group: int = 0,
    ) -> None:
        errors = []
        if group and not 0 <= index < group:
            errors.append(FieldError("index", f"must be in 0 .. {group - 1} for a group of {group} (got {index})"))
        if group < 0:
            errors.append(FieldError("group", f"must be >= 0 (got {group})"))
        if index < 0:
            errors.append(FieldError("index", f"must be >= 0 (got {index})"))
        if steps < 0:
            errors.append(FieldError("steps", f"must be >= 0 (got {steps})"))
        if known is not None and frontier not in set(known.ids):
            errors.append(FieldError("frontier", f"location {frontier!r} is not on the map the robot carries"))
        if errors:
            raise InvalidInput(f"exploration of robot {robot!r}", errors)
        self.robot = robot
        self.frontier = frontier
        self.index = index
        self.steps = steps
        self._map = _Map(known, frontiers)
        self._home: dict[str, int] = {frontier: 0}
        self._stack = [frontier]
        self._i = index
        self._group = group
        self._theirs: set[str] = set()
        """Successors that a sibling of the group took at a fork (with ``group``): never this robot's choice."""
        self._sensed_here = False
        self._settled_at: int | None = None
        self.path = [frontier]
        """Where the robot has been, one location per step so far."""
        self.forks: list[Fork] = []
        """Every fork-rule decision with at least two choices."""
        self.last_steps = 0
        """How many steps the last decision takes: a move's steps (more than 1 through a long passage), or 1 to wait."""

    @property
    def position(self) -> str:
        """Where the robot stands now."""
        return self.path[-1]

    @property
    def t(self) -> int:
        """Steps taken so far."""
        return len(self.path) - 1

    @property
    def done(self) -> bool:
        """Whether the budget is spent (the robot is back at the frontier)."""
        return self.t >= self.steps

    @property
    def settled(self) -> bool:
        """Whether the walk is back at its frontier for good: it has waited once.

        A walk waits only at its frontier, once nothing is left within the
        budget, and from then on it waits to the budget's end
        (:attr:`Exploration.end` counts the steps before that first wait).
        """
        return self._settled_at is not None

    @property
    def needs_sighting(self) -> bool:
        """Whether the robot must sense before it decides: it stands where nobody it knows of has looked.

        At the frontier it always senses once.
        """
        return not self._sensed_here

    def see(self, sighting: Sighting) -> None:
        """Record what the robot sees where it stands.

        Raises
        ------
        ExecutiveError
            When the sighting is of another location than the robot's.
        """
        if sighting.location.id != self.position:
            raise ExecutiveError(
                f"robot {self.robot!r} stands at {self.position!r} but was given a sighting of {sighting.location.id!r}"
            )
        self._map.record(sighting)
        self._home = self._map.distances_to(self.frontier)
        self._sensed_here = True

    def step(self) -> str:
        """Decide the next step (module docstring) and take it; returns the location to be at next.

        Raises
        ------
        ExecutiveError
            When the budget is spent, or the robot has not sensed where it stands.
        """
        if self.done:
            raise ExecutiveError(f"robot {self.robot!r} has spent its exploration budget of {self.steps} steps")
        if self.needs_sighting:
            raise ExecutiveError(f"robot {self.robot!r} must sense at {self.position!r} before it moves on")
        world, home, stack, here = self._map, self._home, self._stack, self.position
        left = self.steps - self.t
        cost = world.move_steps
        choices = tuple(
            sorted(
                (w for w in world.succ.get(here, ()) if w not in world.explored and w not in self._theirs
                 and cost(here, w) + home.get(w, left) <= left),
                key=location_order,
            )
        )
        if choices and self._group > 1:
            choices = self._share(here, choices)
            nxt = choices[0]
            stack.append(nxt)
        elif choices:
            c = len(choices)
            nxt = choices[self._i % c]
            if c > 1:
                self.forks.append(Fork(t=self.t, location=here, choices=choices, taken=nxt, index=self._i))
            self._i //= c
            stack.append(nxt)
        elif (len(stack) > 1 and home.get(stack[-2], left) <= left - cost(here, stack[-2])
              and _pending(world, stack[:-1], self._theirs)):
            stack.pop()
            nxt = stack[-1]
        elif here != self.frontier:
            nxt = min((w for w in world.succ[here] if w in home and home[w] + cost(here, w) == home[here]), key=location_order)
            self._stack = _shortest(world, self.frontier, nxt)
        else:
            nxt = here
            if self._settled_at is None:
                self._settled_at = self.t
        self.last_steps = cost(here, nxt) if nxt != here else 1
        self.path += [here] * (self.last_steps - 1) + [nxt]  # inside a passage the path lists where it left
        self._sensed_here = nxt in world.explored
        return nxt

    def _share(self, here: str, choices: tuple[str, ...]) -> tuple[str, ...]:
        """The choices at ``here`` that are this robot's while its group of siblings splits there (``group``).

        The group's members stand here together (they travelled together and
        saw alike), so each computes the same split: with ``g`` members and
        ``c`` choices, member ``i`` takes choice ``i mod c`` with the members
        of its residue (``g >= c``), or alone the choices ``j`` with
        ``j mod g == i`` (``g < c``). The rest are its siblings': it never
        enters them, so no two explore the same branch.
        """
        g, i, c = self._group, self._i, len(choices)
        mine: tuple[str, ...]
        if g >= c:
            mine = (choices[i % c],)
            self._group, self._i = len(range(i % c, g, c)), i // c
        else:
            mine = tuple(w for j, w in enumerate(choices) if j % g == i)
            self._group, self._i = 1, 0
        if c > 1:
            self.forks.append(Fork(t=self.t, location=here, choices=choices, taken=mine[0], index=i))
        self._theirs.update(w for w in choices if w not in mine)
        return mine

    def fragment(self) -> MapFragment:
        """What the robot has seen so far, as a map fragment under its own label."""
        return self._map.fragment(self.robot)

    def result(self) -> Exploration:
        """The exploration so far: path, fragment, fork decisions."""
        return Exploration(
            robot=self.robot, frontier=self.frontier, index=self.index, steps=self.steps,
            path=list(self.path), fragment=self.fragment(), forks=list(self.forks), settled_at=self._settled_at,
        )


def explore(
    sensing: Sensing,
    robot: str,
    frontier: str,
    index: int,
    steps: int,
    known: Network | None = None,
    frontiers: Iterable[str] = (),
    group: int = 0,
) -> Exploration:
    """Explore beyond ``frontier`` for ``steps`` steps and come back (Algorithm 1; module docstring).

    Runs an :class:`Explorer` to its end, sensing through ``sensing`` wherever
    it asks to; the parameters are the explorer's.

    Returns
    -------
    Exploration
        The path (``steps + 1`` locations), the fragment and the fork decisions.

    Raises
    ------
    InvalidInput
        For a negative index or budget, or a frontier outside the carried map.
    """
    walker = Explorer(robot, frontier, index, steps, known, frontiers, group)
    while True:
        if walker.needs_sighting:
            walker.see(sensing.sense(walker.position))
        if walker.done:
            return walker.result()
        walker.step()


def _pending(world: _Map, way: list[str], theirs: set[str]) -> bool:
    """Whether a location on the way back still has an unexplored successor (something left to try) of its own."""
    return any(w not in world.explored and w not in theirs for q in way for w in world.succ.get(q, ()))


def _shortest(world: _Map, source: str, target: str) -> list[str]:
    """A shortest known path from ``source`` to ``target`` (the new way back after a transit move)."""
    way = shortest_way(world.succ, world.pred, source, target, world.steps)
    assert way is not None, f"no known way from {source} to {target}"  # the walker only asks for ways it has driven
    return way
