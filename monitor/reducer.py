"""The one state reducer of the monitor: events in, the mission's state out.

:func:`apply` folds one event (see :mod:`monitor.logs`) into a
:class:`MissionState`; nothing else changes a state, it reads no clock and
does no I/O, so the state at time t is the fold of every event up to t, for a
finished mission read from its log folder and for a live one alike.
:class:`monitor.timeline.Timeline` keeps snapshots of it for seeking.

The events it reads, by ``kind``:

``task``
    a robot's BPMN engine: ``task_event`` ``started``, ``finished``,
    ``cancelled``, ``error`` of one task (``task`` its id, ``element`` the BPMN
    element id); ``completed`` when the robot's workflow ends. A robot is *in*
    the tasks (and waiting catch events) started and not yet ended.
``move_finished``, ``explored``, ``walked_home`` (``at``), ``position`` (``location``)
    where a robot arrived; ``move_started`` (``to``) where it is heading.
``planned`` (base station), ``plan_received`` (robots)
    the robot holds the plan ``m`` of ``cycle``: its labels start again from
    its own, ``m`` and what it was given with the plan.
``received``
    a robot accepted a plan (label ``m``) or a piece of information (``label``).
``information``
    at the base station (with ``step``): a map fragment merged; elsewhere a
    robot stored what it explored.
``base_map``
    the base station's known map (locations, edges) and open frontiers, when it plans.
``radio``
    one decision of the radio (``forward`` or ``drop``, with ``reason``).
``rejected``, ``forged``
    a message refused by a robot's authentication, or found forged by a
    monitor holding the mission key.
``lost``, ``killed``, ``crashed``, ``restarted``, ``restored``
    a teammate given up, and the launcher's kills and restarts.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

__all__ = ["MASTER", "MissionState", "RobotState", "apply", "fold", "is_activity"]

MASTER = "m"
"""The label of the plan (as in the planner and on the wire)."""

_ACTIVITY_SUFFIXES = ("Task", "SubProcess", "CallActivity", "Transaction", "IntermediateCatchEvent")
_ENDS = frozenset({"finished", "cancelled", "error"})
_ARRIVALS = {"move_finished": "at", "explored": "at", "walked_home": "at", "position": "location"}


def is_activity(type_name: Any) -> bool:
    """Whether a BPMN element type is one a robot is *in* while it runs: tasks, sub-processes, waiting catch events.

    Gateways, start, end, throw and boundary events pass in an instant (a
    boundary event that fires moves the robot on to its flow).
    """
    return isinstance(type_name, str) and type_name.endswith(_ACTIVITY_SUFFIXES)


@dataclass
class RobotState:
    """One robot at one time, as its events tell it."""

    robot: str
    active: dict[str, str] = field(default_factory=dict)
    """Running task id -> BPMN element id."""
    location: str | None = None
    moving_to: str | None = None
    cycle: int = 0
    """The cycle of the latest plan it holds (0: none yet)."""
    labels: set[str] = field(default_factory=set)
    fresh: set[str] = field(default_factory=set)
    """Labels accepted since its latest plan message: they belong to the cycle that plan starts."""
    status: str = "starting"
    """``starting``, ``running``, ``done`` (its workflow ended), ``down`` (killed, crashed) or ``lost``."""
    rejected: int = 0
    moves: int = 0

    def copy(self) -> RobotState:
        return RobotState(self.robot, dict(self.active), self.location, self.moving_to, self.cycle,
                          set(self.labels), set(self.fresh), self.status, self.rejected, self.moves)


@dataclass
class MissionState:
    """The whole mission at one time: every robot, the base station's map, what the radio did."""

    robots: dict[str, RobotState] = field(default_factory=dict)
    time: float | None = None
    """Epoch time of the last event folded in."""
    applied: int = 0
    cycle: int = 0
    """The base station's latest plan."""
    final: bool = False
    """The base station planned no more exploration: the mission is over."""
    known: dict[str, Any] = field(default_factory=dict)
    """Locations the base station knows -> their xy (``None`` when only the id is known)."""
    edges: list[list[str]] = field(default_factory=list)
    frontiers: list[str] = field(default_factory=list)
    known_count: int | None = None
    frontier_count: int | None = None
    deliveries: int = 0
    delivered_locations: int = 0
    counts: Counter[str] = field(default_factory=Counter)
    """Radio decisions (``forward``, ``drop``), ``rejected`` and ``forged`` messages."""
    lost: dict[str, int] = field(default_factory=dict)
    """Robots the base station gave up, and in which cycle."""

    def robot(self, rid: str) -> RobotState:
        r = self.robots.get(rid)
        if r is None:
            r = self.robots[rid] = RobotState(rid, labels={rid})
        return r

    def copy(self) -> MissionState:
        return MissionState(
            {k: r.copy() for k, r in self.robots.items()}, self.time, self.applied, self.cycle, self.final,
            dict(self.known), list(self.edges), list(self.frontiers), self.known_count, self.frontier_count,
            self.deliveries, self.delivered_locations, Counter(self.counts), dict(self.lost),
        )


