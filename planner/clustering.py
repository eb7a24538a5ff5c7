"""Clustering for large caves: small local planning problems, patched into whole-network plans.

The MILP grows as robots x (mobility + communication arcs) x horizon, and the
post-exploration problem (data back to the base) is hard well before the
pre-exploration one.  For a large known map the cycle planner therefore splits
the map into a tree of clusters, solves one small problem per cluster with
the same MILP, and patches the local plans into one plan per phase for the
whole network.  Clustering may lose optimality, never validity: each patched
plan is checked against the whole-network problem, and the caller falls back
to the unclustered planner when a patch is invalid.

Layout
------
*Idle locations* (:func:`idle_locations`) are dropped first: nothing beyond
them needs a robot.  The remaining locations are closed under breadth-first
parents from the base station, so the breadth-first tree over two-way
mobility edges spans them; :func:`build_clustering` cuts that tree into
connected clusters of at most ``max_size`` locations.  Each cluster is a
subtree with one *entry* (its location nearest the base) whose tree parent,
the *attach* location, lies in the parent cluster; the base station's cluster
is the root.  A cluster is *idle* when neither it nor any descendant cluster
holds a frontier.

Pre-exploration (:func:`plan_pre`)
----------------------------------
1. The base station hands ``m`` at t = 0, over a relay chain through the
   robots' positions, to every mobile robot it can reach (a robot without
   ``m`` may not move).
2. Robots holding ``m`` are allotted to clusters greedily by the marginal
   frontier reward they would earn minus the moves it takes to get there
   (decreasing marginal reward makes the greedy exact for a team at one
   place): first one robot per cluster with a frontier while robots last,
   then the best remaining marginal gains while they are positive.  Spare
   robots in idle clusters are evacuated to the nearest location of an
   active cluster.
3. A robot transits along a shortest path to the nearest location of its
   cluster.  A robot without ``m`` that one of them passes within radio reach
   gets ``m`` then, and is allotted in the next round; a robot nobody passes
   is worth a detour (a *courier*) when the slot it could take gains more
   than the detour's extra moves.
4. When the last robot allotted to a cluster has arrived (step ``a``), the
   cluster's local problem starts: the cluster's network, those robots
   (masters: they hold ``m``), robots standing there without ``m``
   (non-masters, the local MILP may hand them ``m``), the base station in the
   root cluster, and the cluster's frontiers.  It is solved with the greedy
   trajectories as its starting solution (and fallback).
5. The whole plan: transits, waits, each local plan shifted by its ``a``,
   everyone waiting at the end until the longest cluster is done.

Post-exploration (:func:`plan_post`)
------------------------------------
In every cluster with explorers, a local problem brings their labels to a
*collector*, the explorer farthest from the entry, which must end at the
entry (moves restricted toward the entry, ``homeward``); in the root cluster
the base station is the sink.  Collectors and the *carriers* coming up from
child clusters meet at the entry, hand all they carry to one of them, and it
drives on along a shortest path to the parent's entry, or, from the root
cluster's attach location, until it can hand everything to the base station.
A forward pass over the cluster tree gives the shortest horizon; a backward
pass then times every meeting as late as possible, so carriers never wait
and each cluster's explorers start their post-exploration as late as they
can: every cluster's data reaches the base station by one common end.

Both phases keep robots waiting outside their cluster's active window, which
is what lets the executive interleave them (see :mod:`planner.cycle`).
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Callable, Literal

import networkx as nx

from cavex.errors import CavexError, FieldError, InvalidInput
from planner.check import CheckReport, check_plan, holdings
from planner.extract import build_plan
from planner.network import Network
from planner.phases import pre_problem, team_robots
from planner.plan import Communication, Cost, Plan, SolverInfo
from planner.problem import MASTER, Collision, Connectivity, Frontier, Problem, Robot

__all__ = [
    "SIZE_LIMIT",
    "LOCAL_LIMIT",
    "MIN_CLUSTER_SIZE",
    "Cluster",
    "Clustering",
    "PhasePatch",
    "idle_locations",
    "problem_size",
    "build_clustering",
    "choose_clustering",
    "assemble_plan",
    "plan_pre",
    "plan_post",
]

SIZE_LIMIT = 2500
"""Size estimate (robots x arcs x horizon) above which ``clusters="auto"`` splits the map.

Calibrated with ``bench/cycle.py`` on generated caves (about where the
unclustered cycle stops planning within a few seconds on two cores); the
reference toolbox clustered past about 4000 with its own formulation.
"""
LOCAL_LIMIT = 1500
"""Size estimate ``clusters="auto"`` keeps each cluster's local problem within (post-exploration is the hard one)."""
MIN_CLUSTER_SIZE = 3
"""Smallest cluster ``clusters="auto"`` aims at: smaller ones only add transits."""

Solve = Callable[..., Plan]
"""``solve(problem, home=None, start=None) -> Plan``: the MILP with the cycle's solver settings."""


