"""The two problems of a cycle, posed from what the base station knows.

:func:`pre_problem` is Problem 1 (send explorers to frontiers, spreading
``m`` from the base station); :func:`assign_explorers` reads who explores
where from its plan; :func:`post_problem` is Problem 2 (bring every
explorer's data to the base station), which :func:`homeward_plan` answers
without a solver for a homeward cycle.  Both the whole-network planner
(:mod:`planner.cycle`) and the clustered one (:mod:`planner.clustering`) pose
them here.
"""

from __future__ import annotations

from collections.abc import Sequence

from planner.check import holdings
from planner.cycle_plan import Assignment, MissionState
from planner.plan import Communication, Plan, SolverInfo
from planner.problem import MASTER, Connectivity, Frontier, Problem, Robot

__all__ = ["assign_explorers", "homeward_plan", "post_problem", "pre_horizon", "pre_problem", "team_robots"]


def team_robots(state: MissionState) -> list[Robot]:
    """The team as a problem's robots: the base station is static and never explores."""
    out = []
    for r in state.robots:
        static = r.static or r.id == state.base_robot
        explorer = r.explorer if r.explorer is not None else not static
        if r.id == state.base_robot:
            explorer = False
        out.append(Robot(id=r.id, start=r.at, static=static, explorer=explorer))
    return out


def pre_horizon(state: MissionState, robots: list[Robot]) -> int:
    """Long enough that each explorer could reach a distinct one of the nearest frontiers."""
    hops = state.network.hops
    movers = [r for r in robots if r.explores and not r.static]
    if not movers or not state.frontiers:
        return 0
    dist = sorted(min(hops[r.start].get(f.location, 10**6) for r in movers) for f in state.frontiers)
    k = min(len(movers), len(dist))
    return max(1, min(state.max_horizon, dist[k - 1]))


def pre_problem(state: MissionState, horizon: int) -> Problem:
    """Problem 1 of a cycle: send explorers to frontiers, distributing ``m`` from the base station."""
    return Problem(
        format="cavex-problem/1",
        name=f"{state.name}-c{state.cycle}-pre",
        network=state.network,
        robots=team_robots(state),
        masters=[state.base_robot],
        frontiers=[Frontier(location=f.location, reward=f.reward, decay=f.decay) for f in state.frontiers],
        collision=state.collision,
        horizon=horizon,
    )


def assign_explorers(problem: Problem, plan: Plan, steps: int) -> list[Assignment]:
    """Explorers standing at a frontier with ``m`` at T, indexed by arrival order per frontier."""
    T = plan.horizon
    held = holdings(problem, plan)[T]
    frontier_at = {f.location for f in problem.frontiers}
    by_frontier: dict[str, list[tuple[int, str]]] = {}
    for r in problem.robots:
        loc = plan.trajectories[r.id][T]
        if not r.explores or loc not in frontier_at or MASTER not in held[r.id]:
            continue
        path = plan.trajectories[r.id]
        arrived = T
        while arrived > 0 and path[arrived - 1] == loc:
            arrived -= 1
        by_frontier.setdefault(loc, []).append((arrived, r.id))
    out = []
    for loc, robots in sorted(by_frontier.items()):
        for i, (_t, rid) in enumerate(sorted(robots)):
            out.append(Assignment(robot=rid, frontier=loc, index=i, start=T, steps=steps))
    return out


def post_problem(state: MissionState, pre: Problem, plan: Plan, explorers: list[Assignment]) -> Problem:
    """Problem 2 of a cycle: bring every explorer's data to the base station."""
    T = plan.horizon
    held = holdings(pre, plan)[T]
    robots = [
        Robot(id=r.id, start=plan.trajectories[r.id][T], static=r.static, explorer=r.explorer) for r in pre.robots
    ]
    masters = sorted(r for r, labels in held.items() if MASTER in labels)
    import networkx as nx  # not at import time: robots read cycle plans without networkx

    home = nx.single_source_dijkstra_path_length(state.network.mobility.reverse(copy=False), state.base.at, weight="steps")
    need = [a.robot for a in explorers]
    horizon = max((home.get(a.frontier, 0) for a in explorers), default=0)
    return Problem(
        format="cavex-problem/1",
        name=f"{state.name}-c{state.cycle}-post",
        network=state.network,
        robots=robots,
        masters=masters,
        connectivity=[Connectivity(src=need, snk=[state.base_robot])] if need else [],
        collision=state.collision,
        horizon=horizon,
    )


def homeward_plan(problem: Problem, explorers: Sequence[str], base_robot: str) -> Plan:
    """Post-exploration of a homeward cycle: every robot drives home, each explorer hands its label over on the way.

    ``problem`` is the cycle's post problem (robots where the pre plan leaves
    them, explorers at their frontiers). Every robot that holds ``m`` and may
    move takes a shortest way home over the map, without a stop; every
    explorer sends its label to the base station at the first step at which
    it stands in the base station's radio range both ways (the
    acknowledgement comes back), outside any passage. No robot waits for
    another and no message is between robots, so each robot can start its
    part as soon as its own walk is done (:class:`planner.schedule.CycleSchedule`)
    and the plan stays valid: the base station does not move. An explorer with
    no way into range sends nothing (the checker then finds its label missing).
    """
    from planner.assembly import build_plan
    from planner.durations import arc_steps, in_passage, timed_path
    from planner.network import shortest_way

    base = problem.by_id[base_robot]
    home = base.start
    net = problem.network
    succ: dict[str, list[str]] = {v: [] for v in net.ids}
    pred: dict[str, list[str]] = {v: [] for v in net.ids}
    for a, b in net.mobility.edges:
        succ[a].append(b)
        pred[b].append(a)
    steps = arc_steps(net)
    masters = set(problem.masters)
    ways: dict[str, list[str]] = {}
    for r in problem.robots:
        way = shortest_way(succ, pred, r.start, home, steps) if r.id in masters and not r.static else None
        ways[r.id] = timed_path(way, steps) if way is not None else [r.start]
    T = max(len(w) for w in ways.values()) - 1
    trajectories = {r: w + [w[-1]] * (T + 1 - len(w)) for r, w in ways.items()}
    radio = net.communication
    comms = []
    for e in explorers:
        path = trajectories[e]
        inside = in_passage(path, steps)
        t = next((t for t, p in enumerate(path) if t not in inside
                  and (p == home or (radio.has_edge(p, home) and radio.has_edge(home, p)))), None)
        if t is not None:
            comms.append(Communication.model_validate({"t": t, "from": e, "to": base.id, "info": e}))
    comms.sort(key=lambda c: (c.t, c.sender))
    return build_plan(problem, trajectories, comms, SolverInfo(name="homeward", status="optimal", seconds=0.0))
