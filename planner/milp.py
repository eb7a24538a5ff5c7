"""The information-consistent planning MILP (pulp, solved by HiGHS or CBC).

Formulation
-----------
Robots are modelled one by one: binary moves ``x[r, u, w, t]`` on the
mobility arcs (and waits) of a time-expanded graph pruned by
:mod:`planner.reach`; positions are sums of moves.  Information is modelled
per location (as the reference toolbox does, but with our own variables):
``G[b, v, t] = 1`` when label ``b`` is at location ``v`` after the
communications of step ``t``, shared by every robot there.  With
``same_location_comm_cost == 0`` this is exact for the robot-level semantics
of the spec, because robots at one location can hand each other anything for
free, and a robot lacking ``m`` can first be handed ``m``.

- ``b`` is at ``v`` only if a robot that always holds it stands there (its
  source robot, or a master for ``m``), a robot carried it along the arc it
  took (``q``), or it crossed a communication arc in this step (``y``, binary,
  charged the arc's cost once: cost is per message).
- Relay chains within one step are acyclic: a single-commodity flow per label
  and step must reach every location that got ``b`` over the air from a
  location that had it before the step.
- Information consistency: ``b != m`` is shared at ``v`` only where ``m`` is
  (a robot lacking ``m`` may not send), and a robot leaves ``v`` only if ``m``
  is at ``v``.  A non-master connectivity sink may also receive a label over a
  communication arc while it still lacks ``m`` (``d``), the one case where
  robot-level holdings differ from the location's.  When every robot is a
  master, ``m`` is not modelled at all.
- Chain of custody: per sink and label, one unit of flow from the source to
  the sink along carries and relays.  The copy's path is chosen so that each
  robot takes custody once; so it arrives at a location at most once per
  robot stay there (entries), and riding with the source and with a carrier
  on the same move share that move's capacity.  These keep the LP relaxation
  from moving a label by fractions of robots that meet in instalments.
- Frontier reward with decreasing marginal reward: ``w[f, k]`` = "the k-th
  explorer at f counts", only where ``m`` is when masters are given.
- Collision rule 7 with "never left its start" indicators.
- Symmetry: interchangeable robots are ordered by their final location.

The node-level solution is turned into robot-level, leader-to-leader messages
by :mod:`planner.extract`, and the result is verified by the independent
checker before it is returned.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pulp

from cavex.errors import CavexError, InfeasibleProblem, SolverError
from planner.plan import Plan, SolverInfo
from planner.problem import MASTER, Problem
from planner.reach import Reach, needs_master, reach

__all__ = ["NodeSolution", "PlanningModel", "build_model", "solve", "SOLVERS"]

SOLVERS = ("highs", "cbc")
_ABS_GAP = 1e-7
_IPM_FROM = 10_000
"""Frontier-only models with at least this many variables solve their LPs with HiGHS's interior point method."""
_HIGHS_BANNER_SILENCED = False


def _silence_highs_banner() -> None:
    """HiGHS prints a copyright banner on stdout at its first use; keep stdout clean for JSON."""
    global _HIGHS_BANNER_SILENCED
    if _HIGHS_BANNER_SILENCED:
        return
    import highspy

    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    _HIGHS_BANNER_SILENCED = True


def _cbc(**options: Any) -> Any:
    """CBC: the binary bundled with pulp 3, or an installed one (``pulp[cbc]``) with pulp 4."""
    bundled = getattr(pulp, "PULP_CBC_CMD", None)
    if bundled is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            engine = bundled(**options)
        if engine.available():
            return engine
    engine = pulp.COIN_CMD(**options)
    if not engine.available():
        raise SolverError("CBC is not available: install it with `pip install 'pulp[cbc]'` or use --solver highs")
    return engine


class _HiGHSWithStart(pulp.HiGHS):  # type: ignore[misc, valid-type]
    """pulp's HiGHS interface, started from a complete solution worked out for given moves.

    Each start fixes the move variables to a set of trajectories; a separate
    HiGHS instance solves that (small) problem for the messages, and the
    complete solution it finds becomes the MIP start of the real run.  The
    first start that admits a solution is used.

    HiGHS 1.16 mishandles starts in its presolve: given the benchmark's
    post-exploration starts (partial or complete) it declared worse plans
    "optimal" (cave30-post-3r-T8: -22.06 where -18.06 is optimal).  So a run
    with a start runs without presolve; on these models that was faster too.
    """

    def __init__(self, starts: list[dict[pulp.LpVariable, float]], **options: Any) -> None:
        super().__init__(**options)
        self._starts = [s for s in starts if s]
        self.start_vector: list[float] | None = None
        """The complete starting solution, when one of the starts admitted one."""

    def callSolver(self, lp: pulp.LpProblem) -> None:
        import highspy
        import numpy as np

        h = lp.solverModel
        began = time.perf_counter()
        for start in self._starts:
            aux = highspy.Highs()
            aux.setOptionValue("output_flag", False)
            for name in ("mip_rel_gap", "mip_abs_gap", "threads"):  # no time limit: this is the fallback
                aux.setOptionValue(name, h.getOptionValue(name)[1])
            aux.passModel(h.getModel())
            idx = np.array([v.index for v in start], dtype=np.int32)
            val = np.array(list(start.values()), dtype=np.float64)
            aux.changeColsBounds(len(idx), idx, val, val)
            aux.run()
            solved = aux.getModelStatus() == highspy.HighsModelStatus.kOptimal
            full = np.array(aux.getSolution().col_value, dtype=np.float64) if solved else None
            if full is not None:
                h.setSolution(len(full), np.arange(len(full), dtype=np.int32), full)
                h.setOptionValue("presolve", "off")
                h.setOptionValue("mip_allow_restart", False)  # a restart presolves again
                self.start_vector = full.tolist()
                break
        if self.timeLimit is not None:
            h.setOptionValue("time_limit", max(0.0, float(self.timeLimit) - (time.perf_counter() - began)))
        super().callSolver(lp)