# ------------------------------------------------------------------------- layout
def idle_locations(
    network: Network, base: str, frontiers: Iterable[str], robot_positions: Iterable[str] | Mapping[str, str]
) -> set[str]:
    """Locations no robot needs to visit: nothing to explore there or beyond.

    A location is idle when it is not a frontier, no robot stands on it, and
    every mobility neighbour farther from ``base`` (in moves) is idle; this is
    decided from the deepest locations up.  Locations that cannot be reached
    from ``base`` count as deepest.

    Parameters
    ----------
    network
        The known map.
    base
        The base station's location.
    frontiers
        Frontier locations.
    robot_positions
        Where robots stand: location ids, or a mapping robot -> location.

    Raises
    ------
    InvalidInput
        When ``base`` is not a location of ``network``.
    """
    if base not in network.mobility:
        raise InvalidInput("idle locations", [FieldError("base", f"unknown location {base!r}")])
    mob = network.mobility
    depth: dict[str, float] = dict(nx.single_source_shortest_path_length(mob, base))
    where = robot_positions.values() if isinstance(robot_positions, Mapping) else robot_positions
    busy = set(frontiers) | set(where)
    idle: set[str] = set()
    for v in sorted(network.ids, key=lambda v: -depth.get(v, math.inf)):
        if v in busy:
            continue
        dv = depth.get(v, math.inf)
        beyond = [w for w in (*mob.successors(v), *mob.predecessors(v)) if depth.get(w, math.inf) > dv]
        if all(w in idle for w in beyond):
            idle.add(v)
    return idle


def problem_size(robots: int, arcs: int, horizon: int) -> int:
    """The size estimate the planner splits by: robots x (mobility + communication arcs) x horizon."""
    return robots * arcs * max(1, horizon)


def _two_way(network: Network, keep: set[str]) -> nx.Graph:
    """Mobility edges usable in both directions, among ``keep``."""
    mob = network.mobility
    g = nx.Graph()
    g.add_nodes_from(v for v in network.ids if v in keep)
    g.add_edges_from((u, v) for u, v in mob.edges if u in keep and v in keep and mob.has_edge(v, u))
    return g


def _arcs(network: Network, keep: set[str]) -> int:
    """Directed mobility plus communication arcs with both ends in ``keep``."""
    mob, comm = network.mobility, network.communication
    return sum(1 for u in keep for g in (mob, comm) for w in g.successors(u) if w in keep)


@dataclass
class Cluster:
    """A connected region of the known map: a subtree of the breadth-first tree from the base."""

    index: int
    entry: str
    """Its location nearest the base station."""
    parent: int | None
    attach: str | None
    """The entry's tree parent, a location of the parent cluster (None for the root)."""
    locations: list[str]
    """Breadth-first order from the entry."""
    children: list[int] = field(default_factory=list)
    frontiers: list[str] = field(default_factory=list)
    active: bool = False
    """Whether it or a descendant cluster holds a frontier."""
    height: int = 0
    """Most tree steps from the entry to one of its locations."""


@dataclass
class Clustering:
    """The known map cut into a tree of clusters (index 0 holds the base station)."""

    base: str
    clusters: list[Cluster]
    of: dict[str, int]
    """Cluster of each non-idle location."""
    graph: nx.Graph
    """Two-way mobility among the non-idle locations (transits follow it)."""
    idle: set[str]
    owners: dict[str, int]
    """Cluster of every location: idle ones belong to the cluster of their nearest non-idle tree ancestor."""
    _nets: dict[int, Network] = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of clusters."""
        return len(self.clusters)

    def owner(self, location: str) -> int:
        """The cluster a location belongs to (idle and unreachable ones included)."""
        return self.owners.get(location, 0)

    def network(self, whole: Network, index: int) -> Network:
        """The cluster's own network: its locations and the edges among them."""
        if index not in self._nets:
            keep = set(self.clusters[index].locations)
            self._nets[index] = Network(
                locations=[loc for loc in whole.locations if loc.id in keep],
                mobility_edges=[e for e in whole.mobility_edges if e.u in keep and e.v in keep],
                communication_edges=[e for e in whole.communication_edges if e.u in keep and e.v in keep],
            )
        return self._nets[index]


@dataclass
class _Tree:
    """Breadth-first tree over the non-idle locations."""

    order: list[str]
    parent: dict[str, str | None]
    children: dict[str, list[str]]
    depth: dict[str, int]


def _bfs_tree(graph: nx.Graph, base: str) -> _Tree:
    order = [base]
    parent: dict[str, str | None] = {base: None}
    depth = {base: 0}
    children: dict[str, list[str]] = defaultdict(list)
    queue = deque([base])
    while queue:
        u = queue.popleft()
        for w in sorted(graph.neighbors(u), key=_natural):
            if w not in parent:
                parent[w] = u
                depth[w] = depth[u] + 1
                children[u].append(w)
                order.append(w)
                queue.append(w)
    return _Tree(order, parent, children, depth)


def _natural(v: str) -> tuple[int, Any]:
    """Sort key: numeric ids by value, others by name."""
    return (0, int(v)) if v.isdigit() else (1, v)


def _cut(tree: _Tree, max_size: int) -> set[str]:
    """Cluster entries: from the leaves up, the biggest pending subtrees are cut off once a node's would exceed ``max_size``."""
    pending: dict[str, int] = {}
    entries = {tree.order[0]}
    for v in reversed(tree.order):
        kids = sorted(tree.children.get(v, []), key=lambda c: (-pending[c], _natural(c)))
        size = 1 + sum(pending[c] for c in kids)
        for c in kids:
            if size <= max_size:
                break
            entries.add(c)
            size -= pending[c]
        pending[v] = size
    return entries


