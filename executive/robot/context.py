"""What an operation (a service task's handler) may read of its robot and ask of it: the context it is given.

Each handler of a :class:`~executive.workflow.registry.Registry` is called
with the robot's runtime as its first argument. It is typed against one of
the two protocols here, not against :class:`~executive.robot.runtime.RobotRuntime`,
so the type checker holds every handler to what it declares it uses:

:class:`TaskContext`
    what a user's own operation gets (``examples/battery``): who and where the
    robot is, its log and clock, the map's way home, a move of its own off the
    plan. This is the stable surface for plugins; everything else of the
    runtime is internal and may change.
:class:`MissionContext`
    what the mission's own operations (:mod:`executive.robot.operations`) use
    besides: the cycle's plan and schedule, its messages, the regroup after a
    loss; the driver's moves and, at the base station, the planning, each
    through a narrow view of its component (:class:`Moves`, :class:`Planning`).
    Vigil's rules (:mod:`executive.robot.vigil`) read none of it: they read a
    :class:`~executive.robot.vigil.Sight` the runtime makes, and an operation
    that needs one of them asks the component that applies it.

``RobotRuntime`` is both (checked by mypy here, :func:`_runtime_is_both`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from executive.comm.protocol import Courier
    from executive.comm.store import InformationStore
    from executive.robot.body import Body
    from executive.robot.jobs import ExplorationJob
    from executive.robot.runtime import RobotConfig, RobotRuntime
    from executive.robot.vigil import Vigil
    from planner.schedule import CycleSchedule

__all__ = ["MissionContext", "Moves", "Planning", "TaskContext"]


class TaskContext(Protocol):
    """What a user's operation may read of its robot and ask of it (the module docstring)."""

    robot: str
    """This robot's id."""
    is_base: bool
    """Whether it is the base station (static, it plans)."""
    cycle: int
    """The mission cycle it is in."""
    k: int
    """The step of the cycle's plan it is at."""
    mission_over: bool
    body: Body
    """The robot's body: ``position()``, ``sense()``, ``move()`` (:mod:`executive.robot.body`)."""
    lock: threading.RLock
    """Held while an operation changes what the runtime's threads read."""
    clock: Callable[[], float]
    """The runtime's monotonic clock, in seconds."""

    @property
    def moves(self) -> int:
        """Moves driven so far."""
        ...

    @property
    def config(self) -> RobotConfig: ...

    def event(self, kind: str, **fields: Any) -> None:
        """One line of the robot's event log."""
        ...

    def home(self) -> str:
        """The base location."""
        ...

    def way_home(self) -> list[str] | None:
        """A shortest way home over the map this robot knows (None: none known)."""
        ...

    def next_hop_home(self) -> str | None:
        """The next location on that way (None: at home, or no way known)."""
        ...

    def start_own_move(self, to: str) -> None:
        """Drive one move off the plan; the host completes the task's ``Pending(kind="move")`` once it is made."""
        ...


class Moves(Protocol):
    """What the mission's operations ask of the robot's driver (:class:`~executive.robot.driving.Driver`)."""

    @property
    def explorer(self) -> ExplorationJob | None:
        """The exploration walk under way, or None."""
        ...

    @property
    def home_walk(self) -> threading.Thread | None:
        """The drive home of the robot's own (a thread), or None."""
        ...

    def start_move(self, to: str, origin: str) -> None: ...

    def start_exploring(self, job: ExplorationJob) -> None: ...


class Planning(Protocol):
    """What the mission's operations ask of the base station's planning (:class:`~executive.robot.planning.BasePlanning`)."""

    def plan(self) -> dict[str, Any]: ...

    def absorb(self) -> None: ...

    def regrouped(self) -> bool: ...

    def regroup_end(self) -> int: ...

    def walks_told(self) -> CycleSchedule: ...

    def finish(self) -> bool: ...

    def left_out(self, schedule: CycleSchedule) -> bool: ...


class MissionContext(TaskContext, Protocol):
    """What the mission's own operations use besides (:mod:`executive.robot.operations`).

    The cycle's plan, step and messages, the regroup after a loss; the driver's
    moves (:class:`Moves`) and the base station's planning (:class:`Planning`)
    as narrow views. Vigil's rules, the checkpoints and the couriers' bookkeeping
    are not in it.
    """

    schedule: CycleSchedule | None
    store: InformationStore | None
    next_start: int
    regroup: bool
    mission_ended: bool
    gave_up: int | None
    handing_home: float | None
    start_checked: tuple[int, int] | None
    unplanned: set[tuple[str, str]]

    @property
    def courier(self) -> Courier | None:
        """The courier of this cycle (a robot home after giving a cycle up hands over through it)."""
        ...

    @property
    def vigil(self) -> Vigil:
        """Vigil's grace and ``lost_after`` (how long a hand-over is tried)."""
        ...

    @property
    def driver(self) -> Moves: ...

    @property
    def planning(self) -> Planning: ...

    def new_cycle(self, cycle: int, start: int) -> None: ...

    def adopt(self, payload: dict[str, Any]) -> None: ...

    def lose(self, robots: set[str], reason: str) -> None: ...

    def global_step(self) -> int: ...

    def record_position(self) -> None: ...

    def begin_exchange(self) -> None: ...


if TYPE_CHECKING:

    def _runtime_is_both(rt: RobotRuntime) -> tuple[TaskContext, MissionContext]:
        """Never called: mypy checks here that the runtime offers all both protocols declare."""
        return rt, rt
