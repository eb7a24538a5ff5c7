"""Exploration beyond a frontier: Algorithm 1 of the mission cycle, and the explorers' swaps.

A robot that the cycle plan sends to frontier ``f`` with index ``i`` and a
budget of ``steps`` explores, and is back at ``f`` when the budget ends, so
the post-exploration plan can collect its data from there. Under the paper's
Algorithm 1 it explores on its own, without any radio: robots sent to the
same frontier carry different indices and split at forks, without talking to
each other. In a homeward cycle the explorers talk while they explore
(*Swaps*, at the end).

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

*Swaps.* In a homeward cycle the explorers also talk while they explore
(``swaps``). At every step, after sensing, each tells the explorers its radio
reaches, directly or relayed by explorers in range, what it knows
(:class:`Swap`: its map beyond the carried one, own and heard, and the latest
claim of every robot it knows of) and takes in theirs (:meth:`Explorer.hear`).
The robots heard together then know the same, so each computes the same
share-out (:meth:`Explorer.step`): over the open locations (known, not
explored) that no robot out of earshot claims, the closest pair of a robot
and a location first, then the next closest of the rest. A robot that hears
nobody takes, of the ``c`` open locations nearest to it, the ``index mod
c``-th, as the fork rule does: two explorers of one frontier that enter the
same tunnels one after the other, out of earshot, take different branches
first, instead of the second walking behind the first through what it has
explored, and they meet where their walks cross. Each claims its
location and heads there, and records the claims the split gives the
others: a robot that leaves earshot with the move it decides then is never
heard claiming, yet its claim stands. A robot left without one heads for the
nearest location another claims, where new ones open, for the first ``courier_after``
steps of its walk (longer in a group of fewer than
:data:`~executive.robot.policy.COURIER_GROUP`, whose robots each have more
to do: :func:`~executive.robot.policy.courier_after_in_group`); after that, or with nothing open, it goes back to its
frontier, its walk ends, and it carries home what it knows (a *courier*: the
data of robots still exploring comes home early). What a follower finds
is most likely behind the teammate it follows, explored already but not
known to it: in a group of more than two sent to one frontier, a robot that
has followed since it last heard anybody also stops taking the open
locations it finds once its walk has taken ``courier_after`` steps, and
goes home (in a pair, the one it follows has the rest of the cave to do,
and the follower goes on helping). A claim heard from a robot
out of earshot keeps others away until it is due (the claimant would stand
there by then), and is taken as explored after that. A robot carries home what it heard as
well as what it saw: its fragment is the map it knows. Groups and the fork
rule play no part under swaps.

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
from executive.robot.policy import courier_after_in_group
from executive.robot.swaps import Claim, Swap
from executive.robot.walk_map import Sighting, WalkMap
from planner.network import Network, location_order, shortest_way

__all__ = ["Exploration", "Explorer", "Fork", "Sensing", "explore", "location_order"]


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
    swaps
        Whether the robot swaps maps and claims with the teammates its radio
        reaches and decides with them (module docstring, *Swaps*;
        :meth:`swap`, :meth:`hear`); ``group`` then plays no part.
    start
        The cycle step at which the walk begins: the clock of its claims.
    courier_after
        Under swaps: for how many steps of its walk the robot, left with
        nothing open for it, follows its teammates, in a group of
        :data:`~executive.robot.policy.COURIER_GROUP` or more (a smaller
        group's robots follow longer:
        :func:`~executive.robot.policy.courier_after_in_group`); after that it
        goes back to its frontier and home with what it knows. ``None``: it
        follows to the budget's end.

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
        swaps: bool = False,
        start: int = 0,
        courier_after: int | None = None,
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
        if courier_after is not None and courier_after < 0:
            errors.append(FieldError("courier_after", f"must be >= 0 (got {courier_after})"))
        if known is not None and frontier not in set(known.ids):
            errors.append(FieldError("frontier", f"location {frontier!r} is not on the map the robot carries"))
        if errors:
            raise InvalidInput(f"exploration of robot {robot!r}", errors)
        self.robot = robot
        self.frontier = frontier
        self.index = index
        self.steps = steps
        self._map = WalkMap(known, frontiers)
        self._home: dict[str, int] = {frontier: 0}
        self._stack = [frontier]
        self._i = index
        self._group = group
        self._theirs: set[str] = set()
        """Successors that a sibling of the group took at a fork (with ``group``): never this robot's choice."""
        self._swaps = swaps
        self._start = start
        self._courier_after = courier_after_in_group(courier_after, group)
        self._trailing = False
        """Under swaps: whether it has followed a teammate since it last heard one (what it finds is likely behind them)."""
        self._claims: dict[str, Claim] = {}
        """Each robot's latest claim that this one knows of, its own among them."""
        self._team: dict[str, str] = {self.robot: frontier}
        """The robots heard this step and where they stand, this one among them (:meth:`hear`)."""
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

    def swap(self) -> Swap:
        """What this robot tells the teammates its radio reaches now (after :meth:`see`, before :meth:`hear`)."""
        return Swap(self.robot, self.position, self._map.knowledge(self.robot), dict(self._claims))

    def hear(self, swaps: Iterable[Swap]) -> None:
        """Take in this step's swaps of the teammates the radio carried here, before deciding (:meth:`step`).

        Their maps join this robot's (it decides with them, and carries them
        home in its fragment), each robot's latest claim wins, and the robots
        heard decide the next moves together (*Swaps*).
        """
        new = False
        self._team = {self.robot: self.position}
        for sw in swaps:
            if sw.robot == self.robot:
                continue
            self._team[sw.robot] = sw.at
            new |= self._map.merge(sw.known)
            for r, claim in sw.claims.items():
                known = self._claims.get(r, (-1, "", 0))[0]
                # a robot's word on its own claim wins a tie: the share-out that gave it one here cannot see its budget
                if r != self.robot and (claim[0] > known or (r == sw.robot and claim[0] == known)):
                    self._claims[r] = claim
        if new:
            self._home = self._map.distances_to(self.frontier)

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
        if self._swaps:
            return self._take(self.position if self.settled else self._together())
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
        return self._take(nxt)

    def _together(self) -> str:
        """The next location under swaps (*Swaps*): the robots heard this step share out the open locations.

        Every robot heard this step knows what this one knows, so each
        computes the same split: over the open locations that no robot out of
        earshot claims (and is not yet due at), take the closest pair of a
        robot and a location, then the next closest of the rest, and so on
        (ties by robot, then location, order). A robot alone takes the
        ``index mod c``-th of the ``c`` nearest (in location order), as the
        fork rule does: a teammate that comes after it into the same tunnels,
        out of earshot, takes another branch first instead of walking behind
        it through what it has explored. Each records every claim of
        the split, its teammates' too: a teammate that leaves earshot with
        the move it decides now is never heard claiming, yet its claim keeps
        the others out. A robot left without one heads
        for the nearest location claimed by another, without claiming it,
        where new ones are likely to open, until its walk has taken
        ``courier_after`` steps; after that, or with nothing open at all, it
        heads back to its frontier (and then home, a courier of what it knows).
        A robot that has followed since it last heard anybody, of a group of
        more than two, also stops taking what it finds past ``courier_after``
        steps: behind a teammate, it is most likely explored already.
        """
        world, here, now = self._map, self.position, self._start + self.t
        left = self.steps - self.t
        home = self._home
        away = {r: c for r, c in self._claims.items() if r not in self._team and c[1]}
        taken = {x for _, x, _ in away.values()}
        due = {x for _, x, d in away.values() if d < now}
        open_ = [x for x in world.open() if x not in due]
        free = [x for x in open_ if x not in taken]
        mine: str | None = None
        done: set[str] = set()
        if len(self._team) > 1:
            self._trailing = False
        if self._trailing and self._group > 2 and self._couriering:
            free = []  # behind a teammate of a larger group, past the deadline: likely explored already; home
        if free:
            reach = {r: world.distances_from(at) for r, at in sorted(self._team.items(), key=lambda kv: location_order(kv[0]))}
            pairs = sorted(
                ((d[x], location_order(r), location_order(x), r, x) for r, d in reach.items() for x in free
                 if x in d and (r != self.robot or d[x] + home.get(x, left + 1) <= left)),
            )
            if len(reach) == 1 and pairs:  # alone: its index picks among the nearest, as the fork rule does
                nearest = [p for p in pairs if p[0] == pairs[0][0]]
                pairs = [nearest[self.index % len(nearest)]]
            busy: set[str] = set()
            for _, _, _, r, x in pairs:
                if r in busy or x in done:
                    continue
                busy.add(r)
                done.add(x)
                if r == self.robot:
                    mine = x
                if self._claims.get(r, (0, "", 0))[1] != x:
                    self._claims[r] = (now, x, now + reach[r][x])
            for r in self._team:
                if r not in busy:
                    self._claims[r] = (now, "", now)
        else:
            for r in self._team:
                self._claims[r] = (now, "", now)
        if mine is not None:
            return self._towards(mine)
        still = set(world.open())
        mates = {x for x in done | {c[1] for r, c in self._claims.items() if r != self.robot} if x in still}
        dist = world.distances_from(here)
        follow = sorted((dist[x], location_order(x), x) for x in mates
                        if x in dist and x != here and dist[x] + home.get(x, left + 1) <= left)
        if follow and not self._couriering:
            self._trailing = True
            return self._towards(follow[0][2])
        return here if here == self.frontier else self._towards(self.frontier)

    @property
    def _couriering(self) -> bool:
        """Whether the walk is past its courier deadline: from then on, left with nothing open, it goes home."""
        return self._courier_after is not None and self.t >= self._courier_after

    def _towards(self, target: str) -> str:
        way = shortest_way(self._map.succ, self._map.pred, self.position, target, self._map.steps)
        assert way is not None and len(way) > 1, f"no known way from {self.position} to {target}"
        return way[1]

    def _take(self, nxt: str) -> str:
        """Make the decided move to ``nxt``, or wait (``nxt`` is where it stands: a walk waits only once it is done)."""
        world, here = self._map, self.position
        if nxt == here and self._settled_at is None:
            self._settled_at = self.t
        self.last_steps = world.move_steps(here, nxt) if nxt != here else 1
        self.path += [here] * (self.last_steps - 1) + [nxt]  # inside a passage the path lists where it left
        self._sensed_here = nxt in world.explored
        self._team = {self.robot: nxt}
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
        """What the robot has seen so far, as a map fragment under its own label (under swaps, what it heard too)."""
        return self._map.carried_fragment(self.robot) if self._swaps else self._map.fragment(self.robot)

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


def _pending(world: WalkMap, way: list[str], theirs: set[str]) -> bool:
    """Whether a location on the way back still has an unexplored successor (something left to try) of its own."""
    return any(w not in world.explored and w not in theirs for q in way for w in world.succ.get(q, ()))


def _shortest(world: WalkMap, source: str, target: str) -> list[str]:
    """A shortest known path from ``source`` to ``target`` (the new way back after a transit move)."""
    way = shortest_way(world.succ, world.pred, source, target, world.steps)
    assert way is not None, f"no known way from {source} to {target}"  # the walker only asks for ways it has driven
    return way

