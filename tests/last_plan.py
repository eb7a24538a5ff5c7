"""The mission's last plan, handed to a base station at its last step: where it takes every robot's check-in."""

from __future__ import annotations

from collections.abc import Mapping

from executive.robot.runtime import RobotRuntime
from planner.cycle_plan import CyclePlan, Phase, Timing
from planner.homing import homecoming
from planner.network import Network

__all__ = ["at_the_check_ins"]


def at_the_check_ins(rt: RobotRuntime, network: Network, positions: Mapping[str, str], base: str,
                     cycle: int = 3, start: int = 40) -> None:
    """Give the base station ``rt`` the last plan, cycle ``cycle`` from ``start``: a homecoming from ``positions``.

    It stands at the plan's last step, where it expects every robot of the plan (the check-ins).
    """
    home = homecoming(network, dict(positions), {"base"}, {"base"}, base)
    t = home.plan.horizon
    last = CyclePlan(name="m1", cycle=cycle, base_robot="base", pre=Phase(problem=home.problem, plan=home.plan),
                     exploration=[], post=Phase(problem=home.problem, plan=None),
                     timing=Timing(pre_end=t, exploration_start=t, exploration_end=t, post_start=t, post_end=t))
    with rt.lock:
        rt.new_cycle(cycle, start)
        rt.adopt({"plan": last.model_dump(mode="json", by_alias=True), "start": start, "final": True})
        assert rt.schedule is not None
        rt.k = rt.schedule.last
        rt.begin_exchange()
