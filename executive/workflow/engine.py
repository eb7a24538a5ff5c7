"""The mission executive of one robot: a BPMN diagram run by SpiffWorkflow 3.2.

:class:`RobotEngine` loads a diagram (by default ``bpmn/robot.bpmn``, the COPS
robot behaviour), binds each service task to a handler of a
:class:`~executive.workflow.registry.Registry`, and runs the workflow when the host asks.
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
the known ones), the operations in ``required`` must be registered and called
by a service task (else :class:`cavex.errors.MissingTask`), and each task's
parameters must fit its handler's signature (see :mod:`executive.workflow.registry`).
A file that is not a valid BPMN diagram (XSD included) raises
:class:`cavex.errors.InvalidInput`; see :mod:`executive.workflow.diagram`.

Events
------
``pump()`` returns, and ``on_event`` receives at once, one dict per thing that
happened, ready for a JSON-lines log: :mod:`executive.workflow.task_events` lists them.

What the engine adds to SpiffWorkflow
-------------------------------------
* Service tasks call registry handlers (:class:`RobotServiceTask`); a
  :class:`~executive.workflow.registry.BpmnError` from a handler, or ``fail()`` on a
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
The engine compacts SpiffWorkflow's task tree whenever it has grown by half
since the last time (:mod:`executive.workflow.compaction`), so the cost per plan step
does not grow with the mission (about 2-3 ms per plan step here, at step 10 as
at step 5000 of 10000: ``bench/engine_loop.py``).

The diagram and its data contract are in :mod:`executive.workflow.diagram`.
"""

from __future__ import annotations

import copy
import json
import logging
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any
from uuid import UUID

from SpiffWorkflow.bpmn import BpmnEvent, BpmnWorkflow
from SpiffWorkflow.bpmn.specs.event_definitions import MessageEventDefinition as BaseMessage
from SpiffWorkflow.bpmn.specs.event_definitions import SignalEventDefinition as BaseSignal
from SpiffWorkflow.bpmn.specs.event_definitions import TerminateEventDefinition
from SpiffWorkflow.exceptions import SpiffWorkflowException
from SpiffWorkflow.util.task import TaskState

from cavex.errors import CavexError, ExecutiveError, InvalidInput, UnknownOperation
from executive.workflow.binding import call_arguments, check_operations, json_checked, service_tasks, store_result
from executive.workflow.compaction import compact, task_or_none
from executive.workflow.diagram import (
    MISSION_DEFAULTS,
    MISSION_ERRORS,
    MISSION_OPERATIONS,
    MISSION_PROCESS,
    default_diagram,
    load_diagram,
)
from executive.workflow.mailbox import Mailbox, deliver_signal
from executive.workflow.registry import BpmnError, Pending, Registry
from executive.workflow.spiff import SERIALIZER, RobotServiceTask, ScriptEngine
from executive.workflow.task_events import (
    ERROR_MARK,
    TaskObserver,
    element_name,
    final_event,
    task_event,
    utc_now,
)
from executive.workflow.task_tree import (
    catching_boundary,
    check_not_stalled,
    codes_caught,
    interrupted,
    next_timer,
    ready_tasks,
    reported_marks,
    update_parents,
)

# The diagram's names are re-exported: the engine's API names them (``required=MISSION_OPERATIONS``).
__all__ = [
    "MISSION_DEFAULTS",
    "MISSION_ERRORS",
    "MISSION_OPERATIONS",
    "MISSION_PROCESS",
    "PendingTask",
    "RobotEngine",
    "RobotServiceTask",
    "default_diagram",
    "load_diagram",
]

logging.getLogger("spiff").setLevel(logging.WARNING)

FORMAT = "cavex-engine/1"
_PENDING = "cavex_pending"
# Compact when the tree has grown past max(_COMPACT_MIN, _COMPACT_GROWTH x its size after the last compaction).
_COMPACT_MIN = 40
_COMPACT_GROWTH = 1.5


