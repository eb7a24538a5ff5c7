"""The suite's order: its slowest work first, so that the xdist workers end together.

``python3 tasks.py test`` runs ``pytest -n 3 --dist loadgroup --no-loadscope-reorder``:
xdist hands each worker one unit of work at a time, in collection order. A unit
is one test, or all the tests of a module that use a module- or class-scoped
fixture (marked ``xdist_group``: the fixture is built once, on one worker).
This plugin orders the units by the seconds they took in a recorded run,
longest first (the longest-processing-time rule); a unit not recorded counts
as 0 and keeps its place after them. Tests within a unit keep their order.

The record is ``tests/data/test-durations.json`` (``cavex-test-durations/1``,
docs/formats.md); ``pytest --record-durations FILE`` writes a new one from the
run it is given: setup + call + teardown of every test that took at least
0.5 s, and the CPU seconds it cost (its worker's and the processes it waited
for: ``getrusage`` of the worker and of its children), which is what the
suite's length on two cores comes down to. Without the file the order is pytest's own.
"""

from __future__ import annotations

import json
import resource
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

__all__ = ["DURATIONS", "FORMAT", "unit_of"]

DURATIONS = Path(__file__).resolve().parent / "data" / "test-durations.json"
"""The recorded seconds of the slow tests."""
FORMAT = "cavex-test-durations/1"
SHARED_SCOPES = {"module", "class", "package"}
"""Fixture scopes whose tests must run on one worker for the fixture to be built once."""
_RECORDED_AT_LEAST = 0.5

_seconds: defaultdict[str, float] = defaultdict(float)
_cpu: dict[str, float] = {}
_CPU = "cpu_seconds"


def _cpu_now() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--record-durations", metavar="FILE", default=None,
                     help="write each slow test's seconds to FILE (cavex-test-durations/1), for tests/data/test-durations.json")


def _shares_a_fixture(item: pytest.Item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(d.scope in SHARED_SCOPES for defs in info.name2fixturedefs.values() for d in defs)


def unit_of(item: pytest.Item) -> str:
    """The unit ``item`` is scheduled in: its module's path where it uses a shared fixture, else its own node id."""
    return item.nodeid.split("::", 1)[0] if _shares_a_fixture(item) else item.nodeid


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    units = {it.nodeid: unit_of(it) for it in items}
    for it in items:
        if units[it.nodeid] != it.nodeid:
            it.add_marker(pytest.mark.xdist_group(units[it.nodeid]))
    if not DURATIONS.exists():
        return
    tests: dict[str, float] = json.loads(DURATIONS.read_text(encoding="utf-8")).get("tests", {})
    weight: defaultdict[str, float] = defaultdict(float)
    first: dict[str, int] = {}
    for i, it in enumerate(items):
        weight[units[it.nodeid]] += tests.get(it.nodeid, 0.0)
        first.setdefault(units[it.nodeid], i)
    items.sort(key=lambda it: (-weight[units[it.nodeid]], first[units[it.nodeid]]))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item) -> Any:
    if item.config.getoption("--record-durations") is None:
        yield
        return
    began = _cpu_now()
    item.user_properties.append((_CPU, began))  # replaced by the cost once the teardown's report is made
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    if call.when == "teardown":
        for i, (key, value) in enumerate(item.user_properties):
            if key == _CPU:
                item.user_properties[i] = (_CPU, round(_cpu_now() - float(value), 2))
    yield


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    _seconds[report.nodeid] += report.duration
    if report.when == "teardown":
        for key, value in report.user_properties:
            if key == _CPU:
                _cpu[report.nodeid] = float(value)


def pytest_sessionfinish(session: pytest.Session) -> None:
    target = session.config.getoption("--record-durations")
    if target is None or hasattr(session.config, "workerinput"):  # the controller writes, not each xdist worker
        return
    slow = {k: round(v, 1) for k, v in sorted(_seconds.items(), key=lambda kv: -kv[1]) if v >= _RECORDED_AT_LEAST}
    cpu = {k: round(_cpu[k], 1) for k in slow if k in _cpu}
    record: dict[str, Any] = {"format": FORMAT, "tests": slow, "cpu": cpu}
    Path(target).write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
