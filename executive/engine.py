"""The mission executive of one robot: a BPMN diagram run by SpiffWorkflow 3.2.

:class:`RobotEngine` loads a diagram (by default ``bpmn/robot.bpmn``, the COPS
robot behaviour), binds each service task to a handler of a
:class:`~executive.registry.Registry`, and runs the workflow when the host asks.
The host owns time and input; the engine never sleeps and never starts threads::

    engine = RobotEngine(registry, ctx, required=MISSION_OPERATIONS, on_event=log.write)
    engine.start({"action_timer": "PT1S", "exploration_timer": "PT30S"})
    while not engine.is_completed():
        for event in engine.pump():          # run what is ready (at most 1000 tasks per call)
            ...                              # e.g. relay "signal" events to other robots
        wake = engine.next_due()             # now, the next timer, or None: wait for input
        wait_for_input_until(wake)           # then feed it:
        # engine.complete(task_id, {...}); engine.fail(task_id, code, msg)
        # engine.send_signal("exploration_over", payload)

Loading checks the diagram against the registry: every service task must name a
registered operation (else :class:`cavex.errors.UnknownOperation`, which lists
the known ones), the operations in ``required`` must be registered, and each
task's parameters must fit its handler's signature (see
:mod:`executive.registry`). A file that is not a valid BPMN diagram (XSD
included) raises :class:`cavex.errors.InvalidInput`.

Events
------
``pump()`` returns, and ``on_event`` receives at once, one dict per thing that
happened, ready for a JSON-lines log. Every dict has ``kind`` and ``time`` (UTC,
ISO 8601); task events add ``task`` (task id), ``element`` (BPMN id), ``name``
(BPMN name) and ``type`` (``ServiceTask``, ``ExclusiveGateway``, ...):

=============  ===============================================================
``started``    a task began (a catch event began waiting)
``pending``    a handler returned Pending; ``operation`` and ``info`` added
``finished``   a task ended; ``outcome`` is ``ok`` or ``error`` (+ ``code``, ``message``)
``cancelled``  a started task was cancelled (interrupting boundary, terminate)
``error``      a task failed with an exception (``message``); pump() raises
``signal``     this workflow threw a signal nothing inside it caught
               (``name``, ``payload``): the host may relay it to other robots
               (``message`` likewise for a BPMN message)
``delivered``  a signal from ``send_signal`` reached a waiting catch event
``completed``  the workflow finished (terminate end event or all paths ended)
=============  ===============================================================

What the engine adds to SpiffWorkflow
-------------------------------------
* Service tasks call registry handlers (:class:`RobotServiceTask`); a
  :class:`~executive.registry.BpmnError` from a handler, or ``fail()`` on a
  pending task, goes to the error boundary of the task (or of an enclosing
  subprocess) whose error code matches.
* An interrupting boundary event that has caught its event wins: its activity
  is not run any more and ``complete()`` on it is ignored, even before the
  boundary event itself has run (SpiffWorkflow would let both paths go on).
* Parallel joins (:class:`RobotParallelGateway`) keep what each branch changed
  instead of letting the last branch's stale copy win, and ignore the task
  instances of earlier iterations of a loop (which would make them fire early).
* Signals sent before anything waits for them wait in a mailbox.

Long missions
-------------
SpiffWorkflow keeps every finished task in its task tree, so a loop (Explore?
... Finished Plan? -> Explore?, and the cycle loop) grows the tree by about 18
tasks per plan step; each task then costs O(tree), and past a depth of 1000 the
tree iterators stop silently (the workflow then claims to be complete) or
recursion fails. The engine therefore *compacts* the tree whenever it has grown
by half since the last compaction: finished branches without unfinished tasks
are dropped, branch points are kept, and chains of finished ancestors are
shortened to the last two levels above each unfinished task (all that joins,
boundary events and data inheritance look at). The tree stays at a few dozen
tasks, so the cost per plan step does not grow with the mission (about 2-3 ms
per plan step here, at step 10 as at step 5000 of 10000: ``bench/engine_loop.py``).
As a last guard, ``pump()`` raises :class:`~cavex.errors.ExecutiveError`
rather than stopping silently if the tree ever gets too deep.

Data contract of ``bpmn/robot.bpmn``
------------------------------------
:data:`MISSION_DEFAULTS` seeds the data items the diagram reads: ``cycle`` and
``step`` (passed to the operations as parameters; handlers advance them by
returning new values, e.g. ``transition`` returns ``{"step": step + 1}``),
``action_timer`` and ``exploration_timer`` (ISO 8601 durations such as
``"PT0.5S"``, read when the timer starts; with ``"PT0S"`` the Exploration Timer
ends the exploration before Exploration Action runs) and ``mission_over`` (the
condition of "Mission over?"). The error boundaries catch the codes in
:data:`MISSION_ERRORS`; each puts ``{"code", "message", **details}`` into the
data item named after its error (``not_leader``, ``not_exploring``,
``plan_not_finished``).
"""

from __future__ import annotations

import copy
import json
import logging
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any
from uuid import UUID

