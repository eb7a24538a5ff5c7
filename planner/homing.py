"""The last plan of a mission: every robot drives back to the base, information-consistently.

The base station plans it like any cycle and only it holds the plan (``m``)
at first. A robot holding ``m`` drives home along a shortest path of the known
map; a robot without ``m`` may not move until a holder is at its location or
in radio range and hands ``m`` over (relay chains included), after which it
drives home too; one already home gets ``m`` as well, which tells it the
mission is over. When nobody passes a waiting robot on the way home, the
holder whose route grows least makes a detour to it (cheapest insertion) and
the plan is worked out again; every detour reaches one more robot, so this
ends. A robot that no holder can reach stays where it is: it is *stranded*.

The plan is built step by step, not by the MILP (a homing problem with every
robot's final position is large and has an obvious good answer), and is
checked against every rule of spec section 3 like any other plan.

Examples
--------
>>> from planner.network import CommunicationEdge, Location, MobilityEdge, Network
>>> line = Network(locations=[Location(id=str(i)) for i in range(3)],
...                mobility_edges=[MobilityEdge(u="0", v="1"), MobilityEdge(u="1", v="2")],
...                communication_edges=[CommunicationEdge(u="0", v="1")])
>>> h = homecoming(line, {"base": "0", "r1": "1", "r2": "2"}, {"base"}, {"base"}, "0")
>>> h.plan.trajectories["r1"], h.plan.trajectories["r2"], h.stranded
(['1', '2', '1', '0'], ['2', '2', '1', '0'], [])
"""

from __future__ import annotations

import time
from collections import deque

from cavex.errors import InvalidPlan
from planner.check import check_plan
from planner.extract import build_plan
from planner.network import Network, location_order
from planner.plan import Communication, Plan, SolverInfo
from planner.problem import MASTER, Problem, Robot

__all__ = ["Homecoming", "homecoming"]


class Homecoming:
    """A homing problem and plan; ``stranded`` are robots no holder of ``m`` can reach (they stay)."""

    def __init__(self, problem: Problem, plan: Plan, stranded: list[str], seconds: float) -> None:
        self.problem = problem
        self.plan = plan
        self.stranded = stranded
        self.seconds = seconds


class _Roads:
    """Fewest-move distances to targets over the known map, computed once per target."""

    def __init__(self, network: Network) -> None:
        self.succ: dict[str, list[str]] = {v: sorted(network.mobility.successors(v), key=location_order) for v in network.ids}
        self.pred = {v: list(network.mobility.predecessors(v)) for v in network.ids}
        self._to: dict[str, dict[str, int]] = {}

    def to(self, target: str) -> dict[str, int]:
        if target not in self._to:
            dist = {target: 0}
            todo = deque([target])
            while todo:
                v = todo.popleft()
                for u in self.pred[v]:
                    if u not in dist:
                        dist[u] = dist[v] + 1
                        todo.append(u)
            self._to[target] = dist
        return self._to[target]

    def d(self, a: str, b: str) -> float:
        return self.to(b).get(a, float("inf"))

    def step(self, here: str, target: str) -> str:
        dist = self.to(target)
        return min((w for w in self.succ[here] if dist.get(w, -1) == dist[here] - 1), key=location_order)


