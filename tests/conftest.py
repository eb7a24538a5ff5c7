"""Shared fixtures: the spec's example problems and plans (kept in ``tests/data/spec``), a robot waiting for a plan."""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import sysconfig
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import pytest

from tests.datafiles import SPEC_EXAMPLES

pytest_plugins = ["tests.slowest_first"]  # the slowest work first (its docstring says why)


def pytest_configure(config: pytest.Config) -> None:
    """The processes the suite starts keep their compiled bytecode, as an installed cavex has its ``.pyc`` files.

    Where ``PYTHONDONTWRITEBYTECODE`` is set (and no ``PYTHONPYCACHEPREFIX``),
    every robot, world and ``cavex`` process of a test would compile cavex's
    sources again at start-up: about 0.2 s of CPU per process, hundreds of
    processes per run. So the children (and the xdist workers) get a bytecode
    cache in ``.pytest_cache/pycache`` (ignored, inside the repository, nothing
    written beside the sources); the first process to import a module writes
    it there. Only the environment of what this run starts changes.
    """
    _temporary_folders_in_memory(config)
    if "PYTHONPYCACHEPREFIX" in os.environ or not (sys.flags.dont_write_bytecode or os.environ.get("PYTHONDONTWRITEBYTECODE")):
        return  # a cache of the user's choice, or Python's own __pycache__ beside the sources
    cache = config.rootpath / ".pytest_cache" / "pycache"
    cache.mkdir(parents=True, exist_ok=True)
    _installed_bytecode_into(cache)
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    os.environ["PYTHONPYCACHEPREFIX"] = str(cache)


SEEDED = ".installed-bytecode"
"""The marker of a bytecode cache that :func:`_installed_bytecode_into` has filled."""


def _installed_bytecode_into(cache: Path, roots: set[str] | None = None) -> None:
    """Give a new bytecode cache the ``.pyc`` files Python and pip already wrote for the standard library and
    the installed packages, as hard links (a copy where a link cannot be made).

    Under ``PYTHONPYCACHEPREFIX`` Python reads bytecode from the prefix only,
    so without them the xdist workers and the first processes of a run, all
    starting at once, would each compile again the some 3,000 modules of the
    standard library, pydantic, SpiffWorkflow, networkx, numpy and the rest
    that pip had compiled at install time. A ``.pyc`` records its source's
    size and time, so one that no longer matches is compiled again as
    before; Python replaces a cached file by renaming a new one over it, so
    a link's original is never written. Done once per cache (the marker file).
    ``roots``: the folders to take them from (default: the interpreter's library folders).
    """
    marker = cache / SEEDED
    if marker.exists():
        return
    tag = sys.implementation.cache_tag
    if tag is None:
        return
    suffix = f".{tag}.pyc"  # not the .opt-1/.opt-2 files of -O
    if roots is None:
        roots = {sysconfig.get_path(name) for name in ("stdlib", "platstdlib", "purelib", "platlib")}
    for root in sorted(r for r in roots if r and Path(r).is_dir()):
        for folder, dirs, files in os.walk(root):
            if Path(folder).name != "__pycache__":
                # the standard library's own tests, and the base interpreter's packages (a venv does not see them)
                dirs[:] = [d for d in dirs if d not in ("site-packages", "dist-packages", "test")]
                continue
            dirs.clear()
            target = cache / Path(folder).parent.relative_to(Path(folder).anchor)
            made = False
            for name in files:
                if not name.endswith(suffix):
                    continue
                if not made:
                    target.mkdir(parents=True, exist_ok=True)
                    made = True
                source, dest = Path(folder) / name, target / name
                if dest.exists():
                    continue
                try:
                    os.link(source, dest)
                except OSError:
                    with contextlib.suppress(OSError):
                        shutil.copy2(source, dest)
    marker.write_text("the .pyc files of the standard library and the installed packages are linked in\n")


MEMORY_TEMP_ROOT = Path("/dev/shm")
"""Where ``tmp_path`` folders go when nobody chose: a RAM file system on Linux."""
MEMORY_TEMP_FREE = 2 * 1024**3
"""Bytes it must have free (one run's folders take some 100-200 MB; pytest keeps the last three runs')."""


def _temporary_folders_in_memory(config: pytest.Config) -> None:
    """``tmp_path`` (and so every mission's log folder and checkpoints) in ``/dev/shm``, where pytest's default is on disk.

    A robot process writes its checkpoint, and fsyncs it and its folder, at
    every change (executive/robot/checkpoint.py): on a disk each fsync waits
    for it, some 10 ms on a quiet machine and much more while three xdist
    workers' missions all write at once; in memory it returns at once. What
    the processes do, write and read is the same, only the waits go (a
    SIGKILL keeps the page cache on either: the fsync is for power cuts).
    Left alone where the user chose a place (``--basetemp``,
    ``PYTEST_DEBUG_TEMPROOT``, ``TMPDIR``) or where ``/dev/shm`` is missing,
    not writable or short of space. Set in the controller before the xdist
    workers start, so they inherit it (their folders are the controller's
    ``basetemp/popen-gwN``).
    """
    if config.getoption("basetemp", None) or "PYTEST_DEBUG_TEMPROOT" in os.environ or "TMPDIR" in os.environ:
        return
    try:
        free = os.statvfs(MEMORY_TEMP_ROOT)
    except OSError:
        return
    if os.access(MEMORY_TEMP_ROOT, os.W_OK) and free.f_bavail * free.f_frsize >= MEMORY_TEMP_FREE:
        os.environ["PYTEST_DEBUG_TEMPROOT"] = str(MEMORY_TEMP_ROOT)


@pytest.fixture
def examples() -> Path:
    """The folder of the spec's example problems and plans."""
    return SPEC_EXAMPLES


class WaitingRobot(NamedTuple):
    """r1 of team (base, r1, r2) on an in-memory network, its workflow at 'Wait for plan' of cycle 1."""

    rt: Any
    host: Any
    world: Any
    net: Any


@pytest.fixture
def waiting() -> Iterator[WaitingRobot]:
    """r1 of team (base, r1, r2) on cave12 (seed 3), stepped by hand until it waits for a plan."""
    from executive.comm.transport import InMemoryNetwork
    from executive.robot.host import RobotHost
    from executive.robot.runtime import RobotConfig, RobotRuntime
    from sim.body import SimulatedBody
    from sim.cave import generate_cave

    world = generate_cave(12, seed=3)
    net = InMemoryNetwork()
    rt = RobotRuntime(RobotConfig(robot="r1", mission="m1", team=("base", "r1", "r2")), net.attach("r1", "m1"),
                      SimulatedBody(world.network, "r1", world.base))
    host = RobotHost(rt)
    host.start()
    for _ in range(50):
        host.step()
        if any(t.info.get("kind") == "plan" for t in host.engine.pending()):
            break
    else:
        pytest.fail(f"r1 never waited for a plan: {[t.info for t in host.engine.pending()]}")
    try:
        yield WaitingRobot(rt, host, world, net)
    finally:
        net.close()