def _layout(ground: _Ground, max_size: int) -> Clustering:
    """The clusters of one cut of the breadth-first tree."""
    tree = ground.tree
    entries = _cut(tree, max(1, max_size))
    of: dict[str, int] = {}
    clusters: list[Cluster] = []
    for v in tree.order:
        if v in entries:
            p = tree.parent[v]
            parent = None if p is None else of[p]
            c = Cluster(index=len(clusters), entry=v, parent=parent, attach=p, locations=[])
            clusters.append(c)
            if parent is not None:
                clusters[parent].children.append(c.index)
        else:
            c = clusters[of[tree.parent[v]]]  # type: ignore[index]
        of[v] = c.index
        c.locations.append(v)
        c.height = max(c.height, tree.depth[v] - tree.depth[c.entry])
    fset = set(ground.frontiers)
    for c in clusters:
        c.frontiers = [v for v in c.locations if v in fset]
    for c in reversed(clusters):  # children have larger indices than their parents
        c.active = bool(c.frontiers) or any(clusters[k].active for k in c.children)
    owners: dict[str, int] = {}
    for v in ground.full.order:
        p = ground.full.parent[v]
        owners[v] = of[v] if v in of else (owners[p] if p is not None else 0)
    return Clustering(base=ground.base, clusters=clusters, of=of, graph=ground.graph, idle=ground.idle, owners=owners)


def _allot_slots(
    movers: list[str],
    dist: Mapping[str, Mapping[str, int]],
    frontiers: Mapping[str, tuple[float, float]],
    cluster_of: Mapping[str, int] | None = None,
    taken: dict[str, int] | None = None,
) -> dict[str, str]:
    """Greedy robot -> frontier slots by marginal reward minus moves.

    The k-th robot at frontier f earns ``reward * decay**(k-1)``; a robot at
    distance d from f gains that minus d.  With ``cluster_of``, every cluster
    with a frontier but no robot yet first gets one (best gains first) while
    robots last.  Only positive gains are taken.  ``taken`` (frontier ->
    robots already sent there) is updated in place, so later rounds continue
    where earlier ones stopped.
    """
    count: dict[str, int] = taken if taken is not None else defaultdict(int)
    free = sorted(movers, key=_natural)
    out: dict[str, str] = {}

    def best(fs: Iterable[str]) -> tuple[float, str, str] | None:
        top: tuple[float, str, str] | None = None
        for f in sorted(fs, key=_natural):
            reward, decay = frontiers[f]
            gain_f = reward * decay ** count.get(f, 0)
            for r in free:
                d = dist[r].get(f)
                if d is None:
                    continue
                gain = gain_f - d
                if top is None or gain > top[0] + 1e-12:
                    top = (gain, r, f)
        return top

    def take(r: str, f: str) -> None:
        out[r] = f
        count[f] = count.get(f, 0) + 1
        free.remove(r)

    if cluster_of is not None:
        served = {cluster_of[f] for f, n in count.items() if n > 0}
        needy: dict[int, list[str]] = defaultdict(list)
        for f in frontiers:
            if cluster_of[f] not in served:
                needy[cluster_of[f]].append(f)
        while free and needy:
            top = best(f for fs in needy.values() for f in fs)
            if top is None or top[0] <= 0:
                break
            take(top[1], top[2])
            needy.pop(cluster_of[top[2]])
    while free:
        top = best(frontiers)
        if top is None or top[0] <= 0:
            break
        take(top[1], top[2])
    return out


@dataclass
class _Ground:
    """What every cut of one map shares: idle locations, two-way graph, breadth-first tree, owners."""

    network: Network
    base: str
    frontiers: list[str]
    idle: set[str]
    graph: nx.Graph
    tree: _Tree
    full: _Tree


def _ground(network: Network, base: str, frontiers: Iterable[str], positions: Iterable[str]) -> _Ground | None:
    frontiers = list(frontiers)
    idle = idle_locations(network, base, frontiers, list(positions)) - {base}
    keep = set(network.ids) - idle
    graph = _two_way(network, keep)
    tree = _bfs_tree(graph, base)
    if len(tree.order) != len(keep):
        return None
    full = _bfs_tree(_two_way(network, set(network.ids)), base)
    return _Ground(network, base, frontiers, idle, graph, tree, full)


def build_clustering(
    network: Network,
    base: str,
    frontiers: Iterable[str],
    robot_positions: Iterable[str] | Mapping[str, str],
    max_size: int | None = None,
    count: int | None = None,
) -> Clustering | None:
    """Cut the known map into clusters of at most ``max_size`` locations, or about ``count`` clusters.

    Returns None when the non-idle part of the map is not connected to
    ``base`` by two-way mobility edges (transits could not be planned).

    Raises
    ------
    InvalidInput
        When neither or both of ``max_size`` and ``count`` are given, or one is < 1.
    """
    if (max_size is None) == (count is None) or (max_size or count or 0) < 1:
        raise InvalidInput("clustering", [FieldError("max_size/count", "give exactly one of them, at least 1")])
    positions = robot_positions.values() if isinstance(robot_positions, Mapping) else robot_positions
    ground = _ground(network, base, frontiers, positions)
    if ground is None:
        return None
    if max_size is None:
        assert count is not None
        max_size = _size_for_count(ground.tree, count)
    return _layout(ground, max_size)


def _size_for_count(tree: _Tree, count: int) -> int:
    """The cluster size bound whose cut gives the number of clusters closest to ``count`` (larger bound on ties)."""
    n = len(tree.order)
    lo, hi = 1, n
    while lo < hi:  # smallest bound with at most `count` clusters (counts fall as the bound grows)
        mid = (lo + hi) // 2
        if len(_cut(tree, mid)) <= count:
            hi = mid
        else:
            lo = mid + 1
    options = [b for b in (lo - 1, lo) if b >= 1]
    return min(options, key=lambda b: (abs(len(_cut(tree, b)) - count), -b))


