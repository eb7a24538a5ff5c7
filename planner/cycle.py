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
from typing import TYPE_CHECKING, Literal

from pydantic import Field, model_validator

from cavex.errors import CavexError, FieldError, InvalidInput, SolverError
from planner.check import check_plan, holdings
from planner.network import Network
from planner.plan import Plan
from planner.problem import MASTER, Collision, Connectivity, Frontier, Problem, Robot, team_errors
from planner.validation import ID_PATTERN, Strict, load_model, raise_if

if TYPE_CHECKING:
    from planner.clustering import Clustering

__all__ = [
    "StateRobot",
    "StateFrontier",
    "MissionState",
    "Phase",
    "Assignment",
    "Timing",
    "ClusterTiming",
    "PhaseStats",
    "CyclePlan",
    "plan_cycle",
    "check_cycle",
    "pre_problem",
    "post_problem",
    "load_state",
    "load_cycle",
]


class StateRobot(Strict):
    """A robot as the base station knows it: where it is and what it can do."""

    id: str = Field(pattern=ID_PATTERN)
    at: str = Field(pattern=ID_PATTERN)
    static: bool = False
    explorer: bool | None = None


class StateFrontier(Strict):
    """A frontier of the known map, with the reward model of spec section 1."""

    location: str = Field(pattern=ID_PATTERN)
    reward: float = Field(default=100.0, ge=0)
    decay: float = Field(default=0.4, gt=0, le=1)


class MissionState(Strict):
    """What the base station knows at the start of a cycle (``cavex-state/1``)."""

    format: Literal["cavex-state/1"] = "cavex-state/1"
    name: str = "mission"
    cycle: int = Field(default=1, ge=1)
    network: Network
    base_robot: str = Field(pattern=ID_PATTERN)
    robots: list[StateRobot] = Field(min_length=1)
    frontiers: list[StateFrontier] = Field(default_factory=list)
    collision: Collision | None = None
    exploration_steps: int = Field(default=10, ge=0)
    """Steps each explorer spends beyond its frontier, out and back."""
    max_horizon: int = Field(default=24, ge=1)
    """Longest pre- or post-exploration horizon the planner will pose."""

    @model_validator(mode="after")
    def _check(self) -> "MissionState":
        locs = set(self.network.ids)
        errors, ids = team_errors(self.robots, locs, "at")
        if self.base_robot not in ids:
            errors.append(FieldError("base_robot", f"unknown robot {self.base_robot!r}"))
        for i, f in enumerate(self.frontiers):
            if f.location not in locs:
                errors.append(FieldError(f"frontiers[{i}].location", f"unknown location {f.location!r}"))
        raise_if(errors)
        return self

    @property
    def base(self) -> StateRobot:
        """The base station."""
        return next(r for r in self.robots if r.id == self.base_robot)


class Phase(Strict):
    """One phase's problem and plan (spec forms); ``plan`` is None when there is nothing to do."""

    problem: Problem
    plan: Plan | None = None


class Assignment(Strict):
    """A robot sent to explore beyond a frontier."""

    robot: str
    frontier: str
    index: int = Field(ge=0)
    start: int = Field(ge=0)
    """Cycle step at which it starts exploring (its cluster's end of pre-exploration)."""
    steps: int = Field(ge=0)
    """Exploration budget in steps, out and back to the frontier."""
    rejoin: int = Field(default=0, ge=0)
    """Post-plan step at which it rejoins the post plan (cycle step ``start + steps``)."""


class Timing(Strict):
    """When each phase runs, in steps from the cycle's start (the span over all clusters)."""

    pre_start: int = 0
    pre_end: int
    exploration_start: int
    exploration_end: int
    post_start: int
    """Cycle step of post-plan step 0."""
    post_end: int


class ClusterTiming(Strict):
    """One cluster's clock within the cycle (cycle steps unless said otherwise).

    Its robots are those standing in the cluster at the end of the pre plan.
    They are done with the pre plan at ``pre_end``, explore (if assigned)
    ``exploration_steps`` steps from there, and rejoin the post plan at
    post-plan step ``post_plan_step``, which is cycle step ``post_start``.
    Pre-exploration starts at cycle step 0 and post-exploration ends at
    ``post_end`` for every cluster.
    """

    cluster: int = Field(ge=0)
    entry: str
    """The cluster's location nearest the base station."""
    parent: int | None = None
    locations: list[str] = Field(default_factory=list)
    robots: list[str] = Field(default_factory=list)
    idle: bool = False
    """No frontier in it or beyond it."""
    pre_start: int = 0
    pre_end: int = Field(ge=0)
    exploration_start: int = Field(ge=0)
    exploration_steps: int = Field(ge=0)
    post_start: int = Field(ge=0)
    post_plan_step: int = Field(ge=0)
    post_end: int = Field(ge=0)


class PhaseStats(Strict):
    """What planning one phase took: local problems solved, their MILP sizes, time, worst status."""

    problems: int = 0
    variables: int = 0
    """Variables over all the phase's MILPs."""
    max_variables: int = 0
    """Variables of its largest MILP."""
    seconds: float = 0.0
    """Time spent building and solving MILPs."""
    status: str = "none"
    """``optimal`` when every MILP was solved to optimality; otherwise the worst status seen."""