from lxml import etree
from SpiffWorkflow.bpmn import BpmnEvent, BpmnWorkflow
from SpiffWorkflow.bpmn.parser.BpmnParser import full_tag
from SpiffWorkflow.bpmn.parser.task_parsers import GatewayParser
from SpiffWorkflow.bpmn.script_engine import PythonScriptEngine
from SpiffWorkflow.bpmn.serializer import BpmnWorkflowSerializer
from SpiffWorkflow.bpmn.serializer.default.task_spec import ParallelGatewayConverter
from SpiffWorkflow.bpmn.specs.control import BoundaryEventSplit
from SpiffWorkflow.bpmn.specs.defaults import ParallelGateway
from SpiffWorkflow.bpmn.specs.event_definitions import ErrorEventDefinition, TerminateEventDefinition
from SpiffWorkflow.bpmn.specs.event_definitions import MessageEventDefinition as BaseMessage
from SpiffWorkflow.bpmn.specs.event_definitions import SignalEventDefinition as BaseSignal
from SpiffWorkflow.bpmn.specs.event_definitions.timer import TimerEventDefinition
from SpiffWorkflow.bpmn.specs.mixins.events.intermediate_event import BoundaryEvent
from SpiffWorkflow.bpmn.specs.mixins.unstructured_join import UnstructuredJoin
from SpiffWorkflow.exceptions import SpiffWorkflowException, WorkflowException
from SpiffWorkflow.spiff.parser import VALIDATOR, SpiffBpmnParser
from SpiffWorkflow.spiff.parser.task_spec import ServiceTaskParser
from SpiffWorkflow.spiff.serializer import DEFAULT_CONFIG
from SpiffWorkflow.spiff.serializer.task_spec import ServiceTaskConverter
from SpiffWorkflow.spiff.specs.defaults import ServiceTask as SpiffServiceTask
from SpiffWorkflow.spiff.specs.event_definitions import SignalEventDefinition
from SpiffWorkflow.util.task import TaskState

from cavex.errors import CavexError, ExecutiveError, InvalidInput, UnknownOperation
from executive.registry import BpmnError, Pending, Registry

__all__ = [
    "RobotEngine",
    "RobotServiceTask",
    "PendingTask",
    "default_diagram",
    "load_diagram",
    "MISSION_PROCESS",
    "MISSION_OPERATIONS",
    "MISSION_ERRORS",
    "MISSION_DEFAULTS",
]

logging.getLogger("spiff").setLevel(logging.WARNING)

MISSION_PROCESS = "robot_mission"
"""Process id of the robot diagram."""

MISSION_OPERATIONS: frozenset[str] = frozenset(
    {
        "is_leader",
        "plan_cycle",
        "wait_for_plan",
        "should_explore",
        "communicate",
        "transition",
        "plan_finished",
        "explore",
        "return_to_frontier",
        "store_information",
    }
)
"""The operations ``bpmn/robot.bpmn`` calls; pass as ``required=`` for a real mission."""

MISSION_ERRORS: Mapping[str, str] = {
    "is_leader": "NOT_LEADER",
    "should_explore": "NOT_EXPLORING",
    "plan_finished": "PLAN_NOT_FINISHED",
}
"""Operation -> the error code its handler raises to "return EBE"."""

MISSION_DEFAULTS: Mapping[str, Any] = {
    "cycle": 0,
    "step": 0,
    "mission_over": False,
    "action_timer": "PT0S",
    "exploration_timer": "PT0S",
}
"""Initial data under whatever ``start(data)`` gives."""

FORMAT = "cavex-engine/1"
_PENDING = "cavex_pending"
_ERROR = "cavex_error"
_JOINED = "cavex_joined"
# Compact when the tree has grown past max(_COMPACT_MIN, _COMPACT_GROWTH x its size after the last compaction).
_COMPACT_MIN = 40
_COMPACT_GROWTH = 1.5
_KEEP_ANCESTORS = 2
_MAX_DEPTH = 900  # below SpiffWorkflow's iterator limit of 1000
_STARTED_STATES = TaskState.WAITING | TaskState.STARTED


