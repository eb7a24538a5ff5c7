"""Seeded random tiny planning problems, small enough for the exhaustive reference solver.

Every optional part of the problem format shows up in some seeds: oneway
mobility and communication edges, masters (none, one or two), static robots,
explorer flags, frontiers with decay, connectivity requirements, final
positions and a collision set. The same seed always gives the same problem.
"""

from __future__ import annotations

import random
from typing import Any

from planner.problem import Problem
from planner.validation import parse_model

__all__ = ["random_problem", "random_problem_data"]

MOBILITY_COSTS = (1.0, 2.0, 3.0, 1.0, 2.0, 0.5)
"""Mobility edge costs to draw from (mostly 1-3, sometimes 0.5)."""


def _mobility_edges(rng: random.Random, locs: list[str]) -> list[dict[str, Any]]:
    """A random spanning tree plus a few extra edges; sometimes one edge is oneway."""
    edges: list[dict[str, Any]] = []
    pairs: set[frozenset[str]] = set()
    order = locs[:]
    rng.shuffle(order)
    for i in range(1, len(order)):
        u, v = order[i], rng.choice(order[:i])
        edges.append({"u": u, "v": v, "cost": rng.choice(MOBILITY_COSTS)})
        pairs.add(frozenset((u, v)))
    for _ in range(rng.randint(0, 2)):
        u, v = rng.sample(locs, 2)
        if frozenset((u, v)) not in pairs:
            edges.append({"u": u, "v": v, "cost": rng.choice(MOBILITY_COSTS)})
            pairs.add(frozenset((u, v)))
    if rng.random() < 0.3:
        rng.choice(edges)["oneway"] = True
    return edges


def _communication_edges(rng: random.Random, locs: list[str]) -> list[dict[str, Any]]:
    """Some (not all) location pairs can talk, at 0.01-0.1; sometimes oneway."""
    edges = []
    for i, u in enumerate(locs):
        for v in locs[i + 1 :]:
            if rng.random() < 0.4:
                a, b = (u, v) if rng.random() < 0.5 else (v, u)
                edge: dict[str, Any] = {"u": a, "v": b, "cost": rng.randint(1, 10) / 100}
                if rng.random() < 0.2:
                    edge["oneway"] = True
                edges.append(edge)
    return edges


def random_problem_data(seed: int) -> dict[str, Any]:
    """The JSON object of a random tiny problem (see :func:`random_problem`)."""
    rng = random.Random(seed)
    locs = [str(i) for i in range(rng.randint(3, 6))]
    robots_ids = [f"r{i}" for i in range(rng.randint(2, 3))]
    robots: list[dict[str, Any]] = []
    static = rng.choice(robots_ids) if rng.random() < 0.35 else None
    for rid in robots_ids:
        robot: dict[str, Any] = {"id": rid, "start": rng.choice(locs)}
        if rid == static:
            robot["static"] = True
        if rng.random() < 0.25:
            robot["explorer"] = rng.random() < 0.5
        robots.append(robot)
    data: dict[str, Any] = {
        "format": "cavex-problem/1",
        "name": f"random-{seed}",
        "network": {
            "locations": [{"id": s} for s in locs],
            "mobility_edges": _mobility_edges(rng, locs),
            "communication_edges": _communication_edges(rng, locs),
        },
        "robots": robots,
        "horizon": rng.randint(0, 3),
    }
    n_masters = rng.choice((0, 1, 1, 2))
    if n_masters:
        data["masters"] = rng.sample(robots_ids, n_masters)
    if rng.random() < 0.7:
        data["frontiers"] = [
            {"location": s, "reward": float(rng.randint(5, 100)), "decay": rng.choice((0.4, 0.7, 1.0))}
            for s in rng.sample(locs, rng.randint(1, 2))
        ]
    if rng.random() < 0.5:
        data["connectivity"] = [
            {"src": rng.sample(robots_ids, rng.randint(1, 2)), "snk": rng.sample(robots_ids, 1)}
            for _ in range(rng.randint(1, 2))
        ]
    if rng.random() < 0.35:
        data["final_positions"] = {rid: rng.choice(locs) for rid in rng.sample(robots_ids, rng.randint(1, 2))}
    if rng.random() < 0.3:
        data["collision"] = {
            "robots": rng.sample(robots_ids, rng.randint(2, len(robots_ids))),
            "locations": rng.sample(locs, rng.randint(1, 2)),
        }
    return data


def random_problem(seed: int) -> Problem:
    """A random tiny problem: 2-3 robots, 3-6 locations, horizon 0-3, random optional parts.

    Parameters
    ----------
    seed : the seed of :class:`random.Random`; the same seed gives the same problem.
    """
    return parse_model(Problem, random_problem_data(seed), f"random problem {seed}")
