"""The robot diagram: where the shipped one is, and loading any diagram for the engine.

:func:`load_diagram` parses and XSD-validates a ``.bpmn`` file with the
engine's task specs (:mod:`executive.spiff`) and returns the process to run.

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

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lxml import etree
from SpiffWorkflow.exceptions import SpiffWorkflowException
from SpiffWorkflow.spiff.parser import VALIDATOR

from cavex.errors import ExecutiveError, InvalidInput
from executive.spiff import RobotParser

__all__ = ["MISSION_PROCESS", "MISSION_OPERATIONS", "MISSION_ERRORS", "MISSION_DEFAULTS", "default_diagram", "load_diagram", "check_ids"]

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


def default_diagram() -> Path:
    """Path of the robot diagram ``bpmn/robot.bpmn`` shipped with cavex."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "bpmn" / "robot.bpmn", here / "bpmn" / "robot.bpmn"):
        if candidate.is_file():
            return candidate
    raise ExecutiveError(f"the robot diagram bpmn/robot.bpmn was not found next to {here}")


SPIFF_NS = "http://spiffworkflow.org/bpmn/schema/1.0/core"
BPMN_NS = "http://www.omg.org/spec/BPMN/20100524/MODEL"


def check_ids(path: Path, xml: bytes) -> None:
    """Reject extension ids equal to element ids: SpiffWorkflow 3.2 then misreads sequence flows."""
    try:
        root = etree.fromstring(xml)
    except etree.XMLSyntaxError as exc:
        raise InvalidInput(str(path), f"not well-formed XML: {exc}") from exc
    element_ids = {e.get("id") for e in root.iter(f"{{{BPMN_NS}}}*") if e.get("id")}
    clashes = sorted({e.get("id") for e in root.iter(f"{{{SPIFF_NS}}}*") if e.get("id")} & element_ids)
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
    check_ids(path, xml)
    parser = RobotParser(validator=VALIDATOR)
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