def choose_clustering(state: Any, clusters: Literal["auto", "off"] | int) -> Clustering | None:
    """The clustering ``plan_cycle`` uses for ``state``, or None for one whole-network problem.

    ``"off"`` and 1 never split; a number N asks for about N clusters;
    ``"auto"`` splits only when the whole problem's size estimate
    (:func:`problem_size`) exceeds :data:`SIZE_LIMIT`, into the largest
    clusters whose estimated local problems stay within :data:`LOCAL_LIMIT`,
    and never with a collision set (patched transits ignore collisions).

    Raises
    ------
    InvalidInput
        For a ``clusters`` value other than ``"auto"``, ``"off"`` or a whole number >= 1.
    """
    if clusters not in ("auto", "off") and not (isinstance(clusters, int) and not isinstance(clusters, bool) and clusters >= 1):
        raise InvalidInput("clusters", [FieldError("clusters", f"expected 'auto', 'off' or a whole number >= 1, got {clusters!r}")])
    if clusters == "off" or clusters == 1 or not state.frontiers:
        return None
    base = state.base.at
    frontiers = [f.location for f in state.frontiers]
    positions = [r.at for r in state.robots]
    if clusters != "auto":
        return build_clustering(state.network, base, frontiers, positions, count=int(clusters))
    if state.collision is not None:
        return None
    ground = _ground(state.network, base, frontiers, positions)
    if ground is None:
        return None
    movers = [r.id for r in state.robots if not r.static and r.id != state.base_robot and r.explorer is not False]
    depth = ground.tree.depth
    horizon = max(depth[f] for f in frontiers)
    if problem_size(len(movers), _arcs(state.network, set(ground.tree.order)), horizon) <= SIZE_LIMIT:
        return None
    # expected robots per frontier: the slot greedy for a team at the base
    reward = {f.location: (f.reward, f.decay) for f in state.frontiers}
    slots = _allot_slots(movers, {r: depth for r in movers}, reward)
    per_frontier: dict[str, int] = defaultdict(int)
    for f in slots.values():
        per_frontier[f] += 1
    best: Clustering | None = None
    for size in range(len(ground.tree.order) - 1, MIN_CLUSTER_SIZE - 1, -1):
        layout = _layout(ground, size)
        if layout.count < 2:
            continue
        best = layout
        if _largest_local(layout, state.network, per_frontier) <= LOCAL_LIMIT:
            break
    return best


def _largest_local(layout: Clustering, network: Network, per_frontier: Mapping[str, int]) -> int:
    """The largest local problem size estimate of a clustering (expected team per cluster, its height as horizon)."""
    worst = 0
    for c in layout.clusters:
        if not c.frontiers:
            continue
        robots = max(1, sum(per_frontier.get(f, 0) for f in c.frontiers))
        worst = max(worst, problem_size(robots, _arcs(network, set(c.locations)), c.height + 1))
    return worst


# ------------------------------------------------------------------------- patching
class PatchError(CavexError):
    """A patched plan broke a rule of the whole-network problem (the caller falls back)."""


@dataclass
class PhasePatch:
    """A patched whole-network plan and when each cluster's robots are active in it."""

    problem: Problem
    plan: Plan
    marks: dict[int, int]
    """Pre: step at which each cluster's robots are done.  Post: step at which each cluster's robots join."""
    notes: list[str] = field(default_factory=list)


def assemble_plan(
    problem: Problem, trajectories: dict[str, list[str]], communications: list[Communication], solver: SolverInfo | None = None
) -> tuple[Plan, CheckReport]:
    """A plan of ``problem`` from trajectories and messages, its numbers recomputed.

    Returns the plan and the checker's report on it (valid or not).
    """
    plan = build_plan(problem, trajectories, sorted(communications, key=lambda c: c.t), solver)
    return plan, check_plan(problem, plan)


def _verified(problem: Problem, trajectories: dict[str, list[str]], comms: list[Communication], solver: SolverInfo) -> Plan:
    plan, report = assemble_plan(problem, trajectories, comms, solver)
    if not report.valid:
        raise PatchError(f"patched plan for {problem.name!r} is invalid: " + "; ".join(str(v) for v in report.violations[:5]))
    return plan


def _m_chain(robots: list[Robot], pos: Mapping[str, str], comm: nx.DiGraph, holders: Iterable[str]) -> dict[str, str | None]:
    """Robots that can get ``m`` at t = 0 over a relay chain from ``holders``, each with the robot that hands it over."""
    at: dict[str, list[str]] = defaultdict(list)
    for r in robots:
        at[pos[r.id]].append(r.id)
    parent: dict[str, str | None] = {h: None for h in holders}
    queue = deque(sorted(parent, key=_natural))
    while queue:
        p = queue.popleft()
        u = pos[p]
        for w in [u, *sorted(comm.successors(u), key=_natural)]:
            for q in sorted(at.get(w, ()), key=_natural):
                if q not in parent:
                    parent[q] = p
                    queue.append(q)
    return parent


def _chain_messages(chain: Mapping[str, str | None], needers: Iterable[str]) -> list[Communication]:
    """The t = 0 messages that bring ``m`` to every robot in ``needers`` along ``chain``."""
    sent: set[tuple[str, str]] = set()
    out: list[Communication] = []
    for q in sorted(needers, key=_natural):
        while chain.get(q) is not None:
            p = chain[q]
            assert p is not None
            if (p, q) in sent:
                break
            sent.add((p, q))
            out.append(Communication(t=0, sender=p, receiver=q, info=MASTER))
            q = p
    return out


