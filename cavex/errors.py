"""The one exception tree of cavex.

Every error cavex raises on purpose derives from :class:`CavexError`, so a
caller can catch them all, and the command line can turn each into a clear
message and an exit status instead of a traceback::

    CavexError
    ├── InvalidInput ............ a file or value breaks its format (exit 2)
    │   └── UnknownRobot ........ a robot id that the mission does not know
    ├── InvalidPlan ............. a plan breaks a rule of spec section 3 (exit 1)
    ├── InfeasibleProblem ....... no valid plan exists for the horizon tried (exit 3)
    ├── SolverError ............. the MILP solver failed or found no plan in time (exit 4)
    ├── ExecutiveError .......... a robot's engine cannot run its mission
    │   ├── BodyFailure ......... the robot's body failed; the robot leaves the mission (exit 5)
    │   │   └── Ros2BodyError ... nav2 refused or dropped a goal, or a ROS 2 robot's odometry stopped
    │   ├── UnknownOperation .... a diagram names an operation nobody registered (exit 2)
    │   ├── MissingTask ......... a diagram lacks a task the mission needs (exit 2)
    │   ├── CheckpointError ..... a checkpoint cannot be written, or none on disk is good
    │   ├── NotHeld ............. a robot was asked for information it does not hold
    │   └── WorldRefused ........ the simulated world refused a robot's move or sensing
    ├── TransportError .......... a message could not be sent or understood
    │   ├── DecodeError ......... bytes on the wire are not a valid message
    │   └── Rejected ............ a message that fails authentication
    ├── InterfaceError .......... a ROS 2 interface definition or value that cannot be read
    └── BrowserError ............ headless Chromium could not start, or a page did not do what was waited for

Every class of the tree is defined here and nowhere else (``tests/test_layers.py``).

Control-flow signals stay outside the tree, because they are not failures and
never reach a user: :class:`executive.workflow.registry.BpmnError` (a handler leaves its
task through an error boundary) and :class:`planner.clustering.PatchError` (a
clustered plan is replaced by an unclustered one).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

__all__ = [
    "BodyFailure",
    "BrowserError",
    "CavexError",
    "CheckpointError",
    "DecodeError",
    "ExecutiveError",
    "FieldError",
    "InfeasibleProblem",
    "InterfaceError",
    "InvalidInput",
    "InvalidPlan",
    "MissingTask",
    "NotHeld",
    "Rejected",
    "Ros2BodyError",
    "SolverError",
    "Stamped",
    "TransportError",
    "UnknownOperation",
    "UnknownRobot",
    "Violation",
    "WorldRefused",
]


class CavexError(Exception):
    """Base class of every error cavex raises on purpose."""

    exit_code: int = 1

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the same class, message and fields, whatever its ``__init__`` takes.

        A mission run in a worker process (``cavex compare -j``, Dask) raises
        its error in the caller intact; the default pickling calls the class
        with the message alone, which most of the tree does not accept.
        """
        return _rebuilt, (type(self), self.args, dict(self.__dict__))


def _rebuilt(cls: type[CavexError], args: tuple[Any, ...], fields: dict[str, Any]) -> CavexError:
    """A pickled error back (:meth:`CavexError.__reduce__`), without calling its ``__init__``."""
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(fields)
    return error


@dataclass(frozen=True)
class FieldError:
    """One thing wrong with an input: where (``robots[2].start``) and what."""

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class InvalidInput(CavexError):
    """A file or value breaks its format; lists every field that is wrong."""

    exit_code = 2

    def __init__(self, source: str, errors: Sequence[FieldError] | str) -> None:
        if isinstance(errors, str):
            errors = [FieldError("", errors)]
        self.source = source
        self.errors = list(errors)
        lines = "\n".join(f"  {e}" for e in self.errors)
        super().__init__(f"{source}: invalid input\n{lines}")


class UnknownRobot(InvalidInput):
    """A robot id that the problem, plan or mission does not know."""

    def __init__(self, robot: str, known: Iterable[str], source: str = "robot") -> None:
        self.robot = robot
        known = sorted(known)
        super().__init__(source, [FieldError("id", f"unknown robot {robot!r}; known robots: {', '.join(known)}")])


@dataclass(frozen=True)
class Violation:
    """One broken rule of spec section 3, with where and who."""

    rule: int
    message: str
    t: int | None = None
    robots: tuple[str, ...] = ()
    locations: tuple[str, ...] = ()

    def __str__(self) -> str:
        parts = [f"rule {self.rule}"]
        if self.t is not None:
            parts.append(f"t={self.t}")
        if self.robots:
            parts.append("robots " + ",".join(self.robots))
        if self.locations:
            parts.append("locations " + ",".join(self.locations))
        return f"{' '.join(parts)}: {self.message}"


