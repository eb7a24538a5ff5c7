"""The base station's side of a mission: what it knows, what it plans next, and the mission clock.

Both ways of running a mission decide through one :class:`BaseStation`, so
they decide alike: the robot runtime (one process per robot,
:mod:`executive.robot.runtime`) and the discrete-time simulator
(:mod:`sim.mission`).

Map. The base station's map is the merge of every map fragment it holds (its
own sensing and what robots brought back, :func:`executive.comm.store.merge_fragments`),
cut to the locations somebody has seen (with coordinates): a location only an
edge names is not on it yet. Its *frontiers* are the locations it knows of but
that nobody has stood at and sensed from yet: only there can unknown
neighbours hide, and a dead-end tip stays a frontier until somebody looks.

Planning state. Each cycle is planned on the map cut to what matters
(:func:`planning_map`: fully explored dead ends nobody stands in are left
out), with every robot where the last cycle left it and ``max_horizon`` at
least the distance from any robot to any frontier. The policy
(:mod:`executive.robot.policy`, ``cavex`` or ``paper``) sets the exploration budget
and the frontiers' rewards, and shapes the planned cycle before it is sent.

Decisions. The next cycle is the homing plan (every robot drives home,
:mod:`planner.homing`; only the base station holds it at first) once no
frontier is open, after ``max_cycles`` exploration cycles, or when the mission
makes no progress: a cycle in which the base learns nothing and nothing moves,
or :data:`STALL_CYCLES` cycles in a row in which it learns nothing.

Clock. Mission steps count mobility steps from the start of the first plan;
cycles follow each other without gaps (a cycle starts at the step the last
one ended: planning takes no step). :func:`mission_seconds` puts the planning
back on the clock in seconds, as the team waits for each plan. A fragment that brings the base
something new is a :class:`Delivery` at the step its label reached the base
in the plan; the mission's ``steps`` is the step of the last delivery, its
``home_step`` the step at which the homing plan has the last robot it can
reach at home.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from cavex import defaults
from executive.comm.store import MapFragment, merge_fragments
from executive.robot.policy import Policy, courier_after, exploration_budget, frontier_decay, frontier_reward, homeward
from planner.cycle import plan_cycle
from planner.cycle_plan import CyclePlan, MissionState, Phase, StateFrontier, StateRobot, Timing
from planner.homing import homecoming
from planner.network import Network, location_order
from planner.plan import Plan, settled_from
from planner.schedule import CycleSchedule

__all__ = [
    "STALL_CYCLES",
    "BaseStation",
    "Delivery",
    "mission_seconds",
    "plan_moves",
    "planning_map",
]

STALL_CYCLES = 3
"""Cycles in a row in which the base station learns nothing, after which the mission gives up."""


def planning_map(network: Network, keep: set[str]) -> Network:
    """The part of a map that matters for planning: dead ends nobody needs are cut off, repeatedly.

    A location is cut when it has at most one neighbour (by mobility or
    communication edges, either direction) and is not in ``keep`` (the base,
    the frontiers, where robots stand). In a tree-shaped cave that removes every
    fully explored side branch with no robot in it; no path between kept
    locations is lost, so every plan on the cut map is a plan on the whole one.
    """
    nbrs: dict[str, set[str]] = {v: set() for v in network.ids}
    for g in (network.mobility, network.communication):
        for a, b in g.edges:
            nbrs[a].add(b)
            nbrs[b].add(a)
    cut: set[str] = set()
    todo = [v for v in network.ids if len(nbrs[v]) <= 1 and v not in keep]
    while todo:
        v = todo.pop()
        if v in cut or v in keep or len(nbrs[v]) > 1:
            continue
        cut.add(v)
        for w in nbrs.pop(v):
            nbrs[w].discard(v)
            if len(nbrs[w]) <= 1 and w not in keep:
                todo.append(w)
    if not cut:
        return network
    return Network(
        locations=[loc for loc in network.locations if loc.id not in cut],
        mobility_edges=[e for e in network.mobility_edges if e.u not in cut and e.v not in cut],
        communication_edges=[e for e in network.communication_edges if e.u not in cut and e.v not in cut],
    )


@dataclass(frozen=True)
class Delivery:
    """A fragment that brought the base station something new: whose, in which cycle, at which mission step."""

    label: str
    cycle: int
    step: int


def mission_seconds(steps: int, step_seconds: float, planning_seconds: float) -> float:
    """The mission clock at mission step ``steps``: its moves at ``step_seconds`` each, plus the plans waited for.

    Steps count moves only; every plan the team waited for by then (a cycle
    starts once it is planned, the homing plan too) adds its solve time, as it
    does on the real stack. ``cavex sim`` and ``cavex run`` report
    ``data_seconds`` and ``mission_seconds`` by this one rule.
    """
    return round(steps * step_seconds + planning_seconds, 3)


def plan_moves(cyc: CyclePlan) -> int:
    """Moves in a cycle's pre- and post-exploration plans, all robots together."""
    return sum(
        1
        for phase in (cyc.pre, cyc.post)
        if phase.plan is not None
        for path in phase.plan.trajectories.values()
        for a, b in itertools.pairwise(path)
        if a != b
    )