def _path(graph: nx.DiGraph, source: str, target: str) -> list[str]:
    return nx.shortest_path(graph, source, target)


def _hops(graph: nx.DiGraph, source: str, target: str) -> int:
    """Fewest moves from ``source`` to ``target`` (a large number when there is no way)."""
    try:
        return nx.shortest_path_length(graph, source, target)
    except nx.NetworkXNoPath:
        return 10**6


def _pad(path: list[str], T: int) -> list[str]:
    """``path`` cut or extended (by waiting) to exactly T + 1 positions."""
    out = path[: T + 1]
    return out + [out[-1]] * (T + 1 - len(out))


def _restrict_collision(collision: Collision | None, robots: set[str], locations: set[str]) -> Collision | None:
    if collision is None:
        return None
    rs = [r for r in collision.robots if r in robots]
    ls = [v for v in collision.locations if v in locations]
    return Collision(robots=rs, locations=ls) if rs and ls else None


def _local_plan(problem: Problem, solve: Solve, start: Plan, home: str | None = None, use_start: bool = True) -> Plan:
    """The MILP's plan of a local problem, or ``start`` when the solver fails or does worse."""
    try:
        plan = solve(problem, home=home, start=start if use_start else None)
    except CavexError:
        return start
    return start if start.objective > plan.objective + 1e-9 else plan


def _status(statuses: list[str]) -> str:
    for s in ("heuristic", "time_limit", "gap_limit", "feasible"):
        if s in statuses:
            return s
    return "optimal"


# ---------------------------------------------------------------------- pre-exploration
def _wake(
    mobile: list[str], track: Mapping[str, list[str]], comm: nx.DiGraph, got_m: Mapping[str, int]
) -> dict[str, tuple[int, str]]:
    """Robots without ``m`` that a robot holding it passes by: robot -> (step, who hands it over).

    A holder is on its committed track from the step it holds ``m`` on
    (waiting at its end); it reaches a robot at the same location or across a
    communication arc.  A robot woken at step t wakes others from t on; the
    earliest hand-over wins.
    """
    lacking = [r for r in mobile if r not in got_m]
    if not lacking:
        return {}
    woken: dict[str, tuple[int, str]] = {}
    holders = dict(got_m)

    def places(h: str, since: int) -> Iterable[tuple[int, str]]:
        path = track[h]
        for t in range(min(since, len(path) - 1), len(path)):
            yield max(t, since), path[t]

    changed = True
    while changed:
        changed = False
        for s in lacking:
            target = track[s][0]
            best = woken.get(s)
            for h, since in sorted(holders.items(), key=lambda kv: _natural(kv[0])):
                if h == s:
                    continue
                for t, v in places(h, since):
                    if best is not None and t >= best[0]:
                        break
                    if v == target or comm.has_edge(v, target):
                        best = (t, h)
                        break
            if best is not None and woken.get(s) != best:
                woken[s] = best
                holders[s] = best[0]
                changed = True
    return woken


def _couriers(
    goal: Mapping[str, str | None],
    lacking: list[str],
    here: Mapping[str, str],
    track: Mapping[str, list[str]],
    paths_from: Callable[[str], dict[str, list[str]]],
    reward: Mapping[str, tuple[float, float]],
    taken: Mapping[str, int],
) -> dict[str, str]:
    """Detours that bring ``m`` to robots nobody passes by: courier -> location to visit on its way.

    ``goal`` holds this round's robots with ``m`` and where each is headed
    (None: nowhere, a spare robot).  A robot without ``m`` is worth a detour
    when the best frontier slot it could take gains more than the detour's
    extra moves; cheapest detours first, one per courier.
    """
    def hops(a: str, b: str) -> float:
        p = paths_from(a).get(b)
        return math.inf if p is None else len(p) - 1

    pairs = []
    for s in lacking:
        at = track[s][0]
        gain = max((r * d ** taken.get(f, 0) - hops(at, f) for f, (r, d) in reward.items()), default=-math.inf)
        for c, g in goal.items():
            extra = hops(here[c], at) + (hops(at, g) - hops(here[c], g) if g is not None else 0)
            if gain - extra > 0:
                pairs.append((extra, _natural(s), _natural(c), s, c))
    out: dict[str, str] = {}
    served: set[str] = set()
    for _extra, _ks, _kc, s, c in sorted(pairs):
        if s not in served and c not in out:
            out[c] = track[s][0]
            served.add(s)
    return out


def plan_pre(state: Any, layout: Clustering, solve: Solve) -> PhasePatch:
    """The clustered pre-exploration plan of one cycle, checked against the whole-network problem.

    Robots without ``m`` at the start are reached by the robots passing by,
    by detours of couriers, or by the local problem of the cluster they stand
    in; when some robot starts without ``m``, the plan is made both with and
    without detours into clusters that have a local problem, and the better
    one is kept.

    Parameters
    ----------
    state
        The cycle's :class:`~planner.cycle.MissionState`.
    layout
        Its clustering.
    solve
        ``solve(problem, home=None, start=None) -> Plan``, the MILP with the cycle's settings.

    Raises
    ------
    PatchError
        When the patched plan is invalid.
    """

    robots = team_robots(state)
    chain = _m_chain(robots, {r.id: r.start for r in robots}, state.network.communication, [state.base_robot])
    first = _plan_pre(state, layout, solve, detour_staffed=False)
    if all(r.id in chain for r in robots if not r.static):
        return first
    try:
        second = _plan_pre(state, layout, solve, detour_staffed=True)
    except PatchError:
        return first
    return second if second.plan.objective > first.plan.objective + 1e-9 else first


