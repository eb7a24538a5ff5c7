"""The planner: network, problem and plan models, the MILP, the independent checker.

Modules
-------
planner.network, planner.problem, planner.plan, planner.validation, planner.files
    the models of the spec (network, problem, plan), their path-named errors and their files.
planner.check, planner.assembly
    the independent checker of spec section 3; a plan put together from trajectories and messages.
planner.milp, planner.reach, planner.heuristics, planner.durations
    the MILP (its formulation, solvers and horizon search), the safe pruning of the time-expanded graph,
    the quick trajectories (MIP starts and fallback), moves that take several steps.
planner.cycle, planner.cycle_plan, planner.phases, planner.schedule, planner.homing
    one mission cycle: its file formats, the two problems it poses, the one schedule it is executed by,
    the last plan home.
planner.clustering
    large caves: small local problems patched into whole-network plans.
planner.draw
    pictures of networks and plans.

Offers
------
Network, Problem, Plan and their parts
    pydantic models of ``cavex-problem/1`` and ``cavex-plan/1`` (``spec/README.md``).
load_problem, load_plan, write_json
    file I/O whose errors name the file and the field path.
check_plan
    the independent checker of spec section 3 (never calls the solver).
solve
    the information-consistent MILP (pulp with HiGHS or CBC).

The names below are imported on first use (PEP 562), so that importing one
light submodule (``planner.validation``, say) does not pull in networkx and
every model: a robot process starts faster and smaller.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cavex.lazy import lazy_exports

if TYPE_CHECKING:
    from planner.files import dump_model, load_plan, load_problem, write_json
    from planner.network import CommunicationEdge, Location, MobilityEdge, Network
    from planner.plan import Communication, Cost, Plan, SolverInfo
    from planner.problem import MASTER, Collision, Connectivity, Frontier, Problem, Robot, frontier_reward

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(["dump_model", "load_plan", "load_problem", "write_json"], "planner.files"),
    **dict.fromkeys(["CommunicationEdge", "Location", "MobilityEdge", "Network"], "planner.network"),
    **dict.fromkeys(["Communication", "Cost", "Plan", "SolverInfo"], "planner.plan"),
    **dict.fromkeys(
        ["MASTER", "Collision", "Connectivity", "Frontier", "Problem", "Robot", "frontier_reward"], "planner.problem"
    ),
}
"""Each public name and the submodule that defines it."""

__all__ = [
    "MASTER",
    "Collision",
    "Communication",
    "CommunicationEdge",
    "Connectivity",
    "Cost",
    "Frontier",
    "Location",
    "MobilityEdge",
    "Network",
    "Plan",
    "Problem",
    "Robot",
    "SolverInfo",
    "dump_model",
    "frontier_reward",
    "load_plan",
    "load_problem",
    "write_json",
]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
