"""The robot's BPMN diagram as a file: where the shipped one is, and what makes a file unusable.

``bpmn/robot.bpmn`` is the file users open in a modeler, and package data of the
``bpmn`` package, so a wheel carries it as well as the repository does;
:func:`default_diagram` finds it through :mod:`importlib.resources`.

A diagram fails at load, with the file and the element named, when

* it is not BPMN (:func:`parse_bpmn`): not well-formed XML, XML whose root is
  not BPMN 2.0 ``definitions``, or BPMN without a process;
* a SpiffWorkflow extension id equals a BPMN element id (SpiffWorkflow 3.2
  then misreads the sequence flows);
* it lacks a task the mission needs (:func:`check_mission_tasks`): a mission
  drives its robots through the operations of ``MISSION_OPERATIONS``
  (:mod:`executive.engine`); the host completes their pending tasks and the
  protocol counts on each (the base station plans, the others wait for the
  plan, every robot communicates, moves and loops over the steps, explores
  and stores), so a diagram without one of them cannot finish a mission;
* a service task names an operation nobody registered, or parameters the
  handler does not take (checked by :class:`executive.engine.RobotEngine`).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import importlib.resources
from collections.abc import Iterable
from pathlib import Path

from lxml import etree

from cavex.errors import ExecutiveError, FieldError, InvalidInput, MissingTask

__all__ = ["BPMN_NS", "SPIFF_NS", "default_diagram", "parse_bpmn", "check_mission_tasks", "service_operations"]

BPMN_NS = "http://www.omg.org/spec/BPMN/20100524/MODEL"
"""The namespace of BPMN 2.0 model elements."""
SPIFF_NS = "http://spiffworkflow.org/bpmn/schema/1.0/core"
"""The namespace of SpiffWorkflow's extensions (service task operators and their parameters)."""

_PACKAGE = "bpmn"
_ROBOT = "robot.bpmn"
_FILES = contextlib.ExitStack()  # keeps an extracted copy alive should the package ever be imported from a zip
atexit.register(_FILES.close)


@functools.cache
def default_diagram() -> Path:
    """The robot diagram ``robot.bpmn`` shipped with cavex (package data of ``bpmn``), as a file."""
    try:
        resource = importlib.resources.files(_PACKAGE).joinpath(_ROBOT)
    except ModuleNotFoundError as exc:
        raise ExecutiveError(f"the robot diagram {_PACKAGE}/{_ROBOT} is not installed ({exc}); reinstall cavex") from exc
    if not resource.is_file():
        raise ExecutiveError(f"the robot diagram {_PACKAGE}/{_ROBOT} is missing from the installed cavex ({resource})")
    return _FILES.enter_context(importlib.resources.as_file(resource))


def _tag(element: etree._Element) -> str:
    qname = etree.QName(element)
    return f"<{qname.localname}> in namespace {qname.namespace}" if qname.namespace else f"<{qname.localname}> (no namespace)"


def parse_bpmn(source: str, xml: bytes) -> etree._Element:
    """The root of a BPMN 2.0 document, or :class:`InvalidInput` naming ``source`` and what it is instead."""
    try:
        root = etree.fromstring(xml)
    except etree.XMLSyntaxError as exc:
        raise InvalidInput(source, f"not well-formed XML, so not a BPMN diagram: {exc}") from exc
    if not isinstance(root.tag, str) or root.tag != f"{{{BPMN_NS}}}definitions":
        found = _tag(root) if isinstance(root.tag, str) else "not an element"
        raise InvalidInput(
            source, [FieldError(found, f"not a BPMN diagram: its root element must be <definitions> in namespace {BPMN_NS}")]
        )
    if root.find(f"{{{BPMN_NS}}}process") is None:
        raise InvalidInput(source, [FieldError("<definitions>", "not a robot diagram: it holds no <process>")])
    element_ids = {e.get("id") for e in root.iter(f"{{{BPMN_NS}}}*") if e.get("id")}
    clashes = sorted({e.get("id") for e in root.iter(f"{{{SPIFF_NS}}}*") if e.get("id")} & element_ids)
    if clashes:
        raise InvalidInput(
            source,
            f"spiffworkflow operator/parameter ids equal BPMN element ids: {', '.join(clashes)}; rename one of each pair",
        )
    return root


def service_operations(root: etree._Element) -> dict[str, str]:
    """Operation -> the first service task that calls it (``Task_x (Name)``), from a parsed diagram."""
    found: dict[str, str] = {}
    for task in root.iter(f"{{{BPMN_NS}}}serviceTask"):
        for operator in task.iter(f"{{{SPIFF_NS}}}serviceTaskOperator"):
            name, label = operator.get("id"), task.get("name")
            if name and name not in found:
                found[name] = f"{task.get('id')} ({label})" if label else str(task.get("id"))
    return found


def check_mission_tasks(source: str, called: Iterable[str], needed: Iterable[str]) -> None:
    """Raise :class:`MissingTask` unless the diagram's service tasks call every operation in ``needed``."""
    needed = set(needed)
    missing = needed - set(called)
    if not missing:
        return
    try:
        shipped = service_operations(etree.parse(str(default_diagram())).getroot())
    except (ExecutiveError, OSError, etree.XMLSyntaxError):
        shipped = {}
    raise MissingTask(source, {op: shipped.get(op, "") for op in missing}, needed)