class InvalidPlan(CavexError):
    """A plan breaks one or more rules of spec section 3."""

    exit_code = 1

    def __init__(self, violations: Sequence[Violation]) -> None:
        self.violations = list(violations)
        super().__init__("invalid plan:\n" + "\n".join(f"  {v}" for v in self.violations))


class InfeasibleProblem(CavexError):
    """No valid plan exists for the problem at the horizon(s) tried."""

    exit_code = 3

    def __init__(self, problem: str, horizon: int | str, reason: str = "") -> None:
        self.problem = problem
        self.horizon = horizon
        msg = f"problem {problem!r} is infeasible at horizon {horizon}"
        super().__init__(msg + (f": {reason}" if reason else ""))


class SolverError(CavexError):
    """The MILP solver failed, or stopped at its time limit without any plan."""

    exit_code = 4


class ExecutiveError(CavexError):
    """A robot's mission executive cannot run."""


class BodyFailure(ExecutiveError):
    """The robot's body failed: a goal refused or abandoned, a robot that stopped telling where it is.

    The robot's diagram leaves the task through its ``BODY_FAILED`` error
    boundary, the robot process ends with exit status 5, and ``cavex run``
    carries on without it, as without a lost robot.
    """

    exit_code = 5


class UnknownOperation(ExecutiveError):
    """A BPMN service task names an operation that no handler is registered for."""

    exit_code = 2

    def __init__(self, operation: str, element: str, known: Iterable[str], source: str | None = None) -> None:
        self.operation = operation
        self.element = element
        self.known = sorted(known)
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(
            f"{where}service task {element!r} names unknown operation {operation!r}; "
            f"known operations: {', '.join(self.known)}"
        )


class MissingTask(ExecutiveError):
    """A diagram has no service task for operations the mission needs; names each and where the shipped diagram has it."""

    exit_code = 2

    def __init__(self, source: str, missing: Mapping[str, str], needed: Iterable[str]) -> None:
        self.source = source
        self.missing = dict(missing)
        self.needed = sorted(needed)
        lines = "\n".join(
            f"  operation {op!r}" + (f" (the shipped robot diagram calls it from {element})" if element else "")
            for op, element in sorted(self.missing.items())
        )
        super().__init__(
            f"{source}: no service task calls an operation the mission needs\n{lines}\n"
            f"  a mission's diagram calls every one of: {', '.join(self.needed)}"
        )


class CheckpointError(ExecutiveError):
    """A robot's checkpoint cannot be written, or is corrupt; names the file and the reason."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class TransportError(CavexError):
    """A message could not be sent, received or understood."""


class DecodeError(TransportError):
    """Bytes received on the wire are not a valid cavex message."""


class NotHeld(ExecutiveError):
    """A robot was asked for information it does not hold."""

    def __init__(self, owner: str, label: str, held: Iterable[str]) -> None:
        self.owner = owner
        self.label = label
        held = sorted(held)
        super().__init__(f"robot {owner!r} does not hold {label!r}; it holds: {', '.join(held) or 'nothing'}")


class WorldRefused(ExecutiveError):
    """The world refused a robot's request (a move along a non-edge, sensing while moving, ...)."""

    def __init__(self, robot: str, operation: str, reason: str) -> None:
        self.robot = robot
        self.operation = operation
        self.reason = reason
        super().__init__(f"world refused {operation} of robot {robot!r}: {reason}")


class Stamped(Protocol):
    """What names a message in an error: its sender, number and kind (every wire message has them)."""

    @property
    def sender(self) -> str: ...

    @property
    def seq(self) -> int: ...

    @property
    def kind(self) -> str: ...


class Rejected(TransportError):
    """A received message that is not accepted: ``reason`` is one of :data:`executive.comm.auth.REASONS`."""

    def __init__(self, reason: str, msg: Stamped, detail: str) -> None:
        self.reason = reason
        self.sender = msg.sender
        self.seq = msg.seq
        self.kind = msg.kind
        self.detail = detail
        super().__init__(f"{reason}: {msg.kind} #{msg.seq} from {msg.sender!r}: {detail}")


class InterfaceError(CavexError):
    """A ROS 2 interface definition that cannot be read, or a value that does not fit its type."""


class BrowserError(CavexError):
    """Chromium could not be started, or a page did not do what was waited for."""


class Ros2BodyError(BodyFailure):
    """A goal nav2 rejected, aborted or did not finish, or a robot whose odometry stopped."""

    def __init__(self, robot: str, goal: str | None, status: str, detail: str = "") -> None:
        self.robot, self.goal, self.status = robot, goal, status
        what = f"goal to {goal!r}" if goal is not None else "position"
        super().__init__(f"ros2 robot {robot!r}: {what} {status}" + (f": {detail}" if detail else ""))