def _plan_pre(state: Any, layout: Clustering, solve: Solve, detour_staffed: bool) -> PhasePatch:
    """:func:`plan_pre` with one choice: may couriers detour to robots in clusters that get a local problem?"""

    robots = team_robots(state)
    by_id = {r.id: r for r in robots}
    pos = {r.id: r.start for r in robots}
    base = state.base_robot
    net = state.network
    comm = net.communication
    chain = _m_chain(robots, pos, comm, [base])
    reward = {f.location: (f.reward, f.decay) for f in state.frontiers}
    mobile = [r.id for r in robots if not r.static]
    active_locs = [v for c in layout.clusters if c.active for v in c.locations]
    notes: list[str] = []
    cache: dict[str, dict[str, list[str]]] = {}

    def paths_from(v: str) -> dict[str, list[str]]:
        if v not in cache:
            cache[v] = nx.single_source_shortest_path(layout.graph, v)
        return cache[v]

    # Rounds.  Robots holding m are allotted (or evacuated, or sent as couriers)
    # from where they are; robots without m that one of them passes by get m
    # then, and are allotted in the next round.  ``track`` is a robot's committed
    # trajectory from t = 0; it holds m from step ``got_m`` on.
    got_m: dict[str, int] = {r: 0 for r in mobile if r in chain}
    handed: list[Communication] = _chain_messages(chain, list(got_m))
    track: dict[str, list[str]] = {r: [pos[r]] for r in mobile}
    taken: dict[str, int] = defaultdict(int)
    slots: dict[str, str] = {}
    arrive: dict[str, int] = {}
    cluster_of_robot: dict[str, int] = {}
    evacuees: list[str] = []
    fresh = sorted(got_m, key=_natural)
    for _round in range(len(mobile) + 1):
        if not fresh:
            break
        here = {r: track[r][-1] for r in fresh}
        dist = {r: {v: len(p) - 1 for v, p in paths_from(here[r]).items()} for r in fresh}
        new_slots = _allot_slots([r for r in fresh if by_id[r].explores], dist, reward, layout.of, taken)
        goal: dict[str, str | None] = {r: None for r in fresh}
        for r, f in new_slots.items():
            c = layout.of[f]
            goal[r] = min(layout.clusters[c].locations, key=lambda v: (dist[r].get(v, math.inf), _natural(v)))
            cluster_of_robot[r] = c
        slots.update(new_slots)
        planned = {r: track[r] + (paths_from(here[r])[g][1:] if (g := goal.get(r)) else []) for r in mobile}
        passed = _wake(mobile, planned, comm, got_m)
        staffed = set() if detour_staffed else set(cluster_of_robot.values())  # local problems hand m there
        lacking = [
            s for s in mobile
            if s not in got_m and s not in passed and by_id[s].explores and layout.owner(pos[s]) not in staffed
        ]
        couriers = _couriers(goal, lacking, here, track, paths_from, reward, taken)
        for r in fresh:
            g, via = goal[r], couriers.get(r)
            if via is not None:  # a detour to hand m to a robot nobody passes
                track[r] += paths_from(here[r])[via][1:]
                if g is not None:
                    track[r] += paths_from(via)[g][1:]
            elif g is not None:
                track[r] += paths_from(here[r])[g][1:]
            if g is not None:
                arrive[r] = len(track[r]) - 1
        for r in fresh:
            if goal[r] is not None or r in couriers or layout.clusters[layout.owner(here[r])].active:
                continue  # allotted, a courier, or a spare robot that waits where it is
            reachable = [v for v in active_locs if v in dist[r]]
            if reachable:  # evacuate an idle cluster toward the nearest active location
                target = min(reachable, key=lambda v: (dist[r][v], _natural(v)))
                track[r] += paths_from(here[r])[target][1:]
                evacuees.append(r)
        fresh = []
        for s, (t, h) in sorted(_wake(mobile, track, comm, got_m).items()):
            got_m[s] = t
            track[s] = [pos[s]] * (t + 1)
            handed.append(Communication(t=t, sender=h, receiver=s, info=MASTER))
            fresh.append(s)
        fresh += sorted((c for c in couriers if goal[c] is None), key=_natural)  # spare couriers: allotted again from there
    route = {r: track[r] for r in arrive}
    stranded = [r for r in mobile if r not in got_m]

    # local problems
    locals_: dict[int, tuple[int, Plan]] = {}
    statuses: list[str] = []
    for c in layout.clusters:
        members = sorted((r for r, k in cluster_of_robot.items() if k == c.index), key=_natural)
        if not members:
            continue
        here = set(c.locations)
        residents = [r for r in stranded if pos[r] in here and by_id[r].explores]
        a = max(arrive[r] for r in members)
        local_net = layout.network(net, c.index)
        team = ([by_id[base]] if c.index == 0 else []) + [
            Robot(id=r, start=route[r][-1], static=False, explorer=by_id[r].explorer) for r in members
        ] + [by_id[r] for r in residents]
        mob = local_net.mobility
        legs = {r: _path(mob, route[r][-1], slots[r]) for r in members}
        h = max(len(p) - 1 for p in legs.values())
        for r in residents:  # time for a member to hand it m and for it to reach a frontier
            to_r = min(_hops(mob, route[m][-1], pos[r]) for m in members)
            h = max(h, to_r + min(_hops(mob, pos[r], f) for f in c.frontiers))
        h = min(state.max_horizon, h)
        problem = Problem(
            format="cavex-problem/1",
            name=f"{state.name}-c{state.cycle}-pre-k{c.index}",
            network=local_net,
            robots=team,
            masters=([base] if c.index == 0 else []) + members,
            frontiers=[Frontier(location=f, reward=reward[f][0], decay=reward[f][1]) for f in c.frontiers],
            collision=_restrict_collision(state.collision, {r.id for r in team}, here),
            horizon=h,
        )
        greedy = {r.id: _pad(legs.get(r.id, [r.start]), h) for r in team}
        start, _ = assemble_plan(problem, greedy, [], SolverInfo(name="greedy", status="heuristic", seconds=0.0))
        plan = _local_plan(problem, solve, start)
        statuses.append(plan.solver.status if plan.solver else "heuristic")
        locals_[c.index] = (a, plan)

    T = max([a + p.horizon for a, p in locals_.values()] + [len(p) - 1 for p in track.values()] + [0])
    traj = {r.id: _pad(track.get(r.id, [pos[r.id]]), T) for r in robots}
    comms = list(handed)
    for k, (a, plan) in locals_.items():
        for rid, path in plan.trajectories.items():
            if by_id[rid].static:
                continue
            traj[rid] = _pad(traj[rid][:a] + path, T)
        comms += [c.model_copy(update={"t": c.t + a}) for c in plan.communications]
    info = SolverInfo(name="clusters", status=_status(statuses), seconds=0.0)
    whole = pre_problem(state, T)
    plan = _verified(whole, traj, comms, info)
    held = holdings(whole, plan)[T]
    idle = sorted((r for r in stranded if MASTER not in held[r]), key=_natural)
    if idle:
        notes.append(f"no robot holding m reaches {', '.join(idle)} this cycle (they wait)")
    marks: dict[int, int] = defaultdict(int)
    for rid, t in _last_activity(plan).items():
        k = layout.owner(plan.trajectories[rid][T])
        marks[k] = max(marks[k], t)
    return PhasePatch(problem=whole, plan=plan, marks=dict(marks), notes=notes)


