"""What the team actually did, as ``cavex-plan/1`` files that the checker can judge.

Each robot records where it stood at every plan step it executed and which
messages of that step it got acknowledged.  :func:`executed_phases` joins the
records of all robots into one plan per phase of a cycle, with the numbers
recomputed, so ``check_plan(phase.problem, executed)`` verifies the execution.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Literal

from planner.assembly import build_plan
from planner.cycle_plan import CyclePlan
from planner.plan import Communication, Plan, SolverInfo
from planner.schedule import CycleSchedule

__all__ = ["executed_phase", "executed_phases", "executed_walks"]


def executed_phase(
    schedule: CycleSchedule,
    phase: Literal["pre", "post"],
    records: Iterable[tuple[str, list[dict[str, Any]], list[dict[str, Any]]]],
) -> Plan:
    """The executed plan of one phase of ``schedule``'s cycle.

    A robot's step t is where it stood at the cycle step at which the schedule
    has it execute that plan step; outside its part of the plan it stays where
    its previous step left it, as the plan says.
    """
    problem = (schedule.cycle.pre if phase == "pre" else schedule.cycle.post).problem
    plan = schedule.pre if phase == "pre" else schedule.post
    assert plan is not None
    cycle = schedule.cycle.cycle
    trajectories: dict[str, list[str]] = {}
    comms: list[Communication] = []
    for robot, trace, sent in records:
        if robot not in problem.by_id:
            continue
        at = {r["k"]: r["at"] for r in trace if r["cycle"] == cycle}
        path: list[str] = []
        last = problem.by_id[robot].start
        steps: dict[int, int] = {}
        for t in range(plan.horizon + 1):
            k = schedule.phase_step(phase, robot, t)
            if k is not None:
                steps[k] = t
                last = at.get(k, last)
            path.append(last)
        trajectories[robot] = path
        seen = set()
        for s in sent:
            key = (s["k"], s["to"], s["info"])
            if s["cycle"] == cycle and s["k"] in steps and key not in seen:
                seen.add(key)
                comms.append(Communication(t=steps[s["k"]], sender=robot, receiver=s["to"], info=s["info"]))
    comms.sort(key=lambda c: (c.t, c.sender, c.receiver, c.info))
    return build_plan(problem, trajectories, comms, SolverInfo(name="executed", status="feasible", seconds=0.0))


def executed_walks(cycle: CyclePlan, records: Iterable[tuple[str, list[dict[str, Any]], list[dict[str, Any]]]]) -> dict[str, int]:
    """How long each explorer's walk took in a homeward cycle, read off its records.

    An explorer records no step while it walks; its first record after the
    walk's start is the cycle step at which it rejoined the post plan.
    """
    if not cycle.homeward:
        return {}
    out = {}
    for robot, trace, _sent in records:
        a = cycle.explorer(robot)
        after = [r["k"] for r in trace if r["cycle"] == cycle.cycle and a is not None and r["k"] > a.start]
        if a is not None and after:
            out[robot] = min(after) - a.start
    return out


def executed_phases(
    cycle: CyclePlan, records: list[tuple[str, list[dict[str, Any]], list[dict[str, Any]]]]
) -> tuple[Plan, Plan | None]:
    """The executed pre- and post-exploration plans of ``cycle`` from every robot's records."""
    schedule = CycleSchedule(cycle, walks=executed_walks(cycle, records))
    pre = executed_phase(schedule, "pre", records)
    post = executed_phase(schedule, "post", records) if cycle.post.plan is not None else None
    return pre, post