def default_diagram() -> Path:
    """Path of the robot diagram ``bpmn/robot.bpmn`` shipped with cavex."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "bpmn" / "robot.bpmn", here / "bpmn" / "robot.bpmn"):
        if candidate.is_file():
            return candidate
    raise ExecutiveError(f"the robot diagram bpmn/robot.bpmn was not found next to {here}")


class RobotServiceTask(SpiffServiceTask):
    """A service task that calls a registered operation (see :mod:`executive.registry`)."""

    def _execute(self, task: Any) -> bool | None:
        return task.workflow.script_engine.host._run_service(task, self)

    @property
    def has_result_variable(self) -> bool:
        """True when the operator names a resultVariable (Spiff fills in a default otherwise)."""
        rv = self.result_variable
        return not (rv.startswith("spiff__") and rv.endswith("_result"))


class RobotParallelGateway(ParallelGateway):
    """A parallel gateway whose join keeps what each branch changed.

    SpiffWorkflow's join copies the data of every branch in arrival order, so a
    branch that changed nothing (the Action Timer) overwrites what another
    branch wrote (``step`` from Transition Action) with its stale copy. Here a
    data item is taken from a branch only if it differs from the data at the
    fork (the branches' nearest common ancestor); when two branches change the
    same item, the later arrival wins.
    """

    def _instances(self, my_task: Any) -> list[Any]:
        """Instances of this gateway that belong to the current firing (earlier firings are marked)."""
        return [t for t in my_task.workflow.tasks.values() if t.task_spec is self and _JOINED not in t.internal_data]

    def _check_threshold_unstructured(self, my_task: Any) -> bool:
        # SpiffWorkflow's check, minus instances of earlier firings: in a loop, a cancelled instance of the
        # previous iteration has a COMPLETED parent and would otherwise let the join fire one branch early.
        waiting_inputs = set(self.inputs)

        def remove_ancestor(task: Any) -> None:
            while task is not None:
                if task.task_spec in waiting_inputs:
                    waiting_inputs.discard(task.task_spec)
                    return
                task = task.parent

        for task in self._instances(my_task):
            if task.is_descendant_of(my_task):
                remove_ancestor(task)
            elif my_task.is_descendant_of(task):
                continue
            elif task.parent is not None and task.parent.state == TaskState.COMPLETED:
                waiting_inputs.discard(task.parent.task_spec)
        return not waiting_inputs

    def _run_hook(self, my_task: Any) -> bool:
        others = [
            t
            for t in self._instances(my_task)
            if t is not my_task and t.has_state(TaskState.FINISHED_MASK) and not my_task.is_descendant_of(t)
        ]
        others.sort(key=lambda t: t.last_state_change)
        parents = [t.parent for t in others if t.parent is not None] + [my_task.parent]
        base = _common_ancestor(parents)
        base_data = base.data if base is not None else {}
        merged = copy.deepcopy(base_data)
        for parent in parents:
            for key, value in parent.data.items():
                if key not in base_data or base_data[key] != value:
                    merged[key] = copy.deepcopy(value)
        for t in others:
            t.internal_data[_JOINED] = True
            if t.has_state(TaskState.COMPLETED):
                t._drop_children(force=True)
        my_task.internal_data[_JOINED] = True
        my_task.data = merged
        return True


def _common_ancestor(tasks: list[Any]) -> Any:
    """The nearest task that is an ancestor of (or equal to) every task given."""
    chain = []
    t = tasks[0]
    while t is not None:
        chain.append(t)
        t = t.parent
    for other in tasks[1:]:
        lineage = set()
        t = other
        while t is not None:
            lineage.add(t.id)
            t = t.parent
        chain = [c for c in chain if c.id in lineage]
    return chain[0] if chain else None


class _RobotParser(SpiffBpmnParser):
    OVERRIDE_PARSER_CLASSES = {
        **SpiffBpmnParser.OVERRIDE_PARSER_CLASSES,
        full_tag("serviceTask"): (ServiceTaskParser, RobotServiceTask),
        full_tag("parallelGateway"): (GatewayParser, RobotParallelGateway),
    }


class _ScriptEngine(PythonScriptEngine):
    """Evaluates expressions on task data and points service tasks at their RobotEngine."""

    def __init__(self, host: "RobotEngine") -> None:
        super().__init__()
        self.host = host

    def call_service(self, *args: Any, **kwargs: Any) -> Any:
        raise ExecutiveError("service tasks run through RobotEngine, not PythonScriptEngine.call_service")


def _serializer() -> BpmnWorkflowSerializer:
    config = copy.copy(DEFAULT_CONFIG)
    config[RobotServiceTask] = ServiceTaskConverter
    config[RobotParallelGateway] = ParallelGatewayConverter
    return BpmnWorkflowSerializer(BpmnWorkflowSerializer.configure(config))


_SERIALIZER = _serializer()

_SPIFF_NS = "http://spiffworkflow.org/bpmn/schema/1.0/core"
_BPMN_NS = "http://www.omg.org/spec/BPMN/20100524/MODEL"


def _check_ids(path: Path, xml: bytes) -> None:
    """Reject extension ids equal to element ids: SpiffWorkflow 3.2 then misreads sequence flows."""
    try:
        root = etree.fromstring(xml)
    except etree.XMLSyntaxError as exc:
        raise InvalidInput(str(path), f"not well-formed XML: {exc}") from exc
    element_ids = {e.get("id") for e in root.iter(f"{{{_BPMN_NS}}}*") if e.get("id")}
    clashes = sorted({e.get("id") for e in root.iter(f"{{{_SPIFF_NS}}}*") if e.get("id")} & element_ids)
    if clashes:
        raise InvalidInput(
            str(path),
            f"spiffworkflow operator/parameter ids equal BPMN element ids: {', '.join(clashes)}; rename one of each pair",
        )


def load_diagram(path: str | Path, process_id: str | None = None) -> tuple[Any, dict[str, Any]]:
    """Parse and XSD-validate a diagram; return its process spec and subprocess specs.

    Parameters
    ----------
    path
        The ``.bpmn`` file.
    process_id
        The executable process to run; by default ``robot_mission`` if present,
        else the only executable process of the file.
    """
    path = Path(path)
    try:
        xml = path.read_bytes()
    except OSError as exc:
        raise InvalidInput(str(path), f"cannot read the diagram: {exc.strerror or exc}") from exc
    _check_ids(path, xml)
    parser = _RobotParser(validator=VALIDATOR)
    try:
        parser.add_bpmn_str(xml, filename=str(path))
        ids = parser.get_process_ids()
        if process_id is None:
            if MISSION_PROCESS in ids:
                process_id = MISSION_PROCESS
            elif len(ids) == 1:
                process_id = ids[0]
            else:
                raise InvalidInput(str(path), f"choose a process: executable processes are {', '.join(ids) or 'none'}")
        elif process_id not in ids:
            raise InvalidInput(str(path), f"no executable process {process_id!r}; executable: {', '.join(ids) or 'none'}")
        return parser.get_spec(process_id), parser.get_subprocess_specs(process_id)
    except SpiffWorkflowException as exc:
        raise InvalidInput(str(path), f"invalid BPMN: {exc}") from exc


@dataclass(frozen=True)
class PendingTask:
    """An asynchronous service task waiting for ``complete`` or ``fail``."""

    task_id: str
    element: str
    name: str
    operation: str
    info: dict[str, Any] = field(default_factory=dict)


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _iso(t: datetime) -> str:
    return t.isoformat(timespec="milliseconds")


def _json_checked(value: Any, what: str) -> Any:
    try:
        json.dumps(value)
    except (TypeError, ValueError) as exc:
        raise ExecutiveError(f"{what} is not JSON-able: {exc}") from exc
    return value


def _element(task: Any) -> str:
    spec = task.task_spec
    name = getattr(spec, "bpmn_name", None)
    return f"{spec.bpmn_id} ({name})" if name else str(spec.bpmn_id)


def _type_name(spec: Any) -> str:
    name = type(spec).__name__
    return name[len("Robot"):] if name.startswith("Robot") else name


class RobotEngine:
    """Runs one robot's diagram, driven by the host's events.

    Parameters
    ----------
    registry
        The operations the service tasks call.
    ctx
        The robot's runtime context, passed to every handler as is.
    diagram
        The ``.bpmn`` file; default :func:`default_diagram`.
    process_id
        Which executable process of the file (see :func:`load_diagram`).
    required
        Operations that must be registered (e.g. :data:`MISSION_OPERATIONS`).
    on_event
        Called with each event dict as it happens (see the module docstring).
    defaults
        Data under ``start(data)``; :data:`MISSION_DEFAULTS` by default.
    """

    def __init__(
        self,
        registry: Registry,
        ctx: Any = None,
        diagram: str | Path | None = None,
        *,
        process_id: str | None = None,
        required: Iterable[str] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
        defaults: Mapping[str, Any] | None = None,
    ) -> None:
        self.diagram = Path(diagram) if diagram is not None else default_diagram()
        spec, subspecs = load_diagram(self.diagram, process_id)
        self._setup(registry, ctx, spec, subspecs, required, on_event)
        self.defaults = dict(MISSION_DEFAULTS if defaults is None else defaults)
        self._wf: BpmnWorkflow | None = None

    def _setup(
        self,
        registry: Registry,
        ctx: Any,
        spec: Any,
        subspecs: dict[str, Any],
        required: Iterable[str] | None,
        on_event: Callable[[dict[str, Any]], None] | None,
    ) -> None:
        self.registry = registry
        self.ctx = ctx
        self.on_event = on_event
        self._spec = spec
        self._subspecs = subspecs
        self._script = _ScriptEngine(self)
        self._events: list[dict[str, Any]] = []
        self._seen: dict[UUID, int] = {}  # task id -> 1 announced started, 2 final event reported
        self._mailbox: list[dict[str, Any]] = []
        self._completed_reported = False
        self._compact_at = _COMPACT_MIN
        self.compactions = 0
        self._check_operations(required)

    # ------------------------------------------------------------------ loading

    def service_tasks(self) -> list[RobotServiceTask]:
        """The diagram's service task specs (subprocesses included), by element id."""
        specs = [self._spec, *self._subspecs.values()]
        tasks = [ts for s in specs for ts in s.task_specs.values() if isinstance(ts, RobotServiceTask)]
        return sorted(tasks, key=lambda ts: ts.bpmn_id)

    def _check_operations(self, required: Iterable[str] | None) -> None:
        where = getattr(self, "diagram", "saved engine")
        services = self.service_tasks()
        for ts in services:
            if ts.operation_name not in self.registry:
                element = f"{ts.bpmn_id} ({ts.bpmn_name})" if ts.bpmn_name else ts.bpmn_id
                raise UnknownOperation(ts.operation_name, element, self.registry.names())
        missing = sorted(set(required or ()) - set(self.registry.names()))
        if missing:
            raise ExecutiveError(
                f"required operation(s) not registered: {', '.join(missing)}; "
                f"registered: {', '.join(self.registry.names()) or 'none'}"
            )
        problems = []
        for ts in services:
            op = self.registry[ts.operation_name]
            declared = {pid: str(p.get("type", "")) for pid, p in ts.operation_params.items()}
            for msg in op.check(declared):
                problems.append(f"service task {ts.bpmn_id} ({ts.bpmn_name}), operation {op.name!r}: {msg}")
        if problems:
            raise ExecutiveError(f"{where}: diagram and handlers do not match:\n  " + "\n  ".join(problems))

    # ------------------------------------------------------------------ running

    def start(self, data: Mapping[str, Any] | None = None) -> None:
        """Create the workflow with ``defaults`` updated by ``data``; ``pump()`` runs it."""
        if self._wf is not None:
            raise ExecutiveError("the engine has already started")
        seed = {**self.defaults, **dict(data or {})}
        _json_checked(seed, "start data")
        self._wf = BpmnWorkflow(self._spec, self._subspecs, script_engine=self._script)
        self._wf.task_tree.data.update(copy.deepcopy(seed))

    @property
    def started(self) -> bool:
        """True once ``start`` (or ``restore``) made the workflow."""
        return self._wf is not None

    def _workflow(self) -> BpmnWorkflow:
        if self._wf is None:
            raise ExecutiveError("the engine has not started: call start(data) first")
        return self._wf

    def pump(self, max_tasks: int | None = 1000) -> list[dict[str, Any]]:
        """Run every READY task (timers that are due included) until none is left.

        Parameters
        ----------
        max_tasks
            Return after this many tasks even if more are ready, so that a host
            is never blocked by a loop without timers; ``next_due()`` is then
            "now". None means no limit.

        Returns
        -------
        list[dict]
            The events since the previous ``pump`` (see the module docstring).
        """
        wf = self._workflow()
        ran = 0
        try:
            wf.refresh_timers()
            self._deliver_mailbox()
            self._after_step()
            while not wf.completed and (max_tasks is None or ran < max_tasks):
                batch = self._ready_tasks()
                if not batch:
                    wf.refresh_timers()
                    self._deliver_mailbox()
                    batch = self._ready_tasks()
                    if not batch:
                        break
                # Run the whole batch, as SpiffWorkflow's own loop does, so that no branch starves.
                for task in batch:
                    if wf.completed or (max_tasks is not None and ran >= max_tasks):
                        break
                    if task.state != TaskState.READY or task.id not in task.workflow.tasks:
                        continue  # cancelled by an earlier task of the batch
                    if self._interrupted(task):
                        continue  # an interrupting boundary caught its event: it cancels this task when it runs
                    self._run(task)
                    ran += 1
                    self._after_step()
            if not wf.completed and wf.is_completed():  # every path ended without an End task
                self._after_step()
            self._check_not_stalled()
        finally:
            self._observe()
        return self._drain()

    def _ready_tasks(self) -> list[Any]:
        """READY engine tasks, deepest subprocesses first (as SpiffWorkflow orders them), minus interrupted ones."""
        wf = self._workflow()
        workflows = sorted(wf.get_active_subprocesses(), key=lambda s: s.depth, reverse=True) + [wf]
        return [
            t
            for w in workflows
            for t in list(w.tasks.values())
            if t.state == TaskState.READY and not t.task_spec.manual and not self._interrupted(t)
        ]

    def _run(self, task: Any) -> None:
        self._announce(task)
        try:
            task.run()
        except Exception as exc:
            err = exc if isinstance(exc, CavexError) else ExecutiveError(f"task {_element(task)} failed: {exc}")
            if task.task_spec.bpmn_id is not None:
                self._seen[task.id] = 2
                self._emit(self._task_event(task, "error", message=str(err)))
            if err is exc:
                raise
            raise err from exc
        finally:
            self._update_parents(task)

    def _interrupted(self, task: Any) -> bool:
        """True if an interrupting boundary event of the task (or of an enclosing subprocess) has fired.

        SpiffWorkflow cancels the activity only when the boundary event itself
        runs; until then the activity must neither run nor complete, or both the
        normal and the boundary path would go on.
        """
        holder = task
        while holder is not None:
            for b in self._boundaries(holder):
                if b.task_spec.cancel_activity and b.state in (TaskState.READY, TaskState.COMPLETED):
                    return True
            w = holder.workflow
            holder = self._lookup(w.parent_task_id) if w is not self._wf and w.parent_task_id is not None else None
        return False

    def _update_parents(self, task: Any) -> None:
        """Let a subprocess's parent task notice that the subprocess moved (as Spiff's own loop does)."""
        wf = self._wf
        sub = task.workflow
        while sub is not wf and sub.parent_task_id is not None:
            parent = wf.get_task_from_id(sub.parent_task_id)
            if not parent.has_state(TaskState.FINISHED_MASK):
                parent.task_spec._update(parent)
            sub = parent.workflow

    def _after_step(self) -> None:
        wf = self._workflow()
        self._observe()
        for event in wf.get_events():
            ed = event.event_definition
            if isinstance(ed, TerminateEventDefinition):
                continue
            kind = "signal" if isinstance(ed, BaseSignal) else "message" if isinstance(ed, BaseMessage) else "event"
            self._emit({"kind": kind, "name": ed.name, "payload": event.payload})
        if self.task_count() > self._compact_at:
            self._compact()
            self._compact_at = max(_COMPACT_MIN, _COMPACT_GROWTH * self.task_count())
        if wf.completed and not self._completed_reported:
            self._completed_reported = True
            self._emit({"kind": "completed"})

    def _check_not_stalled(self) -> None:
        """Fail loudly where SpiffWorkflow's depth-limited iterators would stop silently."""
        wf = self._workflow()
        active = TaskState.WAITING | TaskState.READY | TaskState.STARTED
        unfinished = [t for w in self._workflows() for t in w.tasks.values() if t.has_state(active)]
        if wf.is_completed() and unfinished:
            raise ExecutiveError(
                f"workflow reported complete with {len(unfinished)} unfinished task(s), "
                f"e.g. {_element(unfinished[0]) if unfinished[0].task_spec.bpmn_id else unfinished[0].task_spec.name}: "
                "the task tree is deeper than SpiffWorkflow's iterators reach"
            )
        if not wf.is_completed():
            ready = [t for t in unfinished if t.state == TaskState.READY and not t.task_spec.manual]
            if ready and not self._ready_tasks():
                raise ExecutiveError(f"{len(ready)} READY task(s) cannot be reached: the task tree is too deep")

    # ------------------------------------------------------------------ service tasks

    def _run_service(self, task: Any, spec: RobotServiceTask) -> bool | None:
        """Called by RobotServiceTask._execute: evaluate parameters, call the handler, route the outcome."""
        op = self.registry.get(spec.operation_name)
        where = f"service task {_element(task)}"
        if op is None:
            raise UnknownOperation(spec.operation_name, _element(task), self.registry.names())
        params: dict[str, Any] = {}
        for pid, p in spec.operation_params.items():
            try:
                params[pid] = self._script.evaluate(task, p["value"])
            except Exception as exc:
                raise ExecutiveError(f"{where}: parameter {pid!r} = {p['value']!r} cannot be evaluated: {exc}") from exc
        problems = op.check_values(params)
        if problems:
            raise ExecutiveError(f"{where}, operation {op.name!r}: " + "; ".join(problems))
        try:
            result = op.fn(self.ctx, **params)
        except BpmnError as err:
            self._route_error(task, err)
            return None
        except CavexError:
            raise
        except Exception as exc:
            raise ExecutiveError(f"{where}: operation {op.name!r} raised {type(exc).__name__}: {exc}") from exc
        if isinstance(result, Pending):
            info = _json_checked(dict(result.info), f"{where}: Pending info")
            task.internal_data[_PENDING] = {"operation": op.name, "info": info}
            self._emit(self._task_event(task, "pending", operation=op.name, info=info))
            return None
        self._store_result(task, spec, result, f"{where}: operation {op.name!r}")
        return True

    def _store_result(self, task: Any, spec: RobotServiceTask, result: Any, where: str) -> None:
        if spec.has_result_variable:
            task.data[spec.result_variable] = copy.deepcopy(_json_checked(result, f"{where} result"))
            return
        if result is None:
            return
        if not isinstance(result, Mapping):
            raise ExecutiveError(
                f"{where} returned {type(result).__name__}; return a dict, None or Pending, "
                "or name a resultVariable in the diagram"
            )
        task.data.update(copy.deepcopy(_json_checked(dict(result), f"{where} result")))

    def _route_error(self, task: Any, err: BpmnError) -> None:
        """Deliver a BpmnError to the error boundary of the task, or of an enclosing subprocess."""
        payload = _json_checked(err.payload(), f"details of BPMN error {err.code}")
        holder = task
        while holder is not None:
            boundary = self._error_boundary(holder, err.code)
            if boundary is not None:
                ed = boundary.task_spec.event_definition
                boundary.task_spec.catch(boundary, BpmnEvent(ed, payload=payload))
                boundary.task_spec._update(boundary)
                task.internal_data[_ERROR] = {"code": err.code, "message": err.message}
                # The task ends here; the boundary's join cancels it on the next step.
                self._seen[task.id] = 2
                self._emit(self._final_event(task))
                return
            parent = holder.parent
            if parent is not None and parent.state == TaskState.STARTED:
                holder = parent  # a multi-instance wrapper
            elif holder.workflow is not self._wf and holder.workflow.parent_task_id is not None:
                holder = self._wf.get_task_from_id(holder.workflow.parent_task_id)
            else:
                holder = None
        raise ExecutiveError(
            f"service task {_element(task)} raised BPMN error {err.code!r} ({err.message or 'no message'}) "
            f"but no error boundary catches it; catching here: {', '.join(self._codes_caught(task)) or 'nothing'}"
        )

    @staticmethod
    def _boundaries(holder: Any) -> list[Any]:
        parent = holder.parent
        if parent is None or not isinstance(parent.task_spec, BoundaryEventSplit):
            return []
        return [c for c in parent.children if c is not holder and isinstance(c.task_spec, BoundaryEvent)]

    def _error_boundary(self, holder: Any, code: str) -> Any:
        exact, catch_all = None, None
        for b in self._boundaries(holder):
            ed = b.task_spec.event_definition
            if b.state != TaskState.WAITING or not isinstance(ed, ErrorEventDefinition):
                continue
            if ed.code == code and exact is None:
                exact = b
            elif ed.code is None and catch_all is None:
                catch_all = b
        return exact or catch_all

    def _codes_caught(self, task: Any) -> list[str]:
        codes = []
        for b in self._boundaries(task):
            ed = b.task_spec.event_definition
            if isinstance(ed, ErrorEventDefinition):
                codes.append(ed.code or "any code")
        return codes

    # ------------------------------------------------------------------ host input

    def _find_task(self, task_id: str | UUID) -> Any:
        self._workflow()
        try:
            tid = task_id if isinstance(task_id, UUID) else UUID(str(task_id))
        except ValueError as exc:
            raise ExecutiveError(f"{task_id!r} is not a task id") from exc
        return self._lookup(tid)

    def pending(self, operation: str | None = None) -> list[PendingTask]:
        """The asynchronous tasks waiting for the host, optionally of one operation."""
        found = []
        for w in self._workflows():
            for t in w.tasks.values():
                mark = t.internal_data.get(_PENDING)
                if mark is None or t.state != TaskState.STARTED or _ERROR in t.internal_data or self._interrupted(t):
                    continue
                if operation is None or mark["operation"] == operation:
                    spec = t.task_spec
                    found.append(PendingTask(str(t.id), spec.bpmn_id, spec.bpmn_name or "", mark["operation"], mark["info"]))
        return found

    def _pending_task(self, task_id: str | UUID) -> Any:
        task = self._find_task(task_id)
        if task is None or task.state != TaskState.STARTED or _PENDING not in task.internal_data:
            return None
        if _ERROR in task.internal_data or self._interrupted(task):
            return None
        return task

    def complete(self, task_id: str | UUID, result: Mapping[str, Any] | Any = None) -> bool:
        """Finish a Pending task with ``result`` (as a handler's return value).

        Returns False, and does nothing, if the task is gone or no longer
        pending (cancelled meanwhile by a boundary event or the end of the
        mission). The host calls ``pump()`` afterwards to go on.
        """
        task = self._pending_task(task_id)
        if task is None:
            return False
        spec = task.task_spec
        self._store_result(task, spec, result, f"completion of service task {_element(task)}")
        task.internal_data.pop(_PENDING, None)
        task.complete()
        self._update_parents(task)
        self._after_step()
        return True

    def fail(self, task_id: str | UUID, code: str, message: str = "", **details: Any) -> bool:
        """Route a Pending task to its error boundary for ``code``, as if its handler raised BpmnError.

        Returns False if the task is no longer pending. Raises ExecutiveError if
        no boundary catches ``code``.
        """
        task = self._pending_task(task_id)
        if task is None:
            return False
        self._route_error(task, BpmnError(code, message, **details))
        self._after_step()
        return True

    def send_signal(self, name: str, payload: Any = None, *, ttl: float | None = None) -> bool:
        """Deliver a BPMN signal to the catch events waiting for it.

        SpiffWorkflow drops a signal nobody waits for, so an undelivered signal
        goes to a mailbox that is retried at every step of ``pump()`` until a
        catch event waits (or ``ttl`` seconds have passed). Returns True if it
        was delivered now.
        """
        _json_checked(payload, f"payload of signal {name!r}")
        item: dict[str, Any] = {"name": name, "payload": payload}
        if ttl is not None:
            item["expires"] = _iso(_now() + timedelta(seconds=ttl))
        if self._wf is None:
            self._mailbox.append(item)
            return False
        if self._wf.is_completed():
            return False
        if self._deliver(item):
            self._after_step()
            return True
        self._mailbox.append(item)
        return False

    def _deliver(self, item: Mapping[str, Any]) -> bool:
        event = BpmnEvent(SignalEventDefinition(item["name"]), payload=copy.deepcopy(item["payload"]))
        try:
            self._workflow().send_event(event)
        except WorkflowException:
            return False
        self._emit({"kind": "delivered", "name": item["name"], "payload": item["payload"]})
        return True

    def _deliver_mailbox(self) -> None:
        if not self._mailbox or self._wf is None or self._wf.completed:
            return
        now = _now()
        waiting, self._mailbox = self._mailbox, []
        for item in waiting:
            if "expires" in item and datetime.fromisoformat(item["expires"]) < now:
                continue
            if not self._deliver(item):
                self._mailbox.append(item)

    @property
    def mailbox(self) -> list[dict[str, Any]]:
        """Signals sent but not yet delivered (copies)."""
        return copy.deepcopy(self._mailbox)

    # ------------------------------------------------------------------ inspection

    def is_completed(self) -> bool:
        """True once the workflow ended (terminate end event, or every path ended)."""
        return self._wf is not None and self._wf.is_completed()

    def next_due(self) -> datetime | None:
        """When ``pump()`` has work next (UTC): the earliest waiting timer, or now if tasks are ready.

        None when nothing is scheduled: the engine waits for host input
        (``complete``, ``fail``, ``send_signal``) or has completed.
        """
        if self._wf is None or self._wf.is_completed():
            return None
        if self._ready_tasks():
            return _now()
        dues = []
        for t in list(self._wf.event_manager.tasks.values()):
            if not isinstance(t.task_spec.event_definition, TimerEventDefinition):
                continue
            value = t.internal_data.get("event_value")
            if isinstance(value, dict) and "next" in value:
                dues.append(datetime.fromisoformat(value["next"]))
            elif isinstance(value, str):
                try:
                    dues.append(TimerEventDefinition.get_datetime(value))
                except ValueError:
                    dues.append(_now())
            else:
                dues.append(_now())
        return min(dues) if dues else None

    @property
    def data(self) -> dict[str, Any]:
        """A copy of the latest workflow data (the end data once completed)."""
        wf = self._workflow()
        if wf.is_completed():
            return copy.deepcopy(wf.data)
        task = wf.last_task or wf.task_tree
        return copy.deepcopy(task.data)

    def task_count(self) -> int:
        """Tasks held in the task trees (the measure that compaction keeps bounded)."""
        return sum(len(w.tasks) for w in self._workflows())

    def _workflows(self) -> list[Any]:
        if self._wf is None:
            return []
        return [self._wf, *self._wf.subprocesses.values()]

    # ------------------------------------------------------------------ events

    def _task_event(self, task: Any, kind: str, **extra: Any) -> dict[str, Any]:
        spec = task.task_spec
        return {
            "kind": kind,
            "task": str(task.id),
            "element": spec.bpmn_id,
            "name": spec.bpmn_name,
            "type": _type_name(spec),
            **extra,
        }

    def _emit(self, event: dict[str, Any]) -> None:
        event["time"] = round(_now().timestamp(), 4)  # epoch seconds, the one clock of every cavex log
        self._events.append(event)
        if self.on_event is not None:
            self.on_event(event)

    def _drain(self) -> list[dict[str, Any]]:
        events, self._events = self._events, []
        return events

    def _announce(self, task: Any) -> None:
        if task.task_spec.bpmn_id is not None and self._seen.get(task.id, 0) == 0:
            self._seen[task.id] = 1
            self._emit(self._task_event(task, "started"))

    def _observe(self) -> None:
        """Report visible tasks that started, waited, finished or were cancelled since the last look."""
        seen = self._seen
        for w in self._workflows():
            for t in list(w.tasks.values()):
                spec = t.task_spec
                if spec.bpmn_id is None:
                    continue
                phase = seen.get(t.id, 0)
                if phase == 2:
                    continue
                state = t.state
                if state & _STARTED_STATES:
                    quiet = state == TaskState.WAITING and isinstance(spec, (BoundaryEvent, UnstructuredJoin))
                    if phase == 0 and not quiet:  # armed boundaries and waiting joins are not news
                        seen[t.id] = 1
                        self._emit(self._task_event(t, "started"))
                elif state & TaskState.FINISHED_MASK:
                    seen[t.id] = 2
                    if phase == 0 and state != TaskState.COMPLETED:
                        continue  # predicted or waiting, never began: nothing to report
                    if phase == 0:
                        self._emit(self._task_event(t, "started"))
                    self._emit(self._final_event(t))

    def _final_event(self, task: Any) -> dict[str, Any]:
        err = task.internal_data.get(_ERROR)
        if err is not None and task.state != TaskState.ERROR:
            return self._task_event(task, "finished", outcome="error", code=err["code"], message=err["message"])
        if task.state == TaskState.COMPLETED:
            return self._task_event(task, "finished", outcome="ok")
        if task.state == TaskState.CANCELLED:
            return self._task_event(task, "cancelled")
        return self._task_event(task, "error")

    # ------------------------------------------------------------------ compaction

    def _compact(self) -> None:
        """Drop finished branches and shorten finished ancestor chains (see "Long missions")."""
        wf = self._wf
        if wf is None:
            return
        for sp_id in list(wf.subprocesses):
            sp = wf.subprocesses.get(sp_id)
            if sp is None:
                continue
            owner = self._lookup(sp_id)
            if owner is None or (owner.has_state(TaskState.FINISHED_MASK) and sp.is_completed()):
                self._drop_subprocess(sp_id)
        deepest = 0
        for w in self._workflows():
            deepest = max(deepest, self._compact_tree(w))
        if deepest > _MAX_DEPTH:
            raise ExecutiveError(f"task tree depth {deepest} exceeds {_MAX_DEPTH}: the workflow cannot be run safely")

    def _lookup(self, tid: UUID) -> Any:
        try:
            return self._workflow().get_task_from_id(tid)
        except WorkflowException:
            return None

    def _drop_subprocess(self, sp_id: UUID) -> None:
        wf = self._wf
        sp = wf.subprocesses.pop(sp_id, None)
        if sp is None:
            return
        for tid in [tid for tid, t in wf.event_manager.tasks.items() if t.workflow is sp]:
            wf.event_manager.tasks.pop(tid, None)
        for tid in sp.tasks:
            self._seen.pop(tid, None)
        for child_id in [cid for cid, c in wf.subprocesses.items() if cid in sp.tasks]:
            self._drop_subprocess(child_id)

    def _compact_tree(self, w: Any) -> int:
        tasks = w.tasks
        root = w.task_tree
        keep = {root.id}
        protect = [w.last_task] if w.last_task is not None else []
        subprocess_owners = self._wf.subprocesses
        # A join that is waiting or about to run still reads its cancelled sibling instances (and their parents).
        joining = {
            t.task_spec
            for t in tasks.values()
            if isinstance(t.task_spec, UnstructuredJoin) and t.state in (TaskState.WAITING, TaskState.READY)
        }
        for t in tasks.values():
            if not t.has_state(TaskState.FINISHED_MASK) or t.id in subprocess_owners or t.task_spec in joining:
                protect.append(t)
        needed = {t.id for t in protect}
        for t in protect:
            a, level = t, 0
            while a is not None and level <= _KEEP_ANCESTORS:
                keep.add(a.id)
                a = tasks.get(a._parent) if a._parent is not None else None
                level += 1
        # Keep branch points (forks with unfinished tasks on two or more branches): joins merge from there.
        order, stack = [], [root.id]
        while stack:
            tid = stack.pop()
            order.append(tid)
            stack.extend(tasks[tid]._children)
        alive_below: dict[UUID, bool] = {}
        for tid in reversed(order):
            branches = sum(1 for cid in tasks[tid]._children if alive_below.get(cid))
            if branches >= 2:
                keep.add(tid)
            alive_below[tid] = tid in needed or branches > 0
        depth_of: dict[UUID, int] = {root.id: 0}
        if len(keep) < len(tasks):
            children: dict[UUID, list[UUID]] = {tid: [] for tid in keep}
            # Re-link each kept task to its nearest kept ancestor, keeping the children's order.
            walk: list[tuple[UUID, UUID]] = [(cid, root.id) for cid in reversed(root._children)]
            while walk:
                tid, anchor = walk.pop()
                t = tasks[tid]
                if tid in keep:
                    children[anchor].append(tid)
                    t._parent = anchor
                    depth_of[tid] = depth_of[anchor] + 1
                    anchor = tid
                walk.extend((cid, anchor) for cid in reversed(t._children))
            waiting = self._wf.event_manager.tasks
            for tid in [tid for tid in tasks if tid not in keep]:
                del tasks[tid]
                self._seen.pop(tid, None)
                waiting.pop(tid, None)
            for tid in keep:
                tasks[tid]._children = children[tid]
            self.compactions += 1
            return max(depth_of.values())
        return 0

    # ------------------------------------------------------------------ saving

    def serialize(self) -> str:
        """The running engine as JSON text (workflow, embedded spec, pending tasks, mailbox)."""
        wf = self._workflow()
        return json.dumps(
            {
                "format": FORMAT,
                "diagram": str(self.diagram),
                "defaults": self.defaults,
                "mailbox": self._mailbox,
                "completed_reported": self._completed_reported,
                "workflow": json.loads(_SERIALIZER.serialize_json(wf)),
            }
        )

    @classmethod
    def restore(
        cls,
        text: str,
        registry: Registry,
        ctx: Any = None,
        *,
        required: Iterable[str] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
    ) -> "RobotEngine":
        """Rebuild an engine saved by :meth:`serialize`; timers keep their due times.

        The diagram is embedded in the saved text; the registry and ``ctx`` are
        not saved and are given again (the operations are checked as at load).
        """
        try:
            doc = json.loads(text)
            if not isinstance(doc, dict) or doc.get("format") != FORMAT:
                raise ValueError(f"format is not {FORMAT!r}")
            wf = _SERIALIZER.deserialize_json(json.dumps(doc["workflow"]))
        except (ValueError, KeyError, TypeError, SpiffWorkflowException) as exc:
            raise InvalidInput("saved engine", f"cannot restore: {exc}") from exc
        engine = cls.__new__(cls)
        engine.diagram = Path(doc.get("diagram", "saved"))
        engine._setup(registry, ctx, wf.spec, wf.subprocess_specs, required, on_event)
        engine.defaults = dict(doc.get("defaults", {}))
        engine._mailbox = list(doc.get("mailbox", []))
        engine._completed_reported = bool(doc.get("completed_reported", False))
        wf.script_engine = engine._script
        engine._wf = wf
        for w in engine._workflows():
            for t in w.tasks.values():
                if t.task_spec.bpmn_id is None:
                    continue
                if t.has_state(TaskState.FINISHED_MASK):
                    engine._seen[t.id] = 2
                elif t.state & _STARTED_STATES:
                    engine._seen[t.id] = 1
        return engine
