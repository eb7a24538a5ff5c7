"""cavex: plan and execute information-consistent cave exploration missions.

This package is the shared base every other imports: the one exception tree
(:mod:`cavex.errors`), every default of a mission, written once
(:mod:`cavex.defaults`), identifiers (:mod:`cavex.ids`), text files
(:mod:`cavex.textfile`), checks of a command's input (:mod:`cavex.checks`),
the closest known name to a misspelt one (:mod:`cavex.spelling`) and lazily
loaded package names (:mod:`cavex.lazy`). ``python -m cavex``
(:mod:`cavex.__main__`) runs the command line.
It imports none of the layers above it. The layers, each importing only those
before it (``tests/test_layers.py``): ``planner`` (models, MILP, checker) <
``executive`` (the per-robot BPMN executive) < ``sim`` (the simulated world) <
``sim.experiments`` (sweeps, comparisons, baselines) < ``monitor`` <
``cavex.cli`` (the command line, the top).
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
