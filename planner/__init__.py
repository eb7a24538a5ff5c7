"""The planner: network, problem and plan models, the MILP, the independent checker.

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
"""

from planner.files import dump_model, load_plan, load_problem, write_json
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from planner.plan import Communication, Cost, Plan, SolverInfo
from planner.problem import MASTER, Collision, Connectivity, Frontier, Problem, Robot, frontier_reward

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
