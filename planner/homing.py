"""The last plan of a mission: bring every robot home to the base station.

Robots may move only once they hold the plan (``m``), and only the base
station holds it at first, so robots near the base get it first and carry it
out to the others.  :func:`homing_trajectories` builds such trajectories step
by step (relay ``m`` wherever robots are in range; robots holding ``m`` head
home; the nearest of them fetches any robot no chain reaches); the messages
are then chosen by the MILP with the moves fixed, which is fast and valid.
"""

from __future__ import annotations

import networkx as nx

from cavex.errors import InfeasibleProblem
from planner.heuristics import spread_labels
from planner.milp import build_model
from planner.plan import Plan
from planner.problem import MASTER, Problem, Robot

__all__ = ["homing_problem", "homing_trajectories", "homing_plan"]


def homing_problem(
    network, robots: list[Robot], base_robot: str, horizon: int, name: str = "homing"
) -> Problem:
    """Every mobile robot must be at the base station's location at ``horizon``; the base holds ``m``."""
    home = next(r.start for r in robots if r.id == base_robot)
    return Problem(
        format="cavex-problem/1",
        name=name,
        network=network,
        robots=robots,
        masters=[base_robot],
        final_positions={r.id: home for r in robots if not r.static},
        horizon=horizon,
    )


def homing_trajectories(problem: Problem, max_steps: int) -> dict[str, list[str]] | None:
    """Trajectories that bring everyone home while ``m`` spreads from the base; None if not within ``max_steps``."""
    base = next(r for r in problem.robots if r.id in problem.masters)
    home = base.start
    mob = problem.network.mobility
    to_home = nx.single_source_shortest_path(mob.reverse(copy=False), home)
    pos = {r.id: r.start for r in problem.robots}
    held = {r.id: {r.id} | ({MASTER} if r.id in problem.masters else set()) for r in problem.robots}
    traj = {r: [v] for r, v in pos.items()}
    movers = [r for r in problem.robots if not r.static]
    for _ in range(max_steps):
        spread_labels(problem, pos, held)
        if all(pos[r.id] == home for r in movers):
            break
        stuck = [r.id for r in movers if MASTER not in held[r.id]]
        fetchers: dict[str, str] = {}
        for s in stuck:  # the nearest robot with m goes to fetch it
            holders = [r.id for r in movers if MASTER in held[r.id] and r.id not in fetchers.values()]
            if not holders:
                continue
            try:
                best = min(holders, key=lambda h: (nx.shortest_path_length(mob, pos[h], pos[s]), h))
            except nx.NetworkXNoPath:
                continue
            fetchers[s] = best
        target_of = {h: pos[s] for s, h in fetchers.items()}
        for r in movers:
            if MASTER not in held[r.id]:
                traj[r.id].append(pos[r.id])
                continue
            goal = target_of.get(r.id)
            if goal is not None and goal != pos[r.id]:
                path = nx.shortest_path(mob, pos[r.id], goal)
            else:
                path = list(reversed(to_home.get(pos[r.id], [pos[r.id]])))
            pos[r.id] = path[1] if len(path) > 1 else pos[r.id]
            traj[r.id].append(pos[r.id])
        for r in problem.robots:
            if r.static:
                traj[r.id].append(pos[r.id])
    else:
        spread_labels(problem, pos, held)
        if not all(pos[r.id] == home for r in movers):
            return None
    T = len(next(iter(traj.values()))) - 1
    return {r: path + [path[-1]] * (T - len(path) + 1) for r, path in traj.items()}


def homing_plan(
    network, robots: list[Robot], base_robot: str, solver: str = "highs", time_limit: float | None = 30.0, name: str = "homing"
) -> tuple[Problem, Plan]:
    """The homing problem and a valid plan for it (constructive moves, optimal messages for them)."""
    max_steps = 4 * len(network.locations) + 4
    probe = homing_problem(network, robots, base_robot, 0, name)
    traj = homing_trajectories(probe, max_steps)
    if traj is None:
        raise InfeasibleProblem(name, f"up to {max_steps}", "some robot can neither get the plan nor reach the base")
    T = len(next(iter(traj.values()))) - 1
    problem = homing_problem(network, robots, base_robot, T, name)
    model = build_model(problem)
    model.fix_trajectories(traj)
    return problem, model.solve(solver=solver, time_limit=time_limit)
