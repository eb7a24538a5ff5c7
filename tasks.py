#!/usr/bin/env python3
"""Set up and run cavex with nothing but Python 3.11 and pip.

``python3 tasks.py demo`` creates ``.venv`` (first use only), installs cavex
into it and runs the main job on the built-in scenario.
``python3 tasks.py test`` does the same set-up and runs the whole test suite
on three pytest-xdist workers (``-n 3``, the slowest tests first: tests/slowest_first.py;
give ``-n N`` to choose, ``-n 0`` for none).
Any further arguments are passed on (``python3 tasks.py test -k checker``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
STAMP = VENV / ".cavex-installed"
TOOLS = ROOT / ".tools"
NPM_PACKAGES = ["bpmn-moddle@10", "bpmnlint@11", "bpmn-js@18"]


def _run(*cmd: str | Path, **kw: Any) -> None:
    rc = subprocess.call([str(c) for c in cmd], **kw)
    if rc != 0:
        sys.exit(rc)


def _python_env() -> Path:
    """Create the virtual environment and (re)install cavex when its metadata changed."""
    py = BIN / "python"
    if not py.exists():
        print("cavex: creating .venv", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if not STAMP.exists() or STAMP.read_text() != digest:
        print("cavex: installing into .venv (first use takes a minute)", flush=True)
        _run(py, "-m", "pip", "install", "-q", "--disable-pip-version-check", "-e", f"{ROOT}[test]")
        STAMP.write_text(digest)
    return py


def _node_tools() -> None:
    """Install the BPMN linters from the npm registry into the ignored .tools folder."""
    if shutil.which("npm") is None:
        print("cavex: npm not found, BPMN lint tests will be skipped", flush=True)
        return
    marker = TOOLS / "node_modules" / ".cavex-installed"
    want = " ".join(NPM_PACKAGES)
    if marker.exists() and marker.read_text() == want:
        return
    TOOLS.mkdir(exist_ok=True)
    if not (TOOLS / "package.json").exists():
        (TOOLS / "package.json").write_text('{"name": "cavex-tools", "private": true}\n')
    print("cavex: installing bpmn-moddle, bpmnlint and bpmn-js with npm", flush=True)
    rc = subprocess.call(["npm", "install", "--no-audit", "--no-fund", "--silent", *NPM_PACKAGES], cwd=TOOLS)
    if rc == 0:
        marker.write_text(want)
    else:
        print("cavex: npm install failed, BPMN lint tests will be skipped", flush=True)


def main(argv: list[str]) -> None:
    if not argv or argv[0] not in {"demo", "test"}:
        print(__doc__)
        sys.exit(2)
    job, rest = argv[0], argv[1:]
    py = _python_env()
    if job == "demo":
        _run(BIN / "cavex", "demo", *rest, cwd=ROOT)
    else:
        _node_tools()
        given = any(a == "-n" or a.startswith(("-n", "--numprocesses", "--dist")) for a in rest)
        # three workers on two cores: the process tests wait for their robots most of the time (a mission's processes
        # use about half a core), so a third worker keeps both cores busy; the slowest work first (tests/slowest_first.py)
        workers = [] if given else ["-n", "3", "--dist", "loadgroup", "--no-loadscope-reorder"]
        _run(py, "-m", "pytest", *workers, *rest, cwd=ROOT)


if __name__ == "__main__":
    main(sys.argv[1:])
