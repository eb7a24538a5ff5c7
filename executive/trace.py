"""What the team actually did, as ``cavex-plan/1`` files that the checker can judge.

Each robot records where it stood at every plan step it executed and which
messages of that step it got acknowledged.  :func:`executed_phases` joins the
records of all robots into one plan per phase of a cycle, with the numbers
recomputed, so ``check_plan(phase.problem, executed)`` verifies the execution.
"""

from __future__ import annotations

from collections.abc import Iterable

from planner.cycle import CyclePlan
from planner.extract import build_plan
from planner.plan import Communication, Plan, SolverInfo
from planner.problem import Problem

__all__ = ["executed_phases", "executed_phase"]


def executed_phase(
    problem: Problem,
    horizon: int,
    offset: int,
    cycle: int,
    records: Iterable[tuple[str, list[dict], list[dict]]],
) -> Plan:
    """The executed plan of one phase: steps ``offset .. offset + horizon`` of ``cycle``."""
    trajectories: dict[str, list[str]] = {}
    comms: list[Communication] = []
    for robot, trace, sent in records:
        if robot not in problem.by_id:
            continue
        at = {r["k"]: r["at"] for r in trace if r["cycle"] == cycle}
        path: list[str] = []
        last = problem.by_id[robot].start
        for t in range(horizon + 1):
            last = at.get(offset + t, last)
            path.append(last)
        trajectories[robot] = path
        seen = set()
        for s in sent:
            key = (s["k"], s["to"], s["info"])
            if s["cycle"] == cycle and offset <= s["k"] <= offset + horizon and key not in seen:
                seen.add(key)
                comms.append(Communication(t=s["k"] - offset, sender=robot, receiver=s["to"], info=s["info"]))
    comms.sort(key=lambda c: (c.t, c.sender, c.receiver, c.info))
    return build_plan(problem, trajectories, comms, SolverInfo(name="executed", status="feasible", seconds=0.0))


def executed_phases(cycle: CyclePlan, records: list[tuple[str, list[dict], list[dict]]]) -> tuple[Plan, Plan | None]:
    """The executed pre- and post-exploration plans of ``cycle`` from every robot's records."""
    pre = executed_phase(cycle.pre.problem, cycle.pre.plan.horizon, 0, cycle.cycle, records)
    post = None
    if cycle.post.plan is not None:
        post = executed_phase(cycle.post.problem, cycle.post.plan.horizon, cycle.timing.post_start, cycle.cycle, records)
    return pre, post