def _task(state: MissionState, e: dict[str, Any]) -> None:
    r = state.robot(e["robot"])
    what = e.get("task_event")
    if what == "completed":
        r.active.clear()
        r.status = "done"
        return
    tid = e.get("task")
    if not isinstance(tid, str):
        return
    if what == "started" and is_activity(e.get("type")) and isinstance(e.get("element"), str):
        r.active[tid] = e["element"]
        if r.status == "starting":
            r.status = "running"
    elif what in _ENDS:
        r.active.pop(tid, None)


def _new_plan(r: RobotState, cycle: int) -> None:
    r.cycle = max(r.cycle, cycle)
    r.labels = {r.robot, MASTER} | r.fresh


def apply(state: MissionState, e: dict[str, Any]) -> MissionState:
    """Fold one event into ``state`` (changed in place and returned); unknown kinds only advance the clock."""
    kind = e.get("kind")
    rid = e.get("robot")
    state.applied += 1
    state.time = e["time"] if state.time is None else max(state.time, e["time"])
    if kind == "task" and isinstance(rid, str):
        _task(state, e)
    elif kind in _ARRIVALS and isinstance(rid, str):
        r = state.robot(rid)
        at = e.get(_ARRIVALS[kind])
        if isinstance(at, str):
            if kind != "position" and at != r.location:
                r.moves += 1
            r.location, r.moving_to = at, None
    elif kind == "move_started" and isinstance(rid, str):
        state.robot(rid).moving_to = e.get("to")
    elif kind == "planned" and isinstance(rid, str):
        cycle = int(e.get("cycle", 0))
        state.cycle = max(state.cycle, cycle)
        state.final = state.final or bool(e.get("final"))
        state.known_count, state.frontier_count = e.get("known"), e.get("frontiers")
        base = state.robot(rid)
        base.fresh = set()
        _new_plan(base, cycle)
    elif kind == "plan_received" and isinstance(rid, str):
        _new_plan(state.robot(rid), int(e.get("cycle", 0)))
    elif kind == "received" and isinstance(rid, str):
        r = state.robot(rid)
        label = e.get("label")
        if isinstance(label, str):
            if label == MASTER:
                r.fresh = {MASTER}
            else:
                r.fresh.add(label)
            r.labels.add(label)
    elif kind == "information" and isinstance(rid, str):
        if "step" in e:  # the base station merged a fragment
            state.deliveries += 1
            state.delivered_locations += int(e.get("locations", 0))
        label = e.get("label")
        if isinstance(label, str):
            state.robot(rid).labels.add(label)
    elif kind == "base_map":
        state.known = dict(e.get("locations", {}))
        state.edges = [list(x) for x in e.get("edges", [])]
        state.frontiers = list(e.get("frontiers", []))
    elif kind == "radio":
        state.counts[str(e.get("decision"))] += 1
    elif kind in ("rejected", "forged"):
        state.counts[kind] += 1
        if kind == "rejected" and isinstance(rid, str):
            state.robot(rid).rejected += 1
    elif kind == "lost" and isinstance(rid, str):
        mate = e.get("teammate")
        if isinstance(mate, str):
            state.robot(mate).status = "lost"
            if rid == "base":
                state.lost[mate] = int(e.get("cycle", 0))
    elif kind in ("killed", "crashed") and isinstance(rid, str):
        r = state.robot(rid)
        r.status = "down" if kind == "crashed" or e.get("restart", True) else "lost"
        r.active.clear()  # a new life starts its tasks again (a restored engine reports them anew)
    elif kind in ("restarted", "restored") and isinstance(rid, str):
        r = state.robot(rid)
        if r.status in ("down", "starting"):
            r.status = "running"
    return state


def fold(events: list[dict[str, Any]], state: MissionState | None = None) -> MissionState:
    """``state`` (default: empty) with every event folded in, in order."""
    out = state if state is not None else MissionState()
    for e in events:
        apply(out, e)
    return out