def _last_activity(plan: Plan) -> dict[str, int]:
    """Per robot, the last step at which it moves (the step it arrives) or takes part in a message."""
    last = {r: 0 for r in plan.trajectories}
    for r, path in plan.trajectories.items():
        for t in range(plan.horizon, 0, -1):
            if path[t] != path[t - 1]:
                last[r] = t
                break
    for c in plan.communications:
        for r in (c.sender, c.receiver):
            last[r] = max(last[r], c.t)
    return last


# --------------------------------------------------------------------- post-exploration
def _own_collection(
    name: str, net: Network, begin: dict[str, str], home: str, sink: str, team: list[Robot], solve: Solve, root: bool
) -> Plan:
    """One cluster's explorers bring their labels to ``sink`` (the collector at the entry, or the base station)."""
    toward = dict(nx.single_source_shortest_path_length(net.mobility.reverse(copy=False), home))
    h = max(toward[v] for v in begin.values())
    legs = {r: _pad(_path(net.mobility, v, home), h) for r, v in begin.items()}
    srcs = [r for r in sorted(begin, key=_natural) if r != sink]
    if not srcs:  # a lone collector drives to the entry
        return Plan(
            format="cavex-plan/1", horizon=h, trajectories=legs,
            cost=Cost(mobility=0.0, communication=0.0, total=0.0), reward=0.0, objective=0.0,
            solver=SolverInfo(name="drive-home", status="optimal", seconds=0.0),
        )
    problem = Problem(
        format="cavex-problem/1",
        name=name,
        network=net,
        robots=team,
        masters=[r.id for r in team],
        connectivity=[Connectivity(src=srcs, snk=[sink])],
        final_positions={} if root else {sink: home},
        horizon=h,
    )
    traj = {r.id: legs.get(r.id, [r.start] * (h + 1)) for r in team}
    handover = [Communication(t=h, sender=r, receiver=sink, info=r) for r in srcs]
    fallback, report = assemble_plan(problem, traj, handover, SolverInfo(name="drive-home", status="heuristic", seconds=0.0))
    if not report.valid:  # pragma: no cover - everyone meets at home
        raise PatchError(f"internal: drive-home plan of {name!r} is invalid: {report.violations[0]}")
    # the root keeps the cycle planner's data-mule start (it stops mules once their cargo is home)
    return _local_plan(problem, solve, fallback, home=home, use_start=not root)


