"""What one robot's runtime holds, declared once: its settings (:class:`RobotConfig`) and its state (:class:`RobotState`).

:class:`~executive.robot.runtime.RobotRuntime` is split by concern into classes of their own modules
(cycle and messages in :mod:`executive.robot.runtime`, moves and walks in :mod:`executive.robot.driving`,
checkpoints in :mod:`executive.robot.recovery`, the base station's planning in
:mod:`executive.robot.planning`), all working on the one state declared here; ``RobotRuntime.__init__``
sets every attribute. The declarations only type that state: :class:`RobotState` adds nothing at run time.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TextIO

from cavex import defaults

if TYPE_CHECKING:
    from executive.comm.messages import MessageFactory
    from executive.comm.protocol import Courier
    from executive.comm.store import InformationStore, MapFragment
    from executive.comm.transport import Transport
    from executive.robot.base_station import BaseStation
    from executive.robot.body import Body
    from executive.robot.checkpoint import CheckpointFile
    from executive.robot.jobs import ExplorationJob, MoveJob
    from executive.robot.vigil import Vigil
    from planner.schedule import CycleSchedule

__all__ = ["RobotConfig", "RobotState"]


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
    """Seconds between heartbeats while the robot waits for a plan (:meth:`RobotRuntime.quiet`): nothing it
    reports changes then, and a team of 20 waiting at the base hears a third of the reports (at most
    ``lost_after / 3``, so a teammate still hears it several times before giving it up)."""
    regroup_timeout: float = 120.0
    """Seconds the base station waits for the survivors to come home after a loss."""


class RobotState:
    """The state every part of a robot's runtime reads and changes (types only; see the module docstring)."""

    config: RobotConfig
    robot: str
    is_base: bool
    transport: Transport
    body: Body
    clock: Callable[[], float]
    log_file: TextIO | None
    lock: threading.RLock
    cycle: int
    next_start: int
    """Global step at which the next cycle starts."""
    schedule: CycleSchedule | None
    k: int
    store: InformationStore | None
    courier: Courier | None
    old_couriers: list[tuple[int, int, Courier]]
    seq: int
    factory: MessageFactory | None
    last_message_at: float
    received_plan_at: int | None
    mission_over: bool
    mission_ended: bool
    ended_alone: str | None
    explorer: ExplorationJob | None
    explore_step: int
    move_job: MoveJob | None
    trace: list[dict[str, Any]]
    sent: list[dict[str, Any]]
    collected: list[MapFragment]
    station: BaseStation | None
    checkpoint: CheckpointFile | None
    engine_text: str | None
    restarts: int
    body_failure: str | None
    moves: int
    resent_before: int
    wake: threading.Event
    lost: set[str]
    vigil: Vigil
    handover: Any
    unplanned: set[tuple[str, str]]
    regroup: bool
    absorbed_at: float
    absorbed_start: int
    planned_at: float
    longest_planning: float
    gave_up: int | None
    regroup_since: float | None
    reports: dict[str, tuple[str, int | None, bool, float]]
    base_planning_at: float | None
    last_network: Any
    home_location: str | None
    home_walk: threading.Thread | None
    walk_step: int
    busy_until: int
    handing_home: float | None
    start_checked: tuple[int, int] | None

    if TYPE_CHECKING:  # what one part calls of another (defined in the parts; nothing here at run time)

        def event(self, kind: str, **fields: Any) -> None: ...

        def lose(self, robots: set[str], reason: str) -> None: ...

        def adopt(self, payload: dict[str, Any]) -> None: ...

        def resends(self) -> int: ...

        def own_fragment(self) -> MapFragment: ...

        def reporting(self, work: Callable[[], Any]) -> Any: ...

        def save(self) -> None: ...

        def global_step(self) -> int: ...

        def own_step(self, steps: int = 1) -> int: ...

        def move_steps(self, origin: str, to: str) -> int: ...

        def resume_move(self, to: str, origin: str, step: int) -> None: ...

        def walk_home(self) -> None: ...

        def here(self) -> str: ...

        def walking_home(self) -> bool: ...