def _last_arrival(plan: Plan, home: str) -> int:
    """Plan step from which every robot that ends at ``home`` stays there (0 if nobody moves home)."""
    return max((settled_from(path) for path in plan.trajectories.values() if path[-1] == home), default=0)


class BaseStation:
    """The base station's knowledge and decisions between cycles (see the module docstring).

    Parameters
    ----------
    robot
        The base station's robot id.
    team
        The mobile robots' ids.
    home
        The base location: where the base station stands and everybody starts.
    name
        The mission's name (problems and plans are named after it).
    exploration_steps, solver, time_limit, clusters
        Passed on to the cycle planner.
    max_cycles
        Exploration cycles after which the robots are sent home.
    planner
        The cycle planner, called like :func:`planner.cycle.plan_cycle`.
    policy
        ``cavex`` or ``paper``: how each cycle's exploration budget is set (:mod:`executive.robot.policy`).
    """

    def __init__(
        self,
        robot: str,
        team: Iterable[str],
        home: str,
        *,
        name: str = "mission",
        exploration_steps: int = defaults.EXPLORATION_STEPS,
        solver: str = "highs",
        time_limit: float | None = defaults.TIME_LIMIT,
        max_cycles: int = defaults.MAX_CYCLES,
        clusters: Literal["auto", "off"] | int = "auto",
        planner: Callable[..., CyclePlan] = plan_cycle,
        policy: Policy = "cavex",
    ) -> None:
        self.robot = robot
        self.policy: Policy = policy
        self.team = sorted(team, key=location_order)
        self.home = home
        self.name = name
        self.exploration_steps = exploration_steps
        self.solver = solver
        self.time_limit = time_limit
        self.max_cycles = max_cycles
        self.clusters = clusters
        self.planner = planner
        self.fragments: list[MapFragment] = []
        self.came: dict[str, MapFragment] = {}
        """Each label's latest fragment, news or not: what reached the base station from that robot
        (a robot that carries its teammates' data home may bring nothing new of its own)."""
        self.positions: dict[str, str] = {r: home for r in [robot, *self.team]}
        self.cycles: list[CyclePlan] = []
        """The exploration cycles planned so far (the homing plan is not one)."""
        self.homing: CyclePlan | None = None
        self.stranded: list[str] = []
        """Robots the homing plan cannot reach: they stay where they are."""
        self.deliveries: list[Delivery] = []
        self.home_step = 0
        """Mission step at which the last robot the homing plan brings home is there (0 before it ran)."""
        self.planning_seconds = 0.0
        self.clock = 0
        """Mission step at which the next cycle starts."""
        self.reason = ""
        """Why the robots were sent home (empty while the mission explores)."""
        self.lost: dict[str, tuple[int, str]] = {}
        """Robots gone for good: the cycle in which they were lost, and why."""
        self.finished: list[str] = []
        """Robots that checked in at the end of a last plan (:func:`executive.robot.vigil.check_ins`): done, home."""
        self.returned: set[str] = set()
        """Robots that came back after they were given up and whose label has not reached the base station since."""
        self._stalled = 0

    # ------------------------------------------------------------- the map
    def sense(self, fragment: MapFragment) -> None:
        """What the base station sees from where it stands."""
        self.fragments.append(fragment)

    def known(self) -> tuple[Network, list[str]]:
        """The base station's map (locations somebody has seen) and its open frontiers."""
        merged = merge_fragments(self.fragments)
        located = {loc.id for f in self.fragments for loc in f.locations}
        net = merged.network
        if len(located) < len(net.ids):
            net = Network(
                locations=[loc for loc in net.locations if loc.id in located],
                mobility_edges=[e for e in net.mobility_edges if e.u in located and e.v in located],
                communication_edges=[e for e in net.communication_edges if e.u in located and e.v in located],
            )
        return net, [f for f in merged.frontiers if f in located]

    def news(self, fragment: MapFragment) -> bool:
        """Whether ``fragment`` tells the base station anything it does not know yet."""
        ids = {loc.id for f in self.fragments for loc in f.locations}
        explored = {x for f in self.fragments for x in f.explored}
        arcs = {a for f in self.fragments for e in f.mobility_edges for a in e.arcs()}
        return (
            any(loc.id not in ids for loc in fragment.locations)
            or any(x not in explored for x in fragment.explored)
            or any(a not in arcs for e in fragment.mobility_edges for a in e.arcs())
        )

    # ------------------------------------------------------------- planning
    @property
    def cycle(self) -> int:
        """Number of the next cycle to plan."""
        return len(self.cycles) + 1

    def state(self) -> MissionState:
        """The next cycle's planning state: the map cut to what matters, every robot, every frontier."""
        net, frontiers = self.known()
        net = planning_map(net, {self.home, *frontiers, *self.positions.values()})
        hops = net.hops
        reach = [d for r in self.team for f in frontiers if (d := hops[self.positions[r]].get(f)) is not None]
        reward = frontier_reward(net, self.home, frontiers)
        budget = exploration_budget(self.policy, self.exploration_steps, net, self.home, frontiers)
        return MissionState(
            name=self.name,
            cycle=self.cycle,
            network=net,
            base_robot=self.robot,
            robots=[StateRobot(id=self.robot, at=self.positions[self.robot], static=True, explorer=False)]
            + [StateRobot(id=r, at=self.positions[r]) for r in self.team],
            frontiers=[StateFrontier(location=f, reward=reward, decay=frontier_decay(self.policy)) for f in frontiers],
            exploration_steps=budget,
            max_horizon=max(24, max(reach, default=1)),
            homeward=homeward(self.policy),
            courier_after=courier_after(self.policy, self.exploration_steps),
        )

    def next_cycle(self) -> CyclePlan:
        """Plan the next cycle, or the homing plan once the mission should stop (then :attr:`homing` is set)."""
        _net, frontiers = self.known()
        if not self.reason:
            if not frontiers:
                self.reason = "every frontier explored"
            elif len(self.cycles) >= self.max_cycles:
                self.reason = f"stopped after max_cycles={self.max_cycles} with {len(frontiers)} frontier(s) open"
        if self.reason:
            return self._homing()
        cyc = self.planner(self.state(), solver=self.solver, time_limit=self.time_limit, clusters=self.clusters)
        self.planning_seconds += cyc.planning_seconds
        self.cycles.append(cyc)
        return cyc

    def _homing(self) -> CyclePlan:
        net, _ = self.known()
        home = homecoming(net, dict(self.positions), {self.robot}, {self.robot}, self.home, name=self.name)
        self.planning_seconds += home.seconds
        self.stranded = home.stranded
        T = home.plan.horizon
        # a last plan made again (after a loss in the last one, or for a robot taken back) gets the next number:
        # every robot that finished or gave the last one up waits for the plan of the next cycle, and takes it
        # whatever its step only under that number (a plan of a cycle behind is a finished cycle's re-send)
        number = self.homing.cycle + 1 if self.homing is not None else self.cycle
        self.homing = CyclePlan(
            name=self.name,
            cycle=number,
            base_robot=self.robot,
            pre=Phase(problem=home.problem, plan=home.plan),
            exploration=[],
            post=Phase(problem=home.problem, plan=None),
            timing=Timing(pre_end=T, exploration_start=T, exploration_end=T, post_start=T, post_end=T),
            planning_seconds=home.seconds,
            notes=[f"homing: {self.reason}"] + ([f"stranded: {', '.join(home.stranded)}"] if home.stranded else []),
        )
        return self.homing

    # ------------------------------------------------------------- losses
    def lose(self, robots: Iterable[str], cycle: int, reason: str) -> None:
        """Robots gone for good: later cycles are planned without them."""
        for r in sorted(robots, key=location_order):
            if r in self.team:
                self.team.remove(r)
                self.positions.pop(r, None)
                self.lost[r] = (cycle, reason)

    def finish(self, robots: Iterable[str]) -> None:
        """Robots done with the mission (home, checked in): a last plan made again leaves them out."""
        for r in sorted(robots, key=location_order):
            if r in self.team:
                self.team.remove(r)
                self.positions.pop(r, None)
                self.finished.append(r)

    def wait_at(self, positions: Mapping[str, str]) -> None:
        """Where teammates said they wait for a plan (one may have driven home on its own): the next plan starts there."""
        for r, at in positions.items():
            if r in self.team:
                self.positions[r] = at

    def rejoin(self, robot: str, at: str) -> None:
        """A robot given up came back (heard again, waiting at ``at``): later cycles are planned with it again."""
        if robot in self.lost:
            del self.lost[robot]
            self.team = sorted([*self.team, robot], key=location_order)
            self.positions[robot] = at
            self.returned.add(robot)

    def received_from(self, robot: str) -> MapFragment:
        """Everything the base station got under ``robot``'s label."""
        from executive.comm.store import union_fragments

        return union_fragments(robot, [f for f in self.fragments if f.robot == robot]
                               + ([self.came[robot]] if robot in self.came else []))

    # ------------------------------------------------------------- end of a cycle
    def absorb(
        self,
        cyc: CyclePlan,
        received: Mapping[str, MapFragment],
        positions: Mapping[str, str] | None = None,
        length: int | None = None,
        walks: Mapping[str, int] | None = None,
    ) -> list[Delivery]:
        """End of cycle ``cyc``: merge the fragments that came back, note where robots are, move the clock.

        ``received`` maps each label the base station holds at the cycle's end
        to its fragment. A cycle given up after a loss passes where the robots
        are (``positions``) and how many steps it lasted (``length``); otherwise
        the plan says both. Returns the deliveries (fragments with news), in
        the order they reached the base. ``walks``: in a homeward cycle, how long
        each explorer's walk took (it sets when each robot rejoined, so when
        its label arrived and when the cycle ended: :class:`CycleSchedule`).
        """
        before = self._outlook()
        self.returned -= set(received)
        schedule = CycleSchedule(cyc, walks=walks)  # its last step is how long the cycle lasts, unless it was given up
        arrival = schedule.arrivals(self.robot)
        steps = schedule.last if length is None else length
        got: list[Delivery] = []

        def came_at(label: str) -> int:
            return min(arrival.get(label, schedule.last), length or schedule.last)

        # in the order the labels came: under swaps robots carry each other's data, and the first copy is the news
        for label in sorted(received, key=lambda x: (came_at(x), location_order(x))):
            fragment = received[label]
            if label != self.robot:
                self.came[label] = fragment
            if label == self.robot or not self.news(fragment):
                continue
            self.fragments.append(fragment)
            got.append(Delivery(label, cyc.cycle, self.clock + came_at(label)))
        got.sort(key=lambda d: (d.step, location_order(d.label)))
        self.deliveries += got
        last = cyc.post.plan if cyc.post.plan is not None else cyc.pre.plan
        if positions is not None:
            self.positions.update({r: at for r, at in positions.items() if r in self.positions})
        elif last is not None:
            self.positions.update({r: path[-1] for r, path in last.trajectories.items() if r in self.positions})
        homing = self.homing is not None and cyc.cycle == self.homing.cycle  # the runtime passes a copy of it
        if homing:
            if length is not None:
                self.home_step = self.clock + length
            else:
                self.home_step = self.clock + (_last_arrival(last, self.home) if last is not None else 0)
        self.clock += steps
        if not homing and not self.reason:
            learned = self._outlook() != before
            self._stalled = 0 if learned else self._stalled + 1
            _net, frontiers = self.known()
            if not learned and not plan_moves(cyc) and not cyc.exploration:
                self.reason = (
                    f"no progress in cycle {cyc.cycle}: the base station learned nothing and no robot moved "
                    f"({len(frontiers)} frontier(s) open, {len(cyc.exploration)} explorer(s) assigned)"
                )
            elif self._stalled >= STALL_CYCLES:
                self.reason = (
                    f"no progress: the base station learned nothing in {self._stalled} cycles in a row "
                    f"(up to cycle {cyc.cycle})"
                )
        return got

    def _outlook(self) -> tuple[frozenset[str], frozenset[str], frozenset[tuple[str, str]]]:
        net, frontiers = self.known()
        return frozenset(net.ids), frozenset(frontiers), frozenset(net.mobility.edges)

    # ------------------------------------------------------------- checkpoints
    def snapshot(self) -> dict[str, Any]:
        """Everything the base station knows and decided, as JSON data (for checkpoints)."""
        return {
            "fragments": [f.model_dump(mode="json") for f in self.fragments],
            "came": {r: f.model_dump(mode="json") for r, f in self.came.items()},
            "positions": self.positions,
            "cycles": [c.model_dump(mode="json", by_alias=True) for c in self.cycles],
            "homing": self.homing.model_dump(mode="json", by_alias=True) if self.homing is not None else None,
            "stranded": self.stranded,
            "deliveries": [[d.label, d.cycle, d.step] for d in self.deliveries],
            "planning_seconds": self.planning_seconds,
            "home_step": self.home_step,
            "clock": self.clock,
            "reason": self.reason,
            "stalled": self._stalled,
            "team": self.team,
            "lost": {r: list(v) for r, v in self.lost.items()},
            "returned": sorted(self.returned),
            "finished": self.finished,
        }

    def restore(self, data: Mapping[str, Any]) -> None:
        """Take the state :meth:`snapshot` saved."""
        self.fragments = [MapFragment.model_validate(f) for f in data["fragments"]]
        self.came = {str(r): MapFragment.model_validate(f) for r, f in data.get("came", {}).items()}
        self.positions = dict(data["positions"])
        self.cycles = [CyclePlan.model_validate(c) for c in data["cycles"]]
        self.homing = CyclePlan.model_validate(data["homing"]) if data.get("homing") is not None else None
        self.stranded = list(data.get("stranded", []))
        self.deliveries = [Delivery(str(a), int(b), int(c)) for a, b, c in data.get("deliveries", [])]
        self.planning_seconds = float(data.get("planning_seconds", 0.0))
        self.clock = int(data.get("clock", 0))
        self.home_step = int(data.get("home_step", 0))
        self.reason = str(data.get("reason", ""))
        self._stalled = int(data.get("stalled", 0))
        self.team = list(data.get("team", self.team))
        self.lost = {r: (int(c), str(why)) for r, (c, why) in data.get("lost", {}).items()}
        self.returned = set(data.get("returned", []))
        self.finished = list(data.get("finished", []))

    # ------------------------------------------------------------- the outcome
    @property
    def steps(self) -> int:
        """Mission step at which the last fragment with news reached the base (0 if none)."""
        return max((d.step for d in self.deliveries), default=0)

    @property
    def data_planning_seconds(self) -> float:
        """Seconds spent planning the cycles up to the one whose delivery was the last with news.

        The team waits for every plan (a cycle starts once it is planned), so
        these seconds come before the data step on the mission clock
        (:func:`mission_seconds`).
        """
        last = max(self.deliveries, key=lambda d: d.step, default=None)
        if last is None:
            return 0.0
        return sum(c.planning_seconds for c in self.cycles if c.cycle <= last.cycle)

    @property
    def over(self) -> bool:
        """Whether the homing plan has been made."""
        return self.homing is not None
