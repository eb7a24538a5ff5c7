"""Where the tests' data files live: ``tests/data``, inside the repository.

``tests/data/spec`` holds the example problems and plans of the format
reference (``docs/formats.md``): ``fork-pre`` and ``fork-post`` with an optimal
plan each, and ``invalid/ruleN-*.plan.json``, plans for ``fork-pre`` that break
rule N. ``tests/data/monitor-battery`` is the log folder of a recorded mission
in which r1 runs the battery example's diagram (its README says how it was made).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DATA", "INVALID_PLANS", "MONITOR_BATTERY", "SPEC_EXAMPLES", "spec_example"]

DATA = Path(__file__).resolve().parent / "data"
SPEC_EXAMPLES = DATA / "spec"
MONITOR_BATTERY = DATA / "monitor-battery"
INVALID_PLANS = sorted((SPEC_EXAMPLES / "invalid").glob("rule*.plan.json"))


def spec_example(name: str) -> tuple[Path, Path]:
    """The problem and plan files of the spec example ``name`` (``fork-pre``, ``fork-post``)."""
    return SPEC_EXAMPLES / f"{name}.problem.json", SPEC_EXAMPLES / f"{name}.plan.json"
