"""What a simulated mission did, step by step: its trace, per-cycle records and progress reports.

:class:`MissionTrace` is what animations, timelines and experiments read
(positions per step, messages, the base station's map as it grew, phases);
:class:`CycleRecord` is one cycle beyond its plan summary;
:class:`MissionProgress` is what a progress display is told after each cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

from sim.world import World

__all__ = ["BASE_ROBOT", "CycleRecord", "MissionProgress", "MissionTrace", "StepPaths", "robot_ids"]

BASE_ROBOT = "base"
"""Robot id of the base station."""


@dataclass(frozen=True)
class MissionProgress:
    """Where a running mission stands, for progress displays."""

    cycle: int
    known: int
    total: int
    frontiers: int
    step: int
    note: str = ""


@dataclass
class CycleRecord:
    """What one cycle did, beyond its :class:`PlanSummary`."""

    cycle: int
    start: int
    """Mission step at which the cycle began."""
    length: int
    """Its steps (``timing.post_end``; a homeward cycle's until its last robot was home)."""
    pre: int
    exploration: int
    post: int
    """Steps of each phase; with clusters the phases overlap and add up to more than ``length``."""
    explorers: int
    plan_moves: int
    """Moves in the cycle's pre- and post-exploration plans (all robots)."""
    exploration_moves: int
    ext_com: int
    int_com: int
    planning_seconds: float
    known_after: int
    frontiers_after: int
    walks: dict[str, int] = field(default_factory=dict)
    """A homeward cycle's walks: each explorer's steps until it was back at its frontier for good."""


class StepPaths:
    """What every executed trace knows of its ``positions`` (robot -> location at each step): its length, the moves."""

    positions: dict[str, list[str]]

    @property
    def length(self) -> int:
        """The last step of the trace."""
        return len(next(iter(self.positions.values()))) - 1

    def moves(self, robot: str) -> int:
        """Mobility moves robot ``robot`` made in the trace (waiting is not a move)."""
        return sum(1 for a, b in pairwise(self.positions[robot]) if a != b)


@dataclass
class MissionTrace(StepPaths):
    """The executed mission, step by step: for animations and experiments.

    ``positions[r][t]`` is robot r's location at mission step t;
    ``messages`` are ``(t, sender, receiver, info)``; ``known`` holds the base
    station's map (locations, mobility arcs) each time it changed, from the
    step it changed; ``phases`` are ``(cycle, name, start, end)``.
    """

    world: World
    robots: list[str]
    positions: dict[str, list[str]]
    messages: list[tuple[int, str, str, str]] = field(default_factory=list)
    known: list[tuple[int, frozenset[str], frozenset[tuple[str, str]]]] = field(default_factory=list)
    phases: list[tuple[int, str, int, int]] = field(default_factory=list)
    cycles: list[CycleRecord] = field(default_factory=list)
    sightings: dict[str, int] = field(default_factory=dict)
    """Location -> the step some robot first saw it (for data latency, :mod:`sim.sightings`)."""
    arrivals: dict[str, int] = field(default_factory=dict)
    """Location -> the step it reached the base station's map."""
    exploring: set[tuple[str, int]] = field(default_factory=set)
    """(robot, step): inside its Algorithm 1 walk, until the walk is back at its frontier for good."""
    awaiting: set[tuple[str, int]] = field(default_factory=set)
    """(robot, step): without the plan it is to follow (not reached by ``m`` yet)."""
    plan_waits: list[tuple[int, float]] = field(default_factory=list)
    """(step, seconds): at the start of that step the team waited that long for a plan to be solved."""

    def activity(self) -> dict[str, list[str]]:
        """Every mobile robot's activity per step (:mod:`sim.activity`)."""
        from sim.activity import classify

        talking = {(r, t) for t, s, q, _ in self.messages for r in (s, q)}
        return classify(self.positions, self.world.base, [r for r in self.robots if r != BASE_ROBOT],
                        exploring=self.exploring, awaiting=self.awaiting, talking=talking)



def robot_ids(robots: int) -> list[str]:
    """The mobile robots' ids: ``r1`` .. ``rN``."""
    return [f"r{i}" for i in range(1, robots + 1)]