def _simulate(
    roads: _Roads,
    comm: dict[str, set[str]],
    start: dict[str, str],
    mobile: set[str],
    holders: set[str],
    routes: dict[str, list[str]],
    home: str,
) -> tuple[dict[str, list[str]], list[Communication], set[str], set[str]]:
    """Run the homecoming: trajectories, the ``m`` hand-overs, who never got ``m``, who got it."""
    pos = dict(start)
    has = set(holders)
    todo = {r: list(routes.get(r, [])) for r in mobile}
    traj = {r: [v] for r, v in pos.items()}
    comms: list[Communication] = []
    waiting = {r for r in mobile if r not in has}  # one at home too: m tells it the mission is over
    t = 0
    while True:
        # hand m on, relay chains included, to every waiting robot in reach of a holder
        reached = True
        while reached and waiting:
            reached = False
            for h in sorted(has, key=location_order):
                for r in sorted(waiting, key=location_order):
                    if pos[r] == pos[h] or pos[r] in comm[pos[h]]:
                        comms.append(Communication(t=t, sender=h, receiver=r, info=MASTER))
                        has.add(r)
                        waiting.discard(r)
                        reached = True
        moving = False
        for r in sorted(mobile, key=location_order):
            if r not in has:
                continue
            route = todo[r]
            while route and (route[0] == pos[r] or roads.d(pos[r], route[0]) == float("inf")):
                route.pop(0)
            target = route[0] if route else home
            if pos[r] != target and roads.d(pos[r], target) < float("inf"):
                pos[r] = roads.step(pos[r], target)
                moving = True
        if not moving:
            break
        t += 1
        for r in traj:
            traj[r].append(pos[r])
    return traj, comms, waiting, has


def homecoming(
    network: Network,
    positions: dict[str, str],
    holders: set[str],
    static: set[str],
    home: str,
    name: str = "mission",
) -> Homecoming:
    """Plan every mobile robot's way back to ``home`` (see the module docstring).

    Parameters
    ----------
    network
        The known map (every position must be on it).
    positions
        Where each robot is, the static ones (the base station) included.
    holders
        The robots that hold the plan ``m`` at first: the masters.
    static
        The robots that never move.
    home
        The base location.

    Returns
    -------
    Homecoming
        The problem (masters, final positions at ``home`` for every robot that
        can get there), its plan (solver ``shortest-paths``), the stranded robots.

    Raises
    ------
    InvalidPlan
        If the plan built breaks a rule (a bug, never expected).
    """
    began = time.perf_counter()
    roads = _Roads(network)
    comm = {v: set(network.communication.successors(v)) for v in network.ids}
    mobile = {r for r in positions if r not in static}
    routes: dict[str, list[str]] = {}
    for _ in range(2 * len(mobile) + 1):  # a detour reaches one more robot; the bound only guards that
        traj, comms, waiting, has = _simulate(roads, comm, positions, mobile, holders, routes, home)
        # whoever gets m can fetch the others; a robot without m has not moved, so it leaves from its start
        drivers = sorted(has & mobile, key=location_order)
        if not waiting or not drivers:
            break
        # the waiting robot nearest to a driver's route, by the cheapest detour
        best: tuple[float, str, str, int] | None = None
        for r in sorted(waiting, key=location_order):
            v = positions[r]
            for h in drivers:
                stops = [positions[h]] + routes.get(h, []) + [home]
                for k in range(1, len(stops)):
                    extra = roads.d(stops[k - 1], v) + roads.d(v, stops[k]) - roads.d(stops[k - 1], stops[k])
                    if best is None or extra < best[0]:
                        best = (extra, r, h, k)
        if best is None or best[0] == float("inf"):
            break  # nobody can get to the robots still waiting: they stay where they are
        _extra, r, h, k = best
        route = routes.setdefault(h, [])
        route.insert(k - 1, positions[r])
    T = len(next(iter(traj.values()))) - 1
    robots = [Robot(id=r, start=positions[r], static=r in static, explorer=False) for r in positions]
    finals = {r: home for r in sorted(mobile, key=location_order) if traj[r][-1] == home}
    problem = Problem(
        format="cavex-problem/1",
        name=f"{name}-home",
        network=network,
        robots=robots,
        masters=sorted(holders, key=location_order),
        final_positions=finals,
        horizon=T,
    )
    seconds = time.perf_counter() - began
    plan = build_plan(problem, traj, comms, SolverInfo(name="shortest-paths", status="heuristic", seconds=round(seconds, 4)))
    report = check_plan(problem, plan)
    if not report.valid:  # pragma: no cover - built to the rules
        raise InvalidPlan(report.violations)
    stranded = sorted((r for r in mobile if traj[r][-1] != home), key=location_order)
    return Homecoming(problem, plan, stranded, seconds)
