"""The cycle's file formats: what the base station knows (``cavex-state/1``) and a cycle plan (``cavex-cycle/1``).

How a cycle plan is made is :mod:`planner.cycle`; how it is executed,
:mod:`planner.schedule`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from cavex import defaults
from cavex.errors import FieldError
from planner.check import holdings
from planner.network import Network
from planner.plan import Plan
from planner.problem import MASTER, Collision, Problem, team_errors
from planner.validation import ID_PATTERN, Strict, raise_if

__all__ = [
    "Assignment",
    "ClusterTiming",
    "CyclePlan",
    "MissionState",
    "Phase",
    "PhaseStats",
    "StateFrontier",
    "StateRobot",
    "Timing",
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
    exploration_steps: int = Field(default=defaults.EXPLORATION_STEPS, ge=0)
    """Steps each explorer spends beyond its frontier, out and back."""
    max_horizon: int = Field(default=24, ge=1)
    """Longest pre- or post-exploration horizon the planner will pose."""
    homeward: bool = False
    """Plan the cycle homeward: no post-exploration problem is solved; each robot drives home once its part is done
    (:func:`planner.phases.homeward_plan`)."""
    courier_after: int | None = Field(default=None, ge=0)
    """In a homeward cycle: after how many steps of its walk an explorer with nothing open for it carries home what
    it knows instead of following its teammates (:class:`executive.robot.exploration.Explorer`); None: it follows."""

    @model_validator(mode="after")
    def _check(self) -> MissionState:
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
    homeward: bool = False
    """Each robot follows the post plan (:func:`planner.phases.homeward_plan`) as soon as its own part of the cycle is
    done, not at the cycle step the timing gives (the latest): :class:`planner.schedule.CycleSchedule`."""
    courier_after: int | None = Field(default=None, ge=0)
    """The state's :attr:`MissionState.courier_after`, for every explorer of a homeward cycle; None otherwise."""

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