def plan_post(state: Any, layout: Clustering, post: Problem, sources: list[str], solve: Solve) -> PhasePatch:
    """The clustered post-exploration plan: every source's label to the base station.

    Each cluster's own explorers hand their labels to a collector at the
    cluster's entry (a local MILP; in the root cluster to the base station).
    Collectors and the carriers coming up from child clusters meet at the
    entry, hand everything to one of them, and that carrier drives on along a
    shortest path to the parent's entry, and from the root cluster's attach
    location to where it can hand the labels to the base station.  A forward
    pass gives the shortest horizon; a backward pass then times every merge
    as late as possible, so carriers never wait and each cluster's explorers
    start as late as they can.

    Parameters
    ----------
    state
        The cycle's mission state.
    layout
        Its clustering.
    post
        The whole-network post-exploration problem (its horizon is replaced by the patch's).
    sources
        The explorers whose labels must reach the base station.
    solve
        ``solve(problem, home=None, start=None) -> Plan``.

    Raises
    ------
    PatchError
        When the patched plan is invalid.
    """
    base = state.base_robot
    base_loc = state.base.at
    by_id = post.by_id
    start = {r.id: r.start for r in post.robots}
    comm = state.network.communication
    clusters = layout.clusters
    own: dict[int, list[str]] = defaultdict(list)
    for r in sorted(sources, key=_natural):
        own[layout.owner(start[r])].append(r)
    data = [False] * len(clusters)
    for c in reversed(clusters):
        data[c.index] = bool(own[c.index]) or any(data[k] for k in c.children)

    # own collections (time-relative local plans)
    collector: dict[int, str] = {}
    collected: dict[int, Plan] = {}
    for c in clusters:
        if not own[c.index]:
            continue
        net = layout.network(state.network, c.index)
        root = c.index == 0
        home = base_loc if root else c.entry
        begin = {r: start[r] for r in own[c.index]}
        toward = dict(nx.single_source_shortest_path_length(net.mobility.reverse(copy=False), home))
        sink = base if root else min(begin, key=lambda r: (-toward[begin[r]], _natural(r)))
        team = ([by_id[base]] if root else []) + [
            Robot(id=r, start=v, static=False, explorer=by_id[r].explorer) for r, v in sorted(begin.items())
        ]
        collected[c.index] = _own_collection(f"{post.name}-k{c.index}", net, begin, home, sink, team, solve, root)
        if not root:
            collector[c.index] = sink

    # transit legs: attach -> parent's entry, or, into the root, to where the base station is in reach
    def leg(k: int) -> list[str]:
        c = clusters[k]
        p = clusters[c.parent]  # type: ignore[index]
        net = layout.network(state.network, p.index)
        if p.index != 0:
            return _path(net.mobility, c.attach, p.entry)  # type: ignore[arg-type]
        path = _path(net.mobility, c.attach, base_loc)  # type: ignore[arg-type]
        cut = next(i for i, v in enumerate(path) if v == base_loc or comm.has_edge(v, base_loc))
        return path[: cut + 1]

    legs = {k: leg(k) for k in range(1, len(clusters)) if data[k]}
    # forward: earliest merge time at each entry (children before parents)
    earliest: dict[int, int] = {}
    for c in reversed(clusters):
        if c.index == 0 or not data[c.index]:
            continue
        times = [collected[c.index].horizon] if c.index in collected else []
        times += [earliest[k] + len(legs[k]) for k in c.children if data[k]]  # one step out, then the leg
        earliest[c.index] = max(times)
    root_times = [collected[0].horizon] if 0 in collected else []
    root_times += [earliest[k] + len(legs[k]) for k in clusters[0].children if data[k]]
    T = max(root_times)
    # backward: latest merge times
    merge: dict[int, int] = {}
    for c in clusters:
        if c.index == 0 or not data[c.index]:
            continue
        arrive = T if c.parent == 0 else merge[c.parent]  # type: ignore[index]
        merge[c.index] = arrive - len(legs[c.index])
    begin_at = {k: (T if k == 0 else merge[k]) - plan.horizon for k, plan in collected.items()}

    segments: dict[str, list[tuple[int, list[str]]]] = defaultdict(list)
    comms: list[Communication] = []
    for k, plan in collected.items():
        a = begin_at[k]
        for rid, path in plan.trajectories.items():
            if not by_id[rid].static:
                segments[rid].append((a, path))
        comms += [m.model_copy(update={"t": m.t + a}) for m in plan.communications]
    carrier: dict[int, str] = {}
    carried: dict[str, set[str]] = {}
    for c in reversed(clusters):
        if c.index == 0 or not data[c.index]:
            continue
        t = merge[c.index]
        arrivals: dict[str, set[str]] = {}
        if c.index in collector:
            arrivals[collector[c.index]] = set(own[c.index])
        for k in c.children:
            if data[k]:
                arrivals[carrier[k]] = carried[carrier[k]]
        chosen = min(arrivals, key=_natural)
        for x in sorted(arrivals, key=_natural):
            if x != chosen:
                comms += [Communication(t=t, sender=x, receiver=chosen, info=b) for b in sorted(arrivals[x], key=_natural)]
        carrier[c.index] = chosen
        carried[chosen] = set().union(*arrivals.values())
        segments[chosen].append((t, [c.entry, *legs[c.index]]))
        if c.parent == 0:
            done = t + len(legs[c.index])
            comms += [Communication(t=done, sender=chosen, receiver=base, info=b) for b in sorted(carried[chosen], key=_natural)]
    traj: dict[str, list[str]] = {}
    for r in post.robots:
        path = [start[r.id]] * (T + 1)
        for a, seg in sorted(segments.get(r.id, [])):
            path[a : a + len(seg)] = seg
            path[a + len(seg) :] = [seg[-1]] * (T + 1 - a - len(seg))
        traj[r.id] = path
    statuses = [p.solver.status if p.solver else "heuristic" for p in collected.values()]
    info = SolverInfo(name="clusters", status=_status(statuses), seconds=0.0)
    whole = post.with_horizon(T)
    plan = _verified(whole, traj, comms, info)
    marks = {c.index: begin_at.get(c.index, T) for c in clusters}
    return PhasePatch(problem=whole, plan=plan, marks=marks)