class CyclePlan(Strict):
    """The plan of one mission cycle (``cavex-cycle/1``); see the module docstring for how to run it."""

    format: Literal["cavex-cycle/1"] = "cavex-cycle/1"
    name: str
    cycle: int
    base_robot: str
    pre: Phase
    exploration: list[Assignment]
    post: Phase
    timing: Timing
    planning_seconds: float = 0.0
    clusters: int = 1
    cluster_timing: list[ClusterTiming] = Field(default_factory=list)
    pre_stats: PhaseStats = Field(default_factory=PhaseStats)
    post_stats: PhaseStats = Field(default_factory=PhaseStats)
    notes: list[str] = Field(default_factory=list)
    """What the planner had to work around (fallbacks, robots it could not reach)."""

    def explorer(self, robot: str) -> Assignment | None:
        """The robot's exploration assignment, if any."""
        return next((a for a in self.exploration if a.robot == robot), None)

    def holds_plan(self) -> set[str]:
        """Robots that hold ``m`` at the end of pre-exploration."""
        if self.pre.plan is None:
            return {self.base_robot}
        H = holdings(self.pre.problem, self.pre.plan)
        return {r for r, labels in H[-1].items() if MASTER in labels}

    def cluster_of(self, robot: str) -> ClusterTiming | None:
        """The timing of the cluster the robot belongs to."""
        return next((c for c in self.cluster_timing if robot in c.robots), None)

    @property
    def objective(self) -> float:
        """Both phases' objectives together."""
        return sum(p.plan.objective for p in (self.pre, self.post) if p.plan is not None)


def load_state(path: str) -> MissionState:
    """Read a ``cavex-state/1`` file (errors name the file and field)."""
    return load_model(MissionState, path)


def load_cycle(path: str) -> CyclePlan:
    """Read a ``cavex-cycle/1`` file (errors name the file and field)."""
    return load_model(CyclePlan, path)


# ---------------------------------------------------------------------- planning
def _robots(state: MissionState) -> list[Robot]:
    out = []
    for r in state.robots:
        static = r.static or r.id == state.base_robot
        explorer = r.explorer if r.explorer is not None else not static
        if r.id == state.base_robot:
            explorer = False
        out.append(Robot(id=r.id, start=r.at, static=static, explorer=explorer))
    return out


def _pre_horizon(state: MissionState, robots: list[Robot]) -> int:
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
        robots=_robots(state),
        masters=[state.base_robot],
        frontiers=[Frontier(location=f.location, reward=f.reward, decay=f.decay) for f in state.frontiers],
        collision=state.collision,
        horizon=horizon,
    )


def _assign(problem: Problem, plan: Plan, steps: int) -> list[Assignment]:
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
    import networkx as nx

    home = nx.single_source_shortest_path_length(state.network.mobility.reverse(copy=False), state.base.at)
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
            start = fixed.solve(solver=solver, time_limit=time_limit)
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
    robots = _robots(state)
    T1 = _pre_horizon(state, robots)
    pre = pre_problem(state, T1)
    pre_plan = _solve(pre, solver, time_limit, tally=tally)
    # Robots that should explore but could not reach a frontier with m in time: give them longer.
    while not _assign(pre, pre_plan, 0) and state.frontiers and T1 < state.max_horizon:
        T1 = min(state.max_horizon, T1 + 2)
        pre = pre_problem(state, T1)
        pre_plan = _solve(pre, solver, time_limit, tally=tally)
    return pre, pre_plan


def _timings(
    state: MissionState,
    layout: "Clustering | None",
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

        def owner(_loc: str) -> int:
            return 0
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
    from planner.clustering import choose_clustering, plan_post, plan_pre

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
        except CavexError as exc:
            notes.append(f"clustered pre-exploration failed, planned unclustered: {exc}")
    if pre is None:
        pre, pre_plan = _whole_pre(state, solver, time_limit, pre_tally)
    explorers = _assign(pre, pre_plan, state.exploration_steps)
    post = post_problem(state, pre, pre_plan, explorers)
    post_plan: Plan | None = None
    if explorers:
        if layout is not None:
            try:
                patch = plan_post(state, layout, post, [a.robot for a in explorers], local(post_tally))
                post, post_plan, post_marks = patch.problem, patch.plan, patch.marks
            except CavexError as exc:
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


def initial_state(network: Network, base_location: str, robots: int, name: str = "mission", **options) -> MissionState:
    """The state at the start of a mission: everyone at the base, only the base location known."""
    if base_location not in network.ids:
        raise InvalidInput("mission state", [FieldError("base", f"unknown location {base_location!r}")])
    team = [StateRobot(id="base", at=base_location, static=True, explorer=False)]
    team += [StateRobot(id=f"r{i}", at=base_location) for i in range(1, robots + 1)]
    return MissionState(name=name, network=network, base_robot="base", robots=team, **options)

