"""Where robots and information can possibly be: the safe pruning of the time-expanded graph.

Every set here is a superset of what any valid plan can achieve, so restricting
the integer program to it never cuts off a valid plan:

- a robot is at most t moves from its start at time t, and, with a final
  position, at most T - t moves from it;
- under information consistency a robot cannot move before ``m`` can reach its
  start (masters moving and relaying, ignoring whether relays are occupied);
- a label is only where its holder could have carried or relayed it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx

from planner.problem import MASTER, Problem

__all__ = ["Reach", "reach"]


def _closure(seed: set[str], comm: nx.DiGraph, allowed: set[str] | None = None) -> set[str]:
    """``seed`` plus what a relay chain over communication arcs reaches, through ``allowed`` locations only."""
    out = set(seed)
    stack = list(seed)
    while stack:
        u = stack.pop()
        for w in comm.successors(u):
            if w not in out and (allowed is None or w in allowed):
                out.add(w)
                stack.append(w)
    return out


def _spread(initial: set[str], T: int, mob: nx.DiGraph, comm: nx.DiGraph, occupied: list[set[str]]) -> list[set[str]]:
    """Locations a piece of information can be at after each step 0..T (a superset).

    It moves with robots along mobility arcs and, within a step, over
    communication arcs between locations that some robot can occupy then.
    """
    sets = [_closure(initial, comm, occupied[0])]
    for t in range(1, T + 1):
        prev = sets[-1]
        nxt = set(prev)
        for u in prev:
            nxt.update(w for w in mob.successors(u) if w in occupied[t])
        sets.append(_closure(nxt, comm, occupied[t]))
    return sets


def _distance_positions(problem: Problem, T: int, mob: nx.DiGraph) -> list[set[str]]:
    """Where any robot can be at each t, from move counts alone (no information consistency)."""
    occ: list[set[str]] = [set() for _ in range(T + 1)]
    for r in problem.robots:
        if r.static:
            for t in range(T + 1):
                occ[t].add(r.start)
            continue
        for v, d in nx.single_source_shortest_path_length(mob, r.start, cutoff=T).items():
            for t in range(d, T + 1):
                occ[t].add(v)
    return occ


@dataclass
class Reach:
    """Pruned candidate sets for one problem at a fixed horizon."""

    horizon: int
    positions: dict[str, list[set[str]]]
    """robot -> t -> locations it can be at."""
    m_arrival: dict[str, int | None]
    """robot -> earliest step it could hold ``m`` at its start (0 for masters; None: never within T)."""
    label_sites: dict[str, list[set[str]]]
    """label -> t -> locations that can hold it after step t (and are occupiable)."""
    occupiable: list[set[str]] = field(default_factory=list)

    def can_be(self, robot: str, v: str, t: int) -> bool:
        return v in self.positions[robot][t]


def _robot_positions(
    problem: Problem, T: int, m_sites: list[set[str]] | None, mob: nx.DiGraph, rev: nx.DiGraph
) -> tuple[dict[str, list[set[str]]], dict[str, int | None]]:
    """Each robot's candidate locations per t, and the earliest step it can hold m at its start."""
    positions: dict[str, list[set[str]]] = {}
    arrival: dict[str, int | None] = {}
    for r in problem.robots:
        if m_sites is not None and r.id not in problem.masters:
            tau = next((t for t in range(T + 1) if r.start in m_sites[t]), None)
        else:
            tau = 0
        arrival[r.id] = tau
        from_start = nx.single_source_shortest_path_length(mob, r.start, cutoff=T)
        final = problem.final_positions.get(r.id)
        to_final = nx.single_source_shortest_path_length(rev, final, cutoff=T) if final is not None else None
        per_t: list[set[str]] = []
        for t in range(T + 1):
            if r.static or tau is None or t <= tau:
                cand = {r.start}
            else:
                cand = {v for v, d in from_start.items() if d <= t - tau}
                if m_sites is not None:
                    # a robot that has moved holds m, so it stands where m can be
                    cand = {v for v in cand if v in m_sites[t] or v == r.start}
            if to_final is not None:
                cand = {v for v in cand if to_final.get(v, T + 1) <= T - t}
            per_t.append(cand)
        positions[r.id] = per_t
    return positions, arrival


def reach(problem: Problem, horizon: int | None = None) -> Reach:
    """Compute the pruned candidate sets of ``problem`` at ``horizon`` (default: its own)."""
    T = problem.horizon if horizon is None else horizon
    assert isinstance(T, int)
    net = problem.network
    mob, comm = net.mobility, net.communication
    rev = mob.reverse(copy=False)
    consistent = problem.consistent

    masters_at = {problem.by_id[r].start for r in problem.masters}
    occupiable = _distance_positions(problem, T, mob)
    m_sites: list[set[str]] | None = None
    # Where m can be depends on where robots can be and vice versa: shrink both to a fixpoint
    # (each round is still a superset of what any valid plan does).
    for _ in range(T + 2):
        if consistent:
            m_sites = _spread(masters_at, T, mob, comm, occupiable)
        positions, arrival = _robot_positions(problem, T, m_sites, mob, rev)
        tighter = [set().union(*(positions[r][t] for r in positions)) for t in range(T + 1)]
        if tighter == occupiable:
            break
        occupiable = tighter

    label_sites: dict[str, list[set[str]]] = {}
    for b in problem.labels:
        if b == MASTER:
            assert m_sites is not None
            sites = m_sites
        else:
            holder = problem.by_id[b]
            sites = _spread({holder.start}, T, mob, comm, occupiable)
            for t in range(T + 1):
                sites[t] |= positions[b][t]
        label_sites[b] = [sites[t] & occupiable[t] for t in range(T + 1)]
    if consistent:
        for b in problem.labels:
            if b != MASTER:
                label_sites[b] = [label_sites[b][t] & label_sites[MASTER][t] for t in range(T + 1)]
    return Reach(T, positions, arrival, label_sites, occupiable)