@dataclass
class NodeSolution:
    """The solver's answer in the model's terms, before robot-level messages are made."""

    trajectories: dict[str, list[str]]
    present: set[tuple[str, str, int]] = field(default_factory=set)
    """(label, location, t) with G = 1."""
    carried: set[tuple[str, str, str, int]] = field(default_factory=set)
    """(label, u, v, t): a robot carried the label along arc u->v from t-1 to t."""
    relayed: dict[tuple[str, int], list[tuple[str, str]]] = field(default_factory=dict)
    """(label, t) -> communication arcs the label crossed in step t."""
    direct: list[tuple[str, str, str, int]] = field(default_factory=list)
    """(sink robot, label, from location, t): over-the-air delivery to a sink lacking m."""


class PlanningModel:
    """The MILP for one problem at one fixed horizon.

    Examples
    --------
    >>> from planner.files import load_problem
    >>> p = load_problem("tests/data/spec/fork-pre.problem.json")  # doctest: +SKIP
    >>> model = build_model(p)                                             # doctest: +SKIP
    >>> model.solve().objective                                            # doctest: +SKIP
    194.0
    """

    def __init__(self, problem: Problem, horizon: int | None = None, homeward: str | None = None) -> None:
        T = problem.horizon if horizon is None else horizon
        if not isinstance(T, int):
            raise ValueError("PlanningModel needs a fixed horizon; use solve() for 'auto'")
        self.problem = problem.with_horizon(T) if problem.horizon != T else problem
        self.T = T
        self.reach: Reach = reach(self.problem, T)
        self.homeward: dict[str, int] | None = None
        if homeward is not None:
            self._restrict_homeward(homeward)
        self.lp = pulp.LpProblem("cavex", pulp.LpMaximize)
        self._count = 0
        self.x: dict[tuple[str, str, str, int], pulp.LpVariable] = {}
        self.G: dict[tuple[str, str, int], pulp.LpVariable] = {}
        self.q: dict[tuple[str, str, str, int], pulp.LpVariable] = {}
        self.y: dict[tuple[str, str, str, int], pulp.LpVariable] = {}
        self.d: dict[tuple[str, str, str, int], pulp.LpVariable] = {}
        self._objective: list[tuple[pulp.LpVariable, float]] = []
        self.symmetric: list[list[str]] = []
        self._order: dict[str, int] = {}
        self._build()

    def _restrict_homeward(self, home: str) -> None:
        """Only moves that bring a robot closer to ``home``: a restriction (no longer exact) that
        makes data-muling problems small; used by the cycle planner for post-exploration."""
        import networkx as nx

        mob = self.problem.network.mobility
        dh = nx.single_source_shortest_path_length(mob.reverse(copy=False), home)
        self.homeward = dh
        for r in self.problem.robots:
            if r.static or r.start not in dh:
                continue
            ds = nx.single_source_shortest_path_length(mob, r.start)
            on_way = {v for v, d in ds.items() if v in dh and d + dh[v] == dh[r.start]}
            self.reach.positions[r.id] = [s & on_way or {r.start} for s in self.reach.positions[r.id]]

    # ------------------------------------------------------------------ helpers
    def _var(self, prefix: str, cat: str = "Binary", ub: float | None = 1.0) -> pulp.LpVariable:
        self._count += 1
        return self.lp.add_variable(f"{prefix}{self._count}", 0, ub, cat=cat)

    def _add(self, constraint: Any) -> None:
        self.lp.addConstraint(constraint)

    @property
    def num_variables(self) -> int:
        """Number of variables of the integer program."""
        return self._count

    @property
    def num_constraints(self) -> int:
        """Number of constraints of the integer program."""
        return self.lp.numConstraints()

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        p, T, R = self.problem, self.T, self.reach
        mob = p.network.mobility
        consistent = needs_master(p)
        masters = set(p.masters)
        self.labels = [b for b in p.labels if b != MASTER or consistent]

        # robot moves ---------------------------------------------------------
        out_arcs: dict[tuple[str, str, int], list[pulp.LpVariable]] = defaultdict(list)
        in_arcs: dict[tuple[str, str, int], list[pulp.LpVariable]] = defaultdict(list)
        arc_users: dict[tuple[str, str, int], list[pulp.LpVariable]] = defaultdict(list)
        self.fixed: dict[str, str] = {}  # static (or never-moving) robots: their only location
        for r in p.robots:
            if any(not s for s in R.positions[r.id]):
                raise InfeasibleProblem(
                    p.name, T, f"robot {r.id!r} cannot reach its final position {p.final_positions.get(r.id)!r} in time"
                )
            if r.static or all(s == {r.start} for s in R.positions[r.id]):
                self.fixed[r.id] = r.start
                for t in range(T):
                    arc_users[(r.start, r.start, t)].append(None)  # type: ignore[arg-type]
                continue
            for t in range(T):
                here, there = R.positions[r.id][t], R.positions[r.id][t + 1]
                for u in sorted(here):
                    for w in [u, *mob.successors(u)]:
                        if self.homeward is not None and w != u and self.homeward.get(w, -1) != self.homeward[u] - 1:
                            continue
                        if w in there:
                            v = self._var("x")
                            self.x[(r.id, u, w, t)] = v
                            out_arcs[(r.id, u, t)].append(v)
                            in_arcs[(r.id, w, t + 1)].append(v)
                            arc_users[(u, w, t)].append(v)
                            if u != w:
                                self._objective.append((v, -mob[u][w]["cost"]))
            if T > 0:
                self._add(pulp.lpSum(out_arcs[(r.id, r.start, 0)]) == 1)
            for t in range(1, T):
                for v in sorted(R.positions[r.id][t]):
                    self._add(pulp.lpSum(in_arcs[(r.id, v, t)]) == pulp.lpSum(out_arcs[(r.id, v, t)]))
            if r.id in p.final_positions and T > 0:
                self._add(pulp.lpSum(in_arcs[(r.id, p.final_positions[r.id], T)]) == 1)
            elif r.id in p.final_positions and p.final_positions[r.id] != r.start:
                raise InfeasibleProblem(p.name, T, f"robot {r.id!r} cannot reach its final position")

        def z(rid: str, v: str, t: int) -> Any:
            """Robot ``rid`` is at ``v`` at ``t`` (an expression, or 0/1)."""
            if rid in self.fixed:
                return 1 if v == self.fixed[rid] else 0
            if T == 0:
                return 1 if v == p.by_id[rid].start else 0
            if t < T:
                return pulp.lpSum(out_arcs[(rid, v, t)])
            return pulp.lpSum(in_arcs[(rid, v, T)])

        self._z = z
        self._arc_users = arc_users
        for rid, loc in p.final_positions.items():
            if rid in self.fixed and loc != self.fixed[rid]:
                raise InfeasibleProblem(p.name, T, f"robot {rid!r} cannot move but must end at {loc!r}")

        occ_cache: dict[tuple[str, int], Any] = {}

        def occ(v: str, t: int) -> Any:
            key = (v, t)
            if key not in occ_cache:
                occ_cache[key] = pulp.lpSum(z(r.id, v, t) for r in p.robots if v in R.positions[r.id][t])
            return occ_cache[key]

        # information -----------------------------------------------------------
        comm = p.network.communication
        for b in self.labels:
            for t in range(T + 1):
                for v in sorted(R.label_sites[b][t]):
                    self.G[(b, v, t)] = self._var("g")
        for b in self.labels:
            holders = sorted(masters) if b == MASTER else [b]
            for t in range(T + 1):
                sites = R.label_sites[b][t]
                support: dict[str, list[Any]] = defaultdict(list)
                for v in sorted(sites):
                    for h in holders:
                        if v in R.positions[h][t]:
                            support[v].append(z(h, v, t))
                if t > 0:
                    prev = R.label_sites[b][t - 1]
                    for u in sorted(prev):
                        for w in [u, *mob.successors(u)]:
                            users = [a for a in arc_users.get((u, w, t - 1), []) if a is not None]
                            fixed_users = len(arc_users.get((u, w, t - 1), [])) - len(users)
                            if w not in sites or (not users and not fixed_users):
                                continue
                            qv = self._var("q", cat="Continuous")
                            self.q[(b, u, w, t)] = qv
                            self._add(qv <= self.G[(b, u, t - 1)])
                            if not fixed_users:
                                self._add(qv <= pulp.lpSum(users))
                            support[w].append(qv)
                into: dict[str, list[pulp.LpVariable]] = defaultdict(list)
                arcs: list[tuple[str, str]] = []
                for u in sorted(sites):
                    for w in comm.successors(u):
                        if w in sites:
                            yv = self._var("y")
                            self.y[(b, u, w, t)] = yv
                            into[w].append(yv)
                            arcs.append((u, w))
                            self._add(yv <= self.G[(b, u, t)])
                            self._add(yv <= occ(w, t))
                            self._objective.append((yv, -comm[u][w]["cost"]))
                s_var: dict[str, Any] = {}
                for v in sorted(sites):
                    g = self.G[(b, v, t)]
                    if into[v]:
                        s = self._var("s", cat="Continuous")
                        self._add(s <= pulp.lpSum(support[v]))
                        self._add(g <= s + pulp.lpSum(into[v]))
                        self._add(pulp.lpSum(into[v]) <= 1)
                        for yv in into[v]:
                            self._add(yv + s <= 1)
                        s_var[v] = s
                    else:
                        self._add(g <= pulp.lpSum(support[v]))
                    if consistent and b != MASTER:
                        self._add(g <= self.G[(MASTER, v, t)])
                if arcs:
                    self._acyclic(b, t, arcs, s_var, support)

        if p.same_location_comm_cost == 0:
            self._visit_cuts()

        # information consistency: leave a location only where m is ------------
        if consistent:
            for (rid, u, w, t), xv in self.x.items():
                if u != w and rid not in masters:
                    g = self.G.get((MASTER, u, t))
                    if g is None:
                        self._add(xv == 0)
                    else:
                        self._add(xv <= g)

        # connectivity -------------------------------------------------------------
        for k, labels in sorted(p.required_labels.items()):
            sink = p.by_id[k]
            for b in sorted(labels):
                lacking_m_ok = consistent and k not in masters
                d_vars: list[pulp.LpVariable] = []
                if lacking_m_ok:
                    for t in range(T + 1):
                        if sink.start not in R.positions[k][t]:
                            continue
                        for u in comm.predecessors(sink.start):
                            g = self.G.get((b, u, t))
                            if g is None:
                                continue
                            dv = self._var("d")
                            self.d[(k, b, u, t)] = dv
                            self._add(dv <= g)
                            zk = z(k, sink.start, t)
                            if not isinstance(zk, int):
                                self._add(dv <= zk)
                            elif zk == 0:
                                self._add(dv == 0)
                            self._objective.append((dv, -comm[u][sink.start]["cost"]))
                            d_vars.append(dv)
                if d_vars:
                    c = self._var("c")
                    for v in sorted(R.positions[k][T]):
                        g = self.G.get((b, v, T), 0)
                        self._add(c <= g + 1 - z(k, v, T))
                    self._add(c + pulp.lpSum(d_vars) >= 1)
                else:
                    for v in sorted(R.positions[k][T]):
                        g = self.G.get((b, v, T), 0)
                        zk = z(k, v, T)
                        if isinstance(zk, int) and isinstance(g, int):
                            if zk > g:
                                raise InfeasibleProblem(p.name, T, f"robot {k!r} cannot receive label {b!r} by T")
                            continue
                        self._add(zk <= g)

        for k, labels in sorted(p.required_labels.items()):
            for b in sorted(labels):
                self._custody_flow(k, b, z)

        # frontier rewards ------------------------------------------------------------
        explorers = [r for r in p.robots if r.explores]
        self.w: dict[tuple[str, int], pulp.LpVariable] = {}
        for f in p.frontiers:
            can = [r.id for r in explorers if f.location in R.positions[r.id][T]]
            if not can or f.reward == 0:
                continue
            gm = self.G.get((MASTER, f.location, T)) if consistent else None
            if consistent and gm is None:
                continue
            prev = None
            ws = []
            for k in range(1, len(can) + 1):
                wv = self._var("w")
                self.w[(f.location, k)] = wv
                ws.append(wv)
                self._objective.append((wv, f.reward * f.decay ** (k - 1)))
                if gm is not None:
                    self._add(wv <= gm)
                if prev is not None:
                    self._add(wv <= prev)
                prev = wv
            self._add(pulp.lpSum(ws) <= pulp.lpSum(z(rid, f.location, T) for rid in can))

        # collision (rule 7) -------------------------------------------------------------
        if p.collision is not None and p.collision.robots and p.collision.locations:
            crs = [rid for rid in dict.fromkeys(p.collision.robots)]
            clocs = set(p.collision.locations)
            stay: dict[tuple[str, int], Any] = {}
            for rid in crs:
                s0 = p.by_id[rid].start
                if s0 not in clocs:
                    continue
                for t in range(T + 1):
                    if rid in self.fixed:
                        stay[(rid, t)] = 1
                        continue
                    sv = self._var("k")
                    stay[(rid, t)] = sv
                    self._add(sv <= z(rid, s0, t))
                    if t > 0:
                        self._add(sv <= stay[(rid, t - 1)])
            for s in sorted(clocs):
                starters = [rid for rid in crs if p.by_id[rid].start == s]
                for t in range(T + 1):
                    here = [rid for rid in crs if s in R.positions[rid][t]]
                    if len(here) < 2:
                        continue
                    n = pulp.lpSum(z(rid, s, t) for rid in here)
                    others = n - pulp.lpSum(stay[(rid, t)] for rid in starters)
                    self._add(others <= 1)
                    for rid in starters:
                        self._add(others + stay[(rid, t)] <= 1)
            for t in range(T):
                seen: set[frozenset[str]] = set()
                for (u, w) in mob.edges:
                    key = frozenset((u, w))
                    if key in seen or not (u in clocs or w in clocs):
                        continue
                    seen.add(key)
                    xs = [
                        self.x[(rid, a, bb, t)]
                        for rid in crs
                        for (a, bb) in ((u, w), (w, u))
                        if (rid, a, bb, t) in self.x
                    ]
                    if len(xs) > 1:
                        self._add(pulp.lpSum(xs) <= 1)

        # symmetry: interchangeable robots end at ordered locations ------------------------
        if T > 0:
            named = set(p.final_positions) | {j for c in p.connectivity for j in (*c.src, *c.snk)}
            if p.collision is not None:
                named |= set(p.collision.robots)
            groups: dict[tuple, list[str]] = defaultdict(list)
            for r in p.robots:
                if r.id in named or r.id in self.fixed:
                    continue
                groups[(r.start, r.explores, r.id in masters)].append(r.id)
            order = {v: i for i, v in enumerate(p.network.ids)}
            self.symmetric = [sorted(m) for m in groups.values() if len(m) > 1]
            self._order = order
            for members in groups.values():
                members.sort()
                for a, bb in zip(members, members[1:]):
                    ea = pulp.lpSum(order[v] * z(a, v, T) for v in R.positions[a][T])
                    eb = pulp.lpSum(order[v] * z(bb, v, T) for v in R.positions[bb][T])
                    self._add(ea <= eb)

        self.lp.setObjective(pulp.LpAffineExpression(self._objective) if self._objective else pulp.LpAffineExpression())

    def _acyclic(
        self,
        b: str,
        t: int,
        arcs: list[tuple[str, str]],
        s_var: dict[str, Any],
        support: dict[str, list[Any]],
    ) -> None:
        """Relay chains of one label within one step start where the label was before the step.

        Hop-indexed: the use of arc ``(u, w)`` is split by the hop k it is in its
        chain; a first hop needs the label at ``u`` before the step, a k-th hop
        needs a (k-1)-th hop into ``u``.  A chain has at most one hop per robot
        but one.  Unlike a big-M flow this keeps self-supporting cycles out of
        the LP relaxation as well, which keeps its bound honest.
        """
        depth = max(1, min(len(self.problem.robots) - 1, len({x for a in arcs for x in a}) - 1))
        into: dict[str, list[tuple[str, str]]] = defaultdict(list)
        for a in arcs:
            into[a[1]].append(a)
        hop: dict[tuple[str, str, int], pulp.LpVariable] = {}
        for (u, w) in arcs:
            for k in range(1, depth + 1):
                hop[(u, w, k)] = self._var("h", cat="Continuous")
            self._add(pulp.lpSum(hop[(u, w, k)] for k in range(1, depth + 1)) == self.y[(b, u, w, t)])
        for (u, w) in arcs:
            src = s_var.get(u)
            if src is None:
                src = pulp.lpSum(support[u]) if support[u] else 0
            self._add(hop[(u, w, 1)] <= src)
            for k in range(2, depth + 1):
                self._add(hop[(u, w, k)] <= pulp.lpSum(hop[(a0, u, k - 1)] for (a0, _) in into[u]))

    def _entries(self) -> dict[tuple[str, str], Any]:
        """(robot, location) -> how many times the robot enters it (there at t = 0 counts as one)."""
        if getattr(self, "_entry_cache", None) is None:
            entries: dict[tuple[str, str], list[Any]] = defaultdict(list)
            for r in self.problem.robots:
                entries[(r.id, self.fixed.get(r.id, r.start))].append(1)
            for (rid, u, w, _t), xv in self.x.items():
                if u != w:
                    entries[(rid, w)].append(xv)
            self._entry_cache = {key: pulp.lpSum(terms) for key, terms in entries.items()}
        return self._entry_cache

    def _custody_flow(self, k: str, b: str, z: Callable[[str, str, int], Any]) -> None:
        """One unit of flow from ``b``'s source to sink ``k``: the chain of custody of one copy.

        Every copy of a label that reaches a sink came along a path of carries
        (``q``) and relays (``y``) from its source; the flow may use each arc
        at most as much as the label is carried or relayed there.  Information
        can be copied, flow cannot, so in the LP relaxation a fraction of a
        robot can no longer bring a whole label home by small installments.
        """
        T = self.T
        out_of: dict[tuple[str, int], list[pulp.LpVariable]] = defaultdict(list)
        into: dict[tuple[str, int], list[pulp.LpVariable]] = defaultdict(list)
        nodes: set[tuple[str, int]] = set()
        arrivals: dict[str, list[pulp.LpVariable]] = defaultdict(list)  # the copy comes to a location
        carry_flow: dict[tuple[str, str, int], pulp.LpVariable] = {}
        for (bb, u, w, t), qv in self.q.items():
            if bb != b:
                continue
            f = self._var("c", cat="Continuous")
            self._add(f <= qv)
            out_of[(u, t - 1)].append(f)
            into[(w, t)].append(f)
            nodes |= {(u, t - 1), (w, t)}
            carry_flow[(u, w, t - 1)] = f
            if u != w:
                arrivals[w].append(f)
        handed: dict[str, list[pulp.LpVariable]] = defaultdict(list)
        for (bb, u, w, t), yv in self.y.items():
            if bb != b:
                continue
            f = self._var("c", cat="Continuous")
            self._add(f <= yv)
            out_of[(u, t)].append(f)
            into[(w, t)].append(f)
            handed[w].append(f)
            arrivals[w].append(f)
            nodes |= {(u, t), (w, t)}
        # Holdings only grow, so the copy's path can be shortcut until every robot takes custody
        # at most once: handovers at w are at most the visits to w by robots other than the source.
        entries = self._entries()
        for w, fs in handed.items():
            visitors = [e for (rid, loc), e in entries.items() if loc == w and rid != b]
            self._add(pulp.lpSum(fs) <= pulp.lpSum(visitors))
        absorbed: list[Any] = []
        for (kk, bb, u, t), dv in self.d.items():
            if kk == k and bb == b:
                f = self._var("c", cat="Continuous")
                self._add(f <= dv)
                out_of[(u, t)].append(f)
                absorbed.append(f)
                nodes.add((u, t))
        # the source robot always holds its label: the copy may also simply ride with it
        src = self.problem.by_id[b]
        if b in self.fixed:
            for t in range(1, T + 1):
                f = self._var("c", cat="Continuous")
                out_of[(src.start, t - 1)].append(f)
                into[(src.start, t)].append(f)
                nodes |= {(src.start, t - 1), (src.start, t)}
        else:
            for (rid, u, w, t), xv in self.x.items():
                if rid == b:
                    f = self._var("c", cat="Continuous")
                    self._add(f <= xv)
                    out_of[(u, t)].append(f)
                    into[(w, t + 1)].append(f)
                    nodes |= {(u, t), (w, t + 1)}
                    if u != w:
                        arrivals[w].append(f)
                    if (u, w, t) in carry_flow:
                        # riding with the source or with any carrier: one move of the source, one capacity
                        users = self._arc_users[(u, w, t)]
                        moving = [a for a in users if a is not None]
                        fixed_users = len(users) - len(moving)  # static robots waiting there
                        self._add(f + carry_flow[(u, w, t)] <= pulp.lpSum(moving) + fixed_users)
        # The copy's path can also be chosen to come to a location at most once per robot entry
        # (a robot's stay there): two arrivals in one stay are joined by waiting with that robot.
        arrivals[src.start].append(1)
        for w, fs in sorted(arrivals.items()):
            present = [e for (rid, loc), e in sorted(entries.items()) if loc == w]
            self._add(pulp.lpSum(fs) <= pulp.lpSum(present))
        sink_take: dict[str, Any] = {}
        for v in sorted(self.reach.positions[k][T]):
            if (v, T) in nodes or (v, T) == (src.start, 0):
                a = self._var("c", cat="Continuous")
                zk = z(k, v, T)
                self._add(a <= zk)
                sink_take[v] = a
                absorbed.append(a)
                nodes.add((v, T))
        source = (src.start, 0)
        nodes.add(source)
        if not absorbed:
            self._add(pulp.lpSum([]) >= 1)  # no copy can reach the sink: infeasible
            return
        self._add(pulp.lpSum(absorbed) == 1)
        for (v, t) in sorted(nodes, key=lambda n: (n[1], n[0])):
            take = sink_take.get(v, 0) if t == T else 0
            supply = 1 if (v, t) == source else 0
            self._add(supply + pulp.lpSum(into[(v, t)]) == pulp.lpSum(out_of[(v, t)]) + take)

    def _visit_cuts(self) -> None:
        """Tie the number of messages to the robots that could receive or send them.

        Some optimal plan sends nothing redundant, so every message of label b
        into location u makes a robot that never held b hold it there: over the
        whole plan, messages of b into u are at most the robots (other than b's
        own holders) that ever visit u.  A static robot keeps what it gets, so
        its location needs b once, from a neighbour some robot visits.  Without
        these cuts the LP relaxation lets a sliver of a robot parked near a
        sink hand over a sliver of the label at every step.
        """
        p = self.problem
        visit = self._entries()
        into: dict[tuple[str, str], list[pulp.LpVariable]] = defaultdict(list)
        from_to: dict[tuple[str, str, str], list[pulp.LpVariable]] = defaultdict(list)
        for (b, u, w, t), yv in self.y.items():
            into[(b, w)].append(yv)
            from_to[(b, u, w)].append(yv)
        masters = set(p.masters)
        static_sites = {r.start for r in p.robots if r.static}
        for (b, w), ys in into.items():
            holders = masters if b == MASTER else {b}
            visitors = [visit[(r.id, w)] for r in p.robots if r.id not in holders and (r.id, w) in visit]
            self._add(pulp.lpSum(ys) <= pulp.lpSum(visitors))
            if w in static_sites:
                self._add(pulp.lpSum(ys) <= 1)
        for (b, u, w), ys in from_to.items():
            if w in static_sites and len(ys) > 1:
                senders = [visit[(r.id, u)] for r in p.robots if (r.id, u) in visit]
                self._add(pulp.lpSum(ys) <= pulp.lpSum(senders))

    # ------------------------------------------------------------------ solving
    def solve(
        self,
        solver: str = "highs",
        time_limit: float | None = None,
        gap: float | None = None,
        threads: int | None = None,
        msg: bool = False,
        start: Plan | None = None,
        heuristic: bool = True,
    ) -> Plan:
        """Solve and return a verified plan.

        ``start`` is a valid plan of the same problem (for example a heuristic
        one); HiGHS starts from its trajectories, with the best messages for
        them.  Without one (and with ``heuristic``), HiGHS starts from the
        heuristic trajectories, or else from nobody moving; CBC gets no start
        but falls back on the heuristic plan when it finds nothing in time.

        Raises
        ------
        InfeasibleProblem
            when no valid plan exists at this horizon.
        SolverError
            when the solver fails or stops at its time limit without any plan.
        """
        if solver not in SOLVERS:
            raise SolverError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        rel = 0.0 if gap is None else gap
        began = time.perf_counter()
        engine: Any
        if solver == "highs":
            _silence_highs_banner()
            candidates: list[dict[str, list[str]] | None] = []
            if start is not None:
                candidates.append(start.trajectories)
            elif heuristic:
                candidates.append(self.heuristic_trajectories())
                if self.idle_plan() is not None:
                    candidates.append({r.id: [r.start] * (self.T + 1) for r in self.problem.robots})
            starts = [self._start_values(traj) for traj in candidates if traj is not None]
            options: dict[str, Any] = {}
            if not self.problem.required_labels and self.num_variables >= _IPM_FROM:
                # Large frontier-only problems have degenerate root LPs that the interior point
                # method solves several times faster than simplex (cave100-pre-10r-T16: 10 s
                # instead of 36 s); data muling needs rounds of cuts, where warm simplex wins.
                options["mip_lp_solver"] = "ipm"
            engine = _HiGHSWithStart(
                starts, msg=msg, timeLimit=time_limit, gapRel=rel, gapAbs=_ABS_GAP, threads=threads, **options
            )
        else:
            if start is None and heuristic:
                start = self.heuristic_plan(solver)
            engine = _cbc(msg=msg, timeLimit=time_limit, gapRel=rel, gapAbs=_ABS_GAP, threads=threads)
        try:
            self.lp.solve(engine)
        except pulp.PulpSolverError as exc:
            raise SolverError(f"{solver} failed on problem {self.problem.name!r}: {exc}") from None
        seconds = time.perf_counter() - began
        status, mip_gap = self._status(solver)
        if status == "infeasible":
            raise InfeasibleProblem(self.problem.name, self.T)
        if status == "no_solution" and isinstance(engine, _HiGHSWithStart) and engine.start_vector is not None:
            # the time ran out before HiGHS took up the start: that start is the plan
            for v in self.lp.variables():
                v.varValue = engine.start_vector[v.index]
            status, mip_gap = "heuristic", None
        if status == "no_solution" and start is not None:
            # the time ran out before the solver found anything better than the plan it was given
            info = SolverInfo(name=solver, status="heuristic", seconds=round(seconds, 4), gap=None)
            return start.model_copy(update={"solver": info})
        if status == "no_solution":
            raise SolverError(
                f"{solver} stopped after {seconds:.1f} s (time limit {time_limit}) without any plan "
                f"for problem {self.problem.name!r} at horizon {self.T}"
            )
        node = self._node_solution()
        from planner.extract import to_plan

        if self.problem.same_location_comm_cost > 0 and status == "optimal":
            status = "feasible"  # the model does not count same-location messages
        info = SolverInfo(name=solver, status=status, seconds=round(seconds, 4), gap=mip_gap)
        return to_plan(self.problem, node, info)

    def canonical(self, trajectories: dict[str, list[str]]) -> dict[str, list[str]]:
        """The same trajectories, dealt out among interchangeable robots in the model's symmetry order."""
        out = dict(trajectories)
        for members in getattr(self, "symmetric", []):
            paths = sorted((trajectories[r] for r in members), key=lambda path: self._order[path[-1]])
            out.update(zip(members, paths))
        return out

    def fix_trajectories(self, trajectories: dict[str, list[str]]) -> None:
        """Pin every robot to the given trajectories, leaving only the messages to choose."""
        for (rid, u, w, t), v in self.x.items():
            path = trajectories[rid]
            self._add(v == (1 if path[t] == u and path[t + 1] == w else 0))

    def heuristic_trajectories(self) -> dict[str, list[str]] | None:
        """Quick trajectories to start from: explorers sent greedily to frontiers, or data carried
        home by mules (None when neither applies), in the model's symmetry order."""
        from planner.heuristics import frontier_trajectories, mule_trajectories

        traj = frontier_trajectories(self.problem) or mule_trajectories(self.problem)
        return None if traj is None else self.canonical(traj)

    def heuristic_plan(self, solver: str = "highs") -> Plan | None:
        """A quick valid plan: the heuristic trajectories with the messages chosen for them by the
        MILP with those moves fixed, or else nobody moving at all."""
        traj = self.heuristic_trajectories()
        if traj is not None and self.x:
            fixed = PlanningModel(self.problem, self.T)
            fixed.fix_trajectories(traj)
            try:
                plan = fixed.solve(solver, start=self.idle_plan(), heuristic=False)
            except CavexError:
                plan = None
            if plan is not None and plan.solver is not None and plan.solver.status != "heuristic":
                return plan.model_copy(update={"solver": plan.solver.model_copy(update={"status": "heuristic"})})
        return self.idle_plan()

    def idle_plan(self) -> Plan | None:
        """The plan in which nobody moves or talks, when it is valid (no requirement it misses).

        Used as the solver's starting point, so that a time limit never leaves a
        problem such as pre-exploration without any plan at all.
        """
        p, T = self.problem, self.T
        if p.required_labels or any(loc != p.by_id[r].start for r, loc in p.final_positions.items()):
            return None
        # rule 7 holds: robots that never left their start may share it
        from planner.extract import build_plan

        traj = {r.id: [r.start] * (T + 1) for r in p.robots}
        return build_plan(p, traj, [], SolverInfo(name="idle", status="heuristic", seconds=0.0))

    def _start_values(self, trajectories: dict[str, list[str]]) -> dict[pulp.LpVariable, float]:
        """Move variables set from trajectories (the messages are then chosen for them)."""
        values: dict[pulp.LpVariable, float] = {}
        for (rid, u, w, t), v in self.x.items():
            path = trajectories.get(rid)
            values[v] = 1.0 if path is not None and path[t] == u and path[t + 1] == w else 0.0
        return values

    def _status(self, solver: str) -> tuple[str, float | None]:
        if solver == "highs":
            import highspy

            h = self.lp.solverModel
            ms = h.getModelStatus()
            S = highspy.HighsModelStatus
            info = h.getInfo()
            has_solution = info.primal_solution_status == 2 or (
                math.isfinite(h.getObjectiveValue()) and ms in (S.kTimeLimit, S.kIterationLimit, S.kInterrupt)
                and info.primal_solution_status != 0
            )
            if ms == S.kOptimal:
                g = float(info.mip_gap) if self.lp.isMIP() and math.isfinite(info.mip_gap) else 0.0
                g = max(g, 0.0)
                return ("optimal" if g <= 1e-9 or self._abs_gap_closed(info) else "gap_limit"), g
            if ms in (S.kInfeasible, S.kUnboundedOrInfeasible):
                return "infeasible", None
            if ms in (S.kTimeLimit, S.kIterationLimit, S.kInterrupt, S.kSolutionLimit):
                if has_solution:
                    g = float(info.mip_gap)
                    return "time_limit", (g if math.isfinite(g) else None)
                return "no_solution", None
            raise SolverError(f"HiGHS ended with status {h.modelStatusToString(ms)}")
        st, sol = self.lp.status, self.lp.sol_status
        if st == pulp.LpStatusInfeasible or sol == pulp.LpSolutionInfeasible:
            return "infeasible", None
        if sol == pulp.LpSolutionOptimal:
            return "optimal", 0.0
        if sol == pulp.LpSolutionIntegerFeasible:
            return "time_limit", None
        if st == pulp.LpStatusNotSolved or sol == pulp.LpSolutionNoSolutionFound:
            return "no_solution", None
        raise SolverError(f"CBC ended with status {pulp.LpStatus.get(st, st)}")

    @staticmethod
    def _abs_gap_closed(info: Any) -> bool:
        try:
            return abs(info.mip_dual_bound - info.objective_function_value) <= 10 * _ABS_GAP
        except AttributeError:  # pragma: no cover - older highspy
            return False

    def _node_solution(self) -> NodeSolution:
        p, T = self.problem, self.T

        def on(v: pulp.LpVariable) -> bool:
            return (v.varValue or 0.0) > 0.5

        traj: dict[str, list[str]] = {}
        for r in p.robots:
            if r.id in self.fixed or T == 0:
                traj[r.id] = [r.start] * (T + 1)
                continue
            path = [r.start]
            for t in range(T):
                u = path[-1]
                nxt = [w for (rid, a, w, tt), v in self.x.items() if rid == r.id and a == u and tt == t and on(v)]
                if len(nxt) != 1:
                    raise SolverError(f"internal: robot {r.id!r} has {len(nxt)} moves from {u!r} at t={t}")
                path.append(nxt[0])
            traj[r.id] = path
        node = NodeSolution(traj)
        node.present = {k for k, v in self.G.items() if on(v)}
        # any positive carry is real: q <= G (binary) and q <= robots on the arc (binary)
        node.carried = {k for k, v in self.q.items() if (v.varValue or 0.0) > 1e-6}
        for (b, u, w, t), v in self.y.items():
            if on(v):
                node.relayed.setdefault((b, t), []).append((u, w))
        node.direct = sorted(k for k, v in self.d.items() if on(v))
        return node


