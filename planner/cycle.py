"""One mission cycle, planned at the base station: pre-exploration, exploration, post-exploration.

A cycle starts from the :class:`MissionState` (the base station's merged map,
its frontiers and where every robot is).  Its :class:`CyclePlan` holds

1. the pre-exploration problem (Problem 1: the base station is the only
   master, frontiers earn decreasing marginal rewards) and its plan, which
   sends robots to frontiers and hands them the plan (``m``) on the way;
2. the exploration assignment: each robot that stands at a frontier holding
   ``m`` at the end of pre-exploration explores from there, communication-free,
   for ``exploration_steps`` steps (out and back), with its index i among the
   robots at that frontier in arrival order (Algorithm 1 splits them at forks);
3. the post-exploration problem (Problem 2: robots start where they explored,
   every robot that received ``m`` is a master, every explorer's label must
   reach the base station) and its plan;
4. the timing that joins them, in mission steps from the cycle's start.

Both problems and plans are stored in their spec forms, so ``cavex check`` can
verify each phase on its own.

Large maps are split into clusters (:mod:`planner.clustering`); each phase is
then still one whole-network plan, patched from local ones and checked
against the whole-network problem, but the clusters run on their own clocks
within it.

Executing a cycle plan
----------------------
These rules are implemented once, by :class:`planner.schedule.CycleSchedule`,
which the robot runtime, the simulator, the base station and the executed
trace all use.  Cycle steps count from the cycle's start.  Pre-plan step t is cycle step t;
post-plan step s is cycle step ``timing.post_start + s`` (this may be before
the pre plan's end: phases of different clusters overlap).  Every robot
belongs to the cluster in which it stands at the end of the pre plan
(``cluster_timing[k].robots``) and

1. follows the pre plan until its cluster's ``pre_end``;
2. if it has an :class:`Assignment`, explores from its frontier at cycle step
   ``start`` for ``steps`` steps (out and back);
3. rejoins the post plan at post-plan step ``rejoin`` (its cluster's
   ``post_plan_step``), which is cycle step ``start + steps``, and follows it
   to its end, cycle step ``timing.post_end`` (common to all clusters).

Between 1 and 3 both plans keep the robot waiting where it is (at its
frontier for an explorer) and involve it in no message, which is why each
whole-network plan is valid as it stands, and why executing the two plans one
after the other (pre, then the longest exploration window, then post) is
valid too, only slower.  The base station belongs to the root cluster; its
pre-plan messages come before its cluster's ``pre_end``, its post-plan ones
after the root's ``post_plan_step``.

All pre-exploration phases start at cycle step 0 and all post-exploration
phases end at ``timing.post_end``; the cluster with the longest pre + post
time explores ``MissionState.exploration_steps`` steps, every other one
explores longer, as long as it can.  Without clustering there is one cluster
and this is the sequence pre, exploration, post.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

from cavex.errors import CavexError, FieldError, InfeasibleProblem, InvalidInput, SolverError
from planner.check import check_plan
from planner.cycle_plan import Assignment, ClusterTiming, CyclePlan, MissionState, Phase, PhaseStats, StateRobot, Timing
from planner.network import Network
from planner.phases import assign_explorers, homeward_plan, post_problem, pre_horizon, pre_problem, team_robots
from planner.plan import Plan
from planner.problem import Problem

if TYPE_CHECKING:
    from planner.clustering import Clustering

# The phase problems are re-exported: a cycle's users find them here (the formats are planner.cycle_plan's).
__all__ = [
    "check_cycle",
    "initial_state",
    "plan_cycle",
    "post_problem",
    "pre_problem",
]


class _Tally:
    """Counts the MILPs of one phase: how many, how large, how long, how well solved."""

    def __init__(self) -> None:
        self.problems = 0
        self.variables = 0
        self.max_variables = 0
        self.seconds = 0.0
        self.statuses: list[str] = []

    def add(self, variables: int, seconds: float) -> None:
        self.problems += 1
        self.variables += variables
        self.max_variables = max(self.max_variables, variables)
        self.seconds += seconds

    def stats(self) -> PhaseStats:
        if not self.statuses:
            status = "none"
        else:
            status = next((s for s in ("heuristic", "time_limit", "gap_limit", "feasible") if s in self.statuses), "optimal")
        return PhaseStats(
            problems=self.problems,
            variables=self.variables,
            max_variables=self.max_variables,
            seconds=round(self.seconds, 4),
            status=status,
        )


def _solve(
    problem: Problem,
    solver: str,
    time_limit: float | None,
    home: str | None = None,
    start: Plan | None = None,
    tally: _Tally | None = None,
) -> Plan:
    """The MILP with a time limit.

    With ``home`` (post-exploration) robots only move toward that location,
    and, without a given ``start``, the search starts from (and falls back
    on) data-mule trajectories.  ``start`` is a valid plan of ``problem``
    handed to the solver as its first incumbent and returned when the solver
    fails or does worse.
    """
    from planner.heuristics import mule_trajectories
    from planner.milp import build_model  # the solver stack only where plans are made (robots never load it)

    tally = tally if tally is not None else _Tally()
    began = time.perf_counter()
    if start is None and home is not None:
        traj = mule_trajectories(problem)
        if traj is not None:
            fixed = build_model(problem)
            fixed.fix_trajectories(traj)
            try:
                start = fixed.solve(solver=solver, time_limit=time_limit)
            except InfeasibleProblem:  # the mules' moves admit no plan (moves of several steps can do that)
                start = None
            if start is not None and start.solver is not None:
                start = start.model_copy(update={"solver": start.solver.model_copy(update={"status": "heuristic"})})
    try:
        model = build_model(problem, homeward=home)
        try:
            plan = model.solve(solver=solver, time_limit=time_limit, start=start)
        finally:
            tally.add(model.num_variables, time.perf_counter() - began)
    except SolverError:
        if start is not None:
            tally.statuses.append("heuristic")
            return start
        raise
    if start is not None and start.objective > plan.objective + 1e-9:
        tally.statuses.append("heuristic")
        return start
    tally.statuses.append(plan.solver.status if plan.solver is not None else "optimal")
    return plan


def _whole_pre(state: MissionState, solver: str, time_limit: float | None, tally: _Tally) -> tuple[Problem, Plan]:
    """Problem 1 on the whole network, lengthened until someone reaches a frontier holding ``m``."""
    robots = team_robots(state)
    T1 = pre_horizon(state, robots)
    pre = pre_problem(state, T1)
    pre_plan = _solve(pre, solver, time_limit, tally=tally)
    # Robots that should explore but could not reach a frontier with m in time: give them longer.
    while not assign_explorers(pre, pre_plan, 0) and state.frontiers and state.max_horizon > T1:
        T1 = min(state.max_horizon, T1 + 2)
        pre = pre_problem(state, T1)
        pre_plan = _solve(pre, solver, time_limit, tally=tally)
    return pre, pre_plan


def _in_one_cluster(_loc: str) -> int:
    """The cluster of every location when nothing is clustered."""
    return 0


def _timings(
    state: MissionState,
    layout: Clustering | None,
    pre_plan: Plan,
    pre_marks: dict[int, int] | None,
    post_plan: Plan | None,
    post_marks: dict[int, int] | None,
    explorers: list[Assignment],
) -> tuple[Timing, list[ClusterTiming], list[Assignment]]:
    """Align the clusters' clocks: common pre start, common post end, the tightest one explores the minimum.

    ``pre_marks`` (cluster -> step its robots are done with the pre plan) and
    ``post_marks`` (cluster -> post-plan step they rejoin) are None for an
    unclustered phase: then every cluster is done at the pre plan's end, or
    rejoins at post-plan step 0.
    """
    T_pre = pre_plan.horizon
    T_post = post_plan.horizon if post_plan is not None else 0
    E_min = state.exploration_steps
    if layout is None:
        entries: list[tuple[str, int | None, list[str], bool]] = [(state.base.at, None, list(state.network.ids), False)]
        owner: Callable[[str], int] = _in_one_cluster
    else:
        entries = [(c.entry, c.parent, list(c.locations), not c.active) for c in layout.clusters]
        owner = layout.owner
    members: dict[int, list[str]] = {k: [] for k in range(len(entries))}
    for r in state.robots:
        members[owner(pre_plan.trajectories[r.id][T_pre])].append(r.id)
    cluster_of = {a.robot: owner(a.frontier) for a in explorers}
    exploring = set(cluster_of.values())
    P = {k: (T_pre if pre_marks is None else pre_marks.get(k, 0)) for k in members}
    if post_plan is None:
        S = {k: 0 for k in members}
    else:
        S = {k: (0 if post_marks is None else post_marks.get(k, T_post)) for k in members}
    Q = {k: T_post - S[k] for k in members}
    L = max(P[k] + Q[k] + (E_min if k in exploring else 0) for k in members if members[k] or k == 0)
    rows = []
    for k, (entry, parent, locs, idle) in enumerate(entries):
        E = L - P[k] - Q[k] if k in exploring else 0
        rows.append(
            ClusterTiming(
                cluster=k,
                entry=entry,
                parent=parent,
                locations=locs,
                robots=members[k],
                idle=idle,
                pre_end=P[k],
                exploration_start=P[k],
                exploration_steps=E,
                post_start=L - Q[k] if post_plan is not None else L,
                post_plan_step=S[k] if post_plan is not None else 0,
                post_end=L,
            )
        )
    assigned = [
        a.model_copy(update={"start": P[cluster_of[a.robot]], "steps": rows[cluster_of[a.robot]].exploration_steps,
                             "rejoin": S[cluster_of[a.robot]]})
        for a in explorers
    ]
    if exploring:
        e_start = min(P[k] for k in exploring)
        e_end = max(L - Q[k] for k in exploring)
    else:
        e_start = e_end = T_pre
    timing = Timing(
        pre_end=T_pre,
        exploration_start=e_start,
        exploration_end=e_end,
        post_start=L - T_post,
        post_end=L,
    )
    return timing, rows, assigned


def plan_cycle(
    state: MissionState,
    solver: str = "highs",
    time_limit: float | None = 30.0,
    clusters: Literal["auto", "off"] | int = "auto",
) -> CyclePlan:
    """Plan one cycle from the base station's mission state.

    Parameters
    ----------
    state
        The base station's map, frontiers and robots.
    solver
        ``highs`` or ``cbc``.
    time_limit
        Bounds each solver call (a plan is still returned, with status
        ``time_limit``, or a heuristic one).
    clusters
        ``"off"``: one problem per phase on the whole network; ``"auto"``:
        split the map (:mod:`planner.clustering`) when that problem would be
        too large; a number N: about N clusters.  A clustered phase whose
        patched plan fails the checker is planned unclustered instead (see
        ``notes``).

    Raises
    ------
    InvalidInput
        For a ``clusters`` value other than ``"auto"``, ``"off"`` or a whole number >= 1.
    """
    # networkx and the clustering load only where cycles are planned (robots read plans, they do not make them)
    from planner.clustering import PatchError, choose_clustering, plan_post, plan_pre


    began = time.perf_counter()
    layout = choose_clustering(state, clusters)
    notes: list[str] = []
    pre_tally, post_tally = _Tally(), _Tally()
    pre_marks: dict[int, int] | None = None
    post_marks: dict[int, int] | None = None

    def local(tally: _Tally) -> Callable[..., Plan]:
        def run(problem: Problem, home: str | None = None, start: Plan | None = None) -> Plan:
            return _solve(problem, solver, time_limit, home=home, start=start, tally=tally)

        return run

    pre: Problem | None = None
    if layout is not None:
        try:
            patch = plan_pre(state, layout, local(pre_tally))
            pre, pre_plan, pre_marks = patch.problem, patch.plan, patch.marks
            notes += patch.notes
        except (CavexError, PatchError) as exc:
            notes.append(f"clustered pre-exploration failed, planned unclustered: {exc}")
    if pre is None:
        pre, pre_plan = _whole_pre(state, solver, time_limit, pre_tally)
    explorers = assign_explorers(pre, pre_plan, state.exploration_steps)
    post = post_problem(state, pre, pre_plan, explorers)
    post_plan: Plan | None = None
    if explorers and state.homeward:
        post_plan = homeward_plan(post, [a.robot for a in explorers], state.base_robot)
    elif explorers:
        if layout is not None:
            try:
                patch = plan_post(state, layout, post, [a.robot for a in explorers], local(post_tally))
                post, post_plan, post_marks = patch.problem, patch.plan, patch.marks
            except (CavexError, PatchError) as exc:
                notes.append(f"clustered post-exploration failed, planned unclustered: {exc}")
        if post_plan is None:
            post_plan = _solve(post, solver, time_limit, home=state.base.at, tally=post_tally)
    timing, rows, explorers = _timings(state, layout, pre_plan, pre_marks, post_plan, post_marks, explorers)
    return CyclePlan(
        name=state.name,
        cycle=state.cycle,
        base_robot=state.base_robot,
        pre=Phase(problem=pre, plan=pre_plan),
        exploration=explorers,
        post=Phase(problem=post, plan=post_plan),
        timing=timing,
        planning_seconds=round(time.perf_counter() - began, 4),
        clusters=1 if layout is None else layout.count,
        cluster_timing=rows,
        pre_stats=pre_tally.stats(),
        post_stats=post_tally.stats(),
        notes=notes,
        homeward=state.homeward and post_plan is not None,
        courier_after=state.courier_after if state.homeward and post_plan is not None else None,
    )


def check_cycle(cycle: CyclePlan) -> list[str]:
    """Every rule broken by either phase's plan, as printable lines (empty: both valid)."""
    out = []
    for name, phase in (("pre", cycle.pre), ("post", cycle.post)):
        if phase.plan is None:
            continue
        report = check_plan(phase.problem, phase.plan)
        out += [f"{name}: {v}" for v in report.violations]
    return out


def initial_state(network: Network, base_location: str, robots: int, name: str = "mission", **options: Any) -> MissionState:
    """The state at the start of a mission: everyone at the base, only the base location known."""
    if base_location not in network.ids:
        raise InvalidInput("mission state", [FieldError("base", f"unknown location {base_location!r}")])
    team = [StateRobot(id="base", at=base_location, static=True, explorer=False)]
    team += [StateRobot(id=f"r{i}", at=base_location) for i in range(1, robots + 1)]
    return MissionState(name=name, network=network, base_robot="base", robots=team, **options)

