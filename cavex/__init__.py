"""cavex: plan and execute information-consistent cave exploration missions.

The distribution has four packages: ``planner`` (models, MILP, checker),
``executive`` (the per-robot BPMN engine), ``sim`` (caves, radio, launcher)
and this one, which holds the shared exception tree and the command line.
"""

from cavex.errors import (
    CavexError,
    DecodeError,
    ExecutiveError,
    FieldError,
    InfeasibleProblem,
    InvalidInput,
    InvalidPlan,
    SolverError,
    TransportError,
    UnknownOperation,
    UnknownRobot,
    Violation,
)

__all__ = [
    "CavexError",
    "DecodeError",
    "ExecutiveError",
    "FieldError",
    "InfeasibleProblem",
    "InvalidInput",
    "InvalidPlan",
    "SolverError",
    "TransportError",
    "UnknownOperation",
    "UnknownRobot",
    "Violation",
]
__version__ = "0.1.0"