def build_model(problem: Problem, horizon: int | None = None, homeward: str | None = None) -> PlanningModel:
    """Build (but do not solve) the MILP of ``problem`` at a fixed horizon.

    ``homeward`` (a location) restricts every robot to moves that bring it closer
    to that location: no longer exact, but much smaller for data-muling problems.
    """
    return PlanningModel(problem, horizon, homeward)


def _horizon_floor(problem: Problem) -> int:
    hops = problem.network.hops
    floor = 0
    for rid, loc in problem.final_positions.items():
        d = hops[problem.by_id[rid].start].get(loc)
        if d is not None:
            floor = max(floor, d)
    return floor


def solve(
    problem: Problem,
    solver: str = "highs",
    time_limit: float | None = None,
    gap: float | None = None,
    threads: int | None = None,
    progress: Callable[[str], None] | None = None,
    max_horizon: int | None = None,
) -> Plan:
    """Find an optimal valid plan for ``problem``.

    With ``horizon: "auto"`` the smallest feasible T is found first, then T is
    lengthened while the objective improves by more than 1 % per step (at most
    10 extra steps); the chosen T is the plan's ``horizon``.  ``time_limit``
    applies to each solver call.
    """
    if problem.horizon != "auto":
        return build_model(problem).solve(solver, time_limit, gap, threads)
    n = len(problem.network.locations)
    cap = max_horizon if max_horizon is not None else _horizon_floor(problem) + 2 * n + 4
    T = _horizon_floor(problem)
    best: Plan | None = None
    while T <= cap:
        if progress:
            progress(f"horizon {T}: solving")
        try:
            best = build_model(problem, T).solve(solver, time_limit, gap, threads)
            break
        except InfeasibleProblem:
            T += 1
    if best is None:
        raise InfeasibleProblem(problem.name, f"auto (tried 0..{cap})")
    # Lengthen up to 10 steps; a longer horizon is taken when it beats the one chosen so far by
    # more than 1 % per extra step (so a reward three steps away is still found).
    chosen = T
    for T_try in range(T + 1, T + 11):
        if progress:
            progress(f"horizon {T_try}: trying to improve objective {best.objective:.6g}")
        try:
            cand = build_model(problem, T_try).solve(solver, time_limit, gap, threads)
        except InfeasibleProblem:  # pragma: no cover - longer horizons stay feasible
            continue
        gain = cand.objective - best.objective
        if gain > 1e-9 and gain > 0.01 * abs(best.objective) * (T_try - chosen):
            best, chosen = cand, T_try
    return best

