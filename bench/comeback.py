"""What a robot that comes back costs: silent-then-back missions on the real stack against the fault-free mission.

Usage (from the repository root)::

    .venv/bin/python bench/comeback.py [--runs 4] [--silence 7] [--json bench/results/comeback.json]

The setup is the one of ``tests/test_silent_robot_processes.py`` (issue 20's
target: a comeback costs at most 1.5x the fault-free steps): cave60, seed 3,
3 robots, budget 1 (four homeward cycles), ``time_scale`` 0.02, ``lost_after`` 4 s and a short grace.
The fault-free mission is the simulator's (``cavex run`` repeats it plan for
plan). In each of ``--runs`` missions of ``cavex run`` r2's radio goes silent
for ``--silence`` seconds from its first exchange after its exploration in
cycle 2, where its partners expect it (a step, so the silence falls at the same
point of the mission whatever the machine's load), long enough to be given up;
then it is heard again. The table gives each run's data step, home step and
cycles and the ratio of its data step to the fault-free one; the JSON also
holds the machine's load before and after.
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
import statistics
import subprocess
import tempfile
import time
from typing import Any

from rich.console import Console
from rich.table import Table

from planner.files import write_json
from sim.mission import Mission
from sim.result import MissionResult
from sim.scenario import Scenario, resolve_world

TARGET = 1.5
"""Issue 20: a comeback costs at most this many times the fault-free steps."""
LIMITS: dict[str, Any] = {"max_wall_seconds": 240, "lost_after": 4.0, "grace_steps": 2, "grace_seconds": 0.5}
SETUP: dict[str, Any] = {"world": "cave60", "seed": 3, "robots": 3, "exploration_steps": 1, "time_scale": 0.02,
                         "limits": LIMITS}
CAVEX = Path(sys.executable).with_name("cavex")


def reference() -> tuple[MissionResult, int]:
    """The fault-free mission, and the mission step of r2's first exchange after its exploration in cycle 2."""
    scenario = Scenario.model_validate(SETUP)
    mission = Mission.from_scenario(scenario, resolve_world(scenario))
    result = mission.run()
    step = mission.exchange_step(2, "r2")
    if step is None:
        raise SystemExit("the setup's cycle 2 has no exchange of r2 after its exploration")
    return result, step


def comeback(at_step: int, silence: float, folder: Path) -> dict[str, Any]:
    """One silent-then-back mission of ``cavex run``; its figures."""
    scenario = {"format": "cavex-scenario/1", "name": "comeback", **SETUP,
                "faults": {"seed": 3, "outages": [{"robot": "r2", "start": at_step, "unit": "steps", "seconds": silence}]}}
    (folder / "scenario.json").write_text(json.dumps(scenario))
    began = time.monotonic()
    done = subprocess.run([str(CAVEX), "run", str(folder / "scenario.json"), "--json", str(folder / "result.json"),
                           "--out-dir", str(folder / "logs")], capture_output=True, text=True, check=False)
    wall = time.monotonic() - began
    if not (folder / "result.json").exists():
        return {"exit": done.returncode, "wall_seconds": round(wall, 1), "error": done.stderr.strip()[-500:]}
    result = MissionResult.model_validate_json((folder / "result.json").read_text())
    return {"exit": done.returncode, "complete": result.complete, "steps": result.steps, "home_step": result.home_step,
            "cycles": result.cycles, "lost": [d.label for d in result.lost_data], "wall_seconds": round(wall, 1)}


def run(runs: int, silence: float) -> dict[str, Any]:
    """The reference and ``runs`` comebacks, with the load before and after."""
    load_before = os.getloadavg()
    ref, at_step = reference()
    rows = []
    with tempfile.TemporaryDirectory(prefix="cavex-comeback-") as tmp:
        for i in range(runs):
            folder = Path(tmp) / f"run{i + 1}"
            folder.mkdir()
            row = comeback(at_step, silence, folder)
            if "steps" in row:
                row["ratio"] = round(row["steps"] / ref.steps, 3)
            rows.append(row)
    ratios = [r["ratio"] for r in rows if "ratio" in r]
    return {"setup": SETUP, "silence_seconds": silence, "silent_from_step": at_step,
            "fault_free": {"steps": ref.steps, "home_step": ref.home_step, "cycles": ref.cycles},
            "runs": rows, "worst_ratio": max(ratios, default=None),
            "mean_ratio": round(statistics.mean(ratios), 3) if ratios else None, "target": TARGET,
            "load_before": [round(x, 2) for x in load_before], "load_after": [round(x, 2) for x in os.getloadavg()],
            "cpus": os.cpu_count()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--silence", type=float, default=7.0,
                   help="seconds r2's radio is silent (given up 4.5 s after it is expected)")
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args(argv)
    if args.runs < 1 or args.silence <= 0:
        p.error("--runs must be at least 1 and --silence positive")
    result = run(args.runs, args.silence)
    ref = result["fault_free"]
    table = Table(title=f"r2 silent for {args.silence:g} s from step {result['silent_from_step']}, then back "
                        f"(fault-free: data step {ref['steps']}, home {ref['home_step']}, {ref['cycles']} cycles)")
    for col in ("run", "exit", "complete", "data step", "home step", "cycles", "x fault-free", "lost", "wall s"):
        table.add_column(col, justify="left" if col in ("run", "lost") else "right")
    for i, r in enumerate(result["runs"], 1):
        if "steps" not in r:
            table.add_row(str(i), str(r["exit"]), "no result", "", "", "", "", r.get("error", "")[:40], f"{r['wall_seconds']}")
            continue
        table.add_row(str(i), str(r["exit"]), str(r["complete"]), str(r["steps"]), str(r["home_step"]), str(r["cycles"]),
                      f"{r['ratio']:.2f}", ",".join(r["lost"]) or "-", f"{r['wall_seconds']}")
    console = Console()
    console.print(table)
    worst = result["worst_ratio"]
    ok = worst is not None and worst <= TARGET and all(r.get("complete") and not r.get("lost") for r in result["runs"])
    verdict = "met" if ok else "NOT met"
    console.print(f"worst {worst}x, mean {result['mean_ratio']}x the fault-free data step; target <= {TARGET:g}x: {verdict}")
    console.print(f"machine: {result['cpus']} CPUs, load {result['load_before']} before, {result['load_after']} after")
    if args.json is not None:
        write_json(args.json, result)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
