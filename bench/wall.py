"""The real stack's wall time against its own mission clock: how long ``cavex run`` takes beyond what its steps say.

Usage (from the repository root)::

    .venv/bin/python bench/wall.py [--time-scale 0.05] [--json bench/results/wall.json]

For each case ``cavex run`` flies the mission (real processes, Zenoh, the
simulated radio) at ``--time-scale``. Its mission clock (``mission_seconds``:
the steps at the world's ``step_seconds`` plus the plans waited for) times the
time scale is the least wall time the mission can take: the physical bound.
The table gives the wall time, that bound and their ratio, and the steps, to
show that the processes run the simulator's mission (same steps) and where
the wall time goes beyond it (engine overhead, messages, timers that hold a
robot that is done). The JSON also holds the machine's load before and after.
"""

from __future__ import annotations

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(_ROOT)

import argparse
import json
import os
import subprocess
import tempfile
import time
from typing import Any

from rich.console import Console
from rich.table import Table

from planner.files import write_json
from sim.result import MissionResult

CASES: list[dict[str, Any]] = [
    {"world": "cave20", "seed": 3, "robots": 3},
    {"world": "cave60", "seed": 3, "robots": 3},
    {"world": "cave100", "seed": 1, "robots": 4},
]
"""The missions: generated caves the tests and examples use, small enough to fly in well under a minute each."""
CAVEX = Path(sys.executable).with_name("cavex")


def fly(case: dict[str, Any], time_scale: float, folder: Path) -> dict[str, Any]:
    """One mission of ``cavex run``; its figures."""
    scenario = {"format": "cavex-scenario/1", "name": "wall", **case, "time_scale": time_scale}
    (folder / "scenario.json").write_text(json.dumps(scenario))
    began = time.monotonic()
    done = subprocess.run([str(CAVEX), "run", str(folder / "scenario.json"), "--json", str(folder / "result.json"),
                           "--out-dir", str(folder / "logs")], capture_output=True, text=True, check=False)
    wall = time.monotonic() - began
    row: dict[str, Any] = {**case, "exit": done.returncode, "launcher_seconds": round(wall, 2)}
    if not (folder / "result.json").exists():
        return row | {"error": done.stderr.strip()[-500:]}
    r = MissionResult.model_validate_json((folder / "result.json").read_text())
    bound = r.mission_seconds * time_scale
    return row | {"complete": r.complete, "steps": r.steps, "home_step": r.home_step, "cycles": r.cycles,
                  "mission_seconds": r.mission_seconds, "bound_seconds": round(bound, 2),
                  "wall_seconds": r.wall_seconds, "ratio": round(r.wall_seconds / bound, 2) if bound > 0 else None}


def run(time_scale: float) -> dict[str, Any]:
    """Every case, with the load before and after."""
    load_before = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="cavex-wall-") as tmp:
        for i, case in enumerate(CASES):
            folder = Path(tmp) / f"case{i + 1}"
            folder.mkdir()
            rows.append(fly(case, time_scale, folder))
    return {"time_scale": time_scale, "cases": rows, "load_before": [round(x, 2) for x in load_before],
            "load_after": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    p.add_argument("--time-scale", type=float, default=0.05, help="wall seconds per mission second (default 0.05)")
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args(argv)
    if args.time_scale <= 0:
        p.error("--time-scale must be positive")
    result = run(args.time_scale)
    table = Table(title=f"cavex run at time scale {args.time_scale:g}: wall time against the mission clock")
    for col in ("world", "robots", "exit", "data step", "home step", "cycles", "mission s", "bound s", "wall s", "x bound"):
        table.add_column(col, justify="left" if col == "world" else "right")
    for r in result["cases"]:
        if "steps" not in r:
            table.add_row(r["world"], str(r["robots"]), str(r["exit"]), "no result", "", "", "", "", "", "")
            continue
        table.add_row(r["world"], str(r["robots"]), str(r["exit"]), str(r["steps"]), str(r["home_step"]), str(r["cycles"]),
                      f"{r['mission_seconds']:.1f}", f"{r['bound_seconds']:.2f}", f"{r['wall_seconds']:.2f}", f"{r['ratio']}")
    Console(width=120).print(table)
    if args.json is not None:
        write_json(args.json, result)
    return 0 if all(r.get("exit") == 0 for r in result["cases"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