@dataclass(frozen=True)
class PendingTask:
    """An asynchronous service task waiting for ``complete`` or ``fail``."""

    task_id: str
    element: str
    name: str
    operation: str
    info: dict[str, Any] = field(default_factory=dict)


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
        Operations that must be registered and called by the diagram (e.g. :data:`MISSION_OPERATIONS`).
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
        self._spec = spec
        self._subspecs = subspecs
        self._script = ScriptEngine(self)
        self._observer = TaskObserver(on_event)
        self._seen = self._observer.seen  # task id -> 1 announced started, 2 final event reported
        self._mailbox = Mailbox()
        self._completed_reported = False
        self._compact_at: float = _COMPACT_MIN
        self.compactions = 0
        check_operations(str(getattr(self, "diagram", "saved engine")), self.service_tasks(), registry, required)

    # ------------------------------------------------------------------ loading

    def service_tasks(self) -> list[RobotServiceTask]:
        """The diagram's service task specs (subprocesses included), by element id."""
        return service_tasks([self._spec, *self._subspecs.values()])

    # ------------------------------------------------------------------ running

    def start(self, data: Mapping[str, Any] | None = None) -> None:
        """Create the workflow with ``defaults`` updated by ``data``; ``pump()`` runs it."""
        if self._wf is not None:
            raise ExecutiveError("the engine has already started")
        seed = {**self.defaults, **dict(data or {})}
        json_checked(seed, "start data")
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
            check_not_stalled(wf, self._workflows())
        finally:
            self._observer.observe(self._workflows())
        return self._observer.drain()

    def _ready_tasks(self) -> list[Any]:
        return ready_tasks(self._workflow())

    def _run(self, task: Any) -> None:
        self._observer.announce(task)
        try:
            task.run()
        except Exception as exc:
            err = exc if isinstance(exc, CavexError) else ExecutiveError(f"task {element_name(task)} failed: {exc}")
            if task.task_spec.bpmn_id is not None:
                self._seen[task.id] = 2
                self._observer.emit(task_event(task, "error", message=str(err)))
            if err is exc:
                raise
            raise err from exc
        finally:
            self._update_parents(task)

    def _interrupted(self, task: Any) -> bool:
        return interrupted(task, self._workflow())

    def _update_parents(self, task: Any) -> None:
        update_parents(task, self._workflow())

    def _after_step(self) -> None:
        wf = self._workflow()
        self._observer.observe(self._workflows())
        for event in wf.get_events():
            ed = event.event_definition
            if isinstance(ed, TerminateEventDefinition):
                continue
            kind = "signal" if isinstance(ed, BaseSignal) else "message" if isinstance(ed, BaseMessage) else "event"
            self._observer.emit({"kind": kind, "name": ed.name, "payload": event.payload})
        if self.task_count() > self._compact_at:
            if self._wf is not None:
                self.compactions += compact(self._wf, lambda tid: self._seen.pop(tid, None))
            self._compact_at = max(_COMPACT_MIN, _COMPACT_GROWTH * self.task_count())
        if wf.completed and not self._completed_reported:
            self._completed_reported = True
            self._observer.emit({"kind": "completed"})

    # ------------------------------------------------------------------ service tasks

    def run_service(self, task: Any, spec: RobotServiceTask) -> bool | None:
        """Called by RobotServiceTask._execute: evaluate parameters, call the handler, route the outcome."""
        op = self.registry.get(spec.operation_name)
        where = f"service task {element_name(task)}"
        if op is None:
            raise UnknownOperation(spec.operation_name, element_name(task), self.registry.names())
        params = call_arguments(task, spec, op, self._script.evaluate, where)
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
            info = json_checked(dict(result.info), f"{where}: Pending info")
            task.internal_data[_PENDING] = {"operation": op.name, "info": info}
            self._observer.emit(task_event(task, "pending", operation=op.name, info=info))
            return None
        store_result(task, spec, result, f"{where}: operation {op.name!r}")
        return True

    def _route_error(self, task: Any, err: BpmnError) -> None:
        """Deliver a BpmnError to the error boundary of the task, or of an enclosing subprocess."""
        payload = json_checked(err.payload(), f"details of BPMN error {err.code}")
        boundary = catching_boundary(task, err.code, self._workflow())
        if boundary is not None:
            ed = boundary.task_spec.event_definition
            boundary.task_spec.catch(boundary, BpmnEvent(ed, payload=payload))
            boundary.task_spec._update(boundary)
            task.internal_data[ERROR_MARK] = {"code": err.code, "message": err.message}
            # The task ends here; the boundary's join cancels it on the next step.
            self._seen[task.id] = 2
            self._observer.emit(final_event(task))
            return
        raise ExecutiveError(
            f"service task {element_name(task)} raised BPMN error {err.code!r} ({err.message or 'no message'}) "
            f"but no error boundary catches it; catching here: {', '.join(codes_caught(task)) or 'nothing'}"
        )

    # ------------------------------------------------------------------ host input

    def _find_task(self, task_id: str | UUID) -> Any:
        self._workflow()
        try:
            tid = task_id if isinstance(task_id, UUID) else UUID(str(task_id))
        except ValueError as exc:
            raise ExecutiveError(f"{task_id!r} is not a task id") from exc
        return task_or_none(self._workflow(), tid)

    def pending(self, operation: str | None = None) -> list[PendingTask]:
        """The asynchronous tasks waiting for the host, optionally of one operation."""
        found = []
        for w in self._workflows():
            for t in w.tasks.values():
                mark = t.internal_data.get(_PENDING)
                if mark is None or t.state != TaskState.STARTED or ERROR_MARK in t.internal_data or self._interrupted(t):
                    continue
                if operation is None or mark["operation"] == operation:
                    spec = t.task_spec
                    found.append(PendingTask(str(t.id), spec.bpmn_id, spec.bpmn_name or "", mark["operation"], mark["info"]))
        return found

    def _pending_task(self, task_id: str | UUID) -> Any:
        task = self._find_task(task_id)
        if task is None or task.state != TaskState.STARTED or _PENDING not in task.internal_data:
            return None
        if ERROR_MARK in task.internal_data or self._interrupted(task):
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
        store_result(task, spec, result, f"completion of service task {element_name(task)}")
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
        json_checked(payload, f"payload of signal {name!r}")
        item = Mailbox.letter(name, payload, ttl)
        if self._wf is None:
            self._mailbox.items.append(item)
            return False
        if self._wf.is_completed():
            return False
        if self._deliver(item):
            self._after_step()
            return True
        self._mailbox.items.append(item)
        return False

    def _deliver(self, item: Mapping[str, Any]) -> bool:
        return deliver_signal(self._workflow(), item, self._observer.emit)

    def _deliver_mailbox(self) -> None:
        if self._wf is not None and not self._wf.completed:
            self._mailbox.retry(self._deliver)

    @property
    def mailbox(self) -> list[dict[str, Any]]:
        """Signals sent but not yet delivered (copies)."""
        return copy.deepcopy(self._mailbox.items)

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
            return utc_now()
        return next_timer(self._wf)

    @property
    def data(self) -> dict[str, Any]:
        """A copy of the latest workflow data (the end data once completed)."""
        wf = self._workflow()
        data: dict[str, Any] = copy.deepcopy(wf.data if wf.is_completed() else (wf.last_task or wf.task_tree).data)
        return data

    def task_count(self) -> int:
        """Tasks held in the task trees (the measure that compaction keeps bounded)."""
        return sum(len(w.tasks) for w in self._workflows())

    def _workflows(self) -> list[Any]:
        if self._wf is None:
            return []
        return [self._wf, *self._wf.subprocesses.values()]

    # ------------------------------------------------------------------ saving

    def serialize(self) -> str:
        """The running engine as JSON text (workflow, embedded spec, pending tasks, mailbox)."""
        wf = self._workflow()
        head = json.dumps(
            {
                "format": FORMAT,
                "diagram": str(self.diagram),
                "defaults": self.defaults,
                "mailbox": self._mailbox.items,
                "completed_reported": self._completed_reported,
            }
        )
        # SpiffWorkflow's JSON goes in as it is (a robot serializes after every change: not parsed and dumped again)
        return f'{head[:-1]}, "workflow": {SERIALIZER.serialize_json(wf)}}}'

    @classmethod
    def restore(
        cls,
        text: str,
        registry: Registry,
        ctx: Any = None,
        *,
        required: Iterable[str] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
    ) -> RobotEngine:
        """Rebuild an engine saved by :meth:`serialize`; timers keep their due times.

        The diagram is embedded in the saved text; the registry and ``ctx`` are
        not saved and are given again (the operations are checked as at load).
        """
        try:
            doc = json.loads(text)
            if not isinstance(doc, dict) or doc.get("format") != FORMAT:
                raise ValueError(f"format is not {FORMAT!r}")
            wf = SERIALIZER.deserialize_json(json.dumps(doc["workflow"]))
        except (ValueError, KeyError, TypeError, SpiffWorkflowException) as exc:
            raise InvalidInput("saved engine", f"cannot restore: {exc}") from exc
        engine = cls.__new__(cls)
        engine.diagram = Path(doc.get("diagram", "saved"))
        engine._setup(registry, ctx, wf.spec, wf.subprocess_specs, required, on_event)
        engine.defaults = dict(doc.get("defaults", {}))
        engine._mailbox = Mailbox(doc.get("mailbox", []))
        engine._completed_reported = bool(doc.get("completed_reported", False))
        wf.script_engine = engine._script
        engine._wf = wf
        engine._seen.update(reported_marks(engine._workflows()))
        return engine
