"""The settings of one robot's executive, the same for every robot of a mission: :class:`RobotConfig`.

Each component of a robot's runtime (:mod:`executive.robot.runtime`) reads the
settings it needs from here; the state is each component's own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from cavex import defaults

__all__ = ["RobotConfig"]


@dataclass
class RobotConfig:
    """Settings of one robot's executive (the same for every robot of a mission)."""

    robot: str
    base_robot: str = "base"
    mission: str = "mission"
    step_seconds: float = 0.05
    """Least duration of a plan step (the Action Timer)."""
    resend_interval: float = defaults.RESEND_INTERVAL
    exploration_steps: int = defaults.EXPLORATION_STEPS
    policy: Literal["cavex", "paper"] = defaults.POLICY
    """How the base station sets each cycle's exploration budget (:mod:`executive.robot.policy`)."""
    solver: str = defaults.SOLVER
    time_limit: float = defaults.TIME_LIMIT
    max_cycles: int = defaults.MAX_CYCLES
    clusters: Literal["auto", "off"] | int = "auto"
    poll_seconds: float = 0.005
    team: tuple[str, ...] = ()
    """Every robot of the mission, this one included (whom to watch for signs of life)."""
    lost_after: float = defaults.LOST_AFTER
    """Seconds a teammate stays suspect (silent while the plan expects contact) before it counts as lost."""
    plan_wait_cycles: int = defaults.PLAN_WAIT_CYCLES
    plan_wait_steps: int = defaults.PLAN_WAIT_STEPS
    """A robot waiting for a plan drives home after this many cycles of the planner's time limit plus this many steps."""
    grace_steps: int = defaults.GRACE_STEPS
    grace_seconds: float = defaults.GRACE_SECONDS
    """Silence while the plan expects contact that is not suspicious yet: this many plan steps and seconds."""
    heartbeat_interval: float = 1.0
    """Seconds between position reports broadcast over the radio (heartbeats)."""
    quiet_heartbeat_interval: float = 3.0
    """Seconds between heartbeats while the robot waits for a plan (the heartbeat says it is ``quiet``): nothing it
    reports changes then, and a team of 20 waiting at the base hears a third of the reports (at most
    ``lost_after / 3``, so a teammate still hears it several times before giving it up)."""
    regroup_timeout: float = 120.0
    """Seconds the base station waits for the survivors to come home after a loss."""
