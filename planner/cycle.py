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
"""

from __future__ import annotations

import time
from typing import Literal

from pydantic import Field, model_validator

from cavex.errors import FieldError, InvalidInput, SolverError
from planner.check import check_plan, holdings
from planner.heuristics import mule_trajectories
from planner.milp import build_model
from planner.network import Network
from planner.plan import Plan
from planner.problem import MASTER, Collision, Connectivity, Frontier, Problem, Robot
from planner.validation import ID_PATTERN, Strict, load_model, raise_if

__all__ = [
    "StateRobot",
    "StateFrontier",
    "MissionState",
    "Phase",
    "Assignment",
    "Timing",
    "CyclePlan",
    "plan_cycle",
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
        errors: list[FieldError] = []
        locs = set(self.network.ids)
        ids: set[str] = set()
        for i, r in enumerate(self.robots):
            if r.id in ids:
                errors.append(FieldError(f"robots[{i}].id", f"duplicate robot id {r.id!r}"))
            ids.add(r.id)
            if r.at not in locs:
                errors.append(FieldError(f"robots[{i}].at", f"unknown location {r.at!r}"))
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
    """Cycle step at which it starts exploring (the end of pre-exploration)."""
    steps: int = Field(ge=0)
    """Exploration budget in steps, out and back to the frontier."""


class Timing(Strict):
    """When each phase runs, in steps from the cycle's start."""

    pre_start: int = 0
    pre_end: int
    exploration_start: int
    exploration_end: int
    post_start: int
    post_end: int


class CyclePlan(Strict):
    """The plan of one mission cycle (``cavex-cycle/1``)."""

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

    def explorer(self, robot: str) -> Assignment | None:
        """The robot's exploration assignment, if any."""
        return next((a for a in self.exploration if a.robot == robot), None)

    def holds_plan(self) -> set[str]:
        """Robots that hold ``m`` at the end of pre-exploration."""
        if self.pre.plan is None:
            return {self.base_robot}
        H = holdings(self.pre.problem, self.pre.plan)
        return {r for r, labels in H[-1].items() if MASTER in labels}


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
    hops = state.network.hops
    base_at = state.base.at
    need = [a.robot for a in explorers]
    horizon = max((hops[a.frontier].get(base_at, 0) for a in explorers), default=0)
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


def _solve(problem: Problem, solver: str, time_limit: float | None, home: str | None = None) -> Plan:
    """The MILP with a time limit.

    With ``home`` (post-exploration) robots only move toward the base station,
    and the search starts from (and falls back on) data-mule trajectories.
    """
    start: Plan | None = None
    if home is not None:
        traj = mule_trajectories(problem)
        if traj is not None:
            fixed = build_model(problem)
            fixed.fix_trajectories(traj)
            start = fixed.solve(solver=solver, time_limit=time_limit)
            start = start.model_copy(update={"solver": start.solver.model_copy(update={"status": "heuristic"})})
    try:
        plan = build_model(problem, homeward=home).solve(solver=solver, time_limit=time_limit, start=start)
    except SolverError:
        if start is not None:
            return start
        raise
    if start is not None and start.objective > plan.objective + 1e-9:
        return start
    return plan


def plan_cycle(
    state: MissionState,
    solver: str = "highs",
    time_limit: float | None = 30.0,
    clusters: Literal["auto", "off"] | int = "auto",
) -> CyclePlan:
    """Plan one cycle from the base station's mission state.

    ``time_limit`` bounds each solver call (a plan is still returned, with
    status ``time_limit``); ``clusters`` is accepted for the clustered planner.
    """
    began = time.perf_counter()
    robots = _robots(state)
    T1 = _pre_horizon(state, robots)
    pre = pre_problem(state, T1)
    pre_plan = _solve(pre, solver, time_limit)
    explorers = _assign(pre, pre_plan, state.exploration_steps)
    # Robots that should explore but could not reach a frontier with m in time: give them longer.
    while not explorers and state.frontiers and T1 < state.max_horizon:
        T1 = min(state.max_horizon, T1 + 2)
        pre = pre_problem(state, T1)
        pre_plan = _solve(pre, solver, time_limit)
        explorers = _assign(pre, pre_plan, state.exploration_steps)
    post = post_problem(state, pre, pre_plan, explorers)
    post_plan: Plan | None = None
    if explorers:
        post_plan = _solve(post, solver, time_limit, home=state.base.at)
    E = state.exploration_steps if explorers else 0
    timing = Timing(
        pre_end=T1,
        exploration_start=T1,
        exploration_end=T1 + E,
        post_start=T1 + E,
        post_end=T1 + E + (post.horizon if explorers else 0),
    )
    return CyclePlan(
        name=state.name,
        cycle=state.cycle,
        base_robot=state.base_robot,
        pre=Phase(problem=pre, plan=pre_plan),
        exploration=explorers,
        post=Phase(problem=post, plan=post_plan),
        timing=timing,
        planning_seconds=round(time.perf_counter() - began, 4),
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

