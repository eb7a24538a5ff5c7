"""``cavex run``: a whole mission as separate OS processes talking over Zenoh.

The launcher opens a Zenoh router session on a free 127.0.0.1 port, starts the
world process (ground truth, moves, sensing and the radio medium, which judges
every message at the step it was sent) and one process per robot, the base
station included.  It shows progress from the base station's event log, stops
every process at the end or on failure (never leaving orphans), and writes the
``cavex-mission/1`` result.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cavex.errors import CavexError, ExecutiveError
from planner.cycle import CyclePlan
from planner.files import write_json
from sim.mission import LostData, MissionResult, plan_summaries
from sim.scenario import Scenario, resolve_world

__all__ = ["run_scenario", "mission_result"]


def _cavex(*args: str) -> list[str]:
    return [sys.executable, "-m", "cavex", *args]


def mission_result(
    scenario: Scenario, world_name: str, total: int, base_at: str, summaries: dict[str, dict[str, Any]], wall: float, events: str | None
) -> MissionResult:
    """The ``cavex-mission/1`` result from every robot's summary file (the base station's decides the numbers)."""
    base = summaries.get("base", {})
    cycles = [CyclePlan.model_validate(c) for c in base.get("cycles", [])]
    known = len(base.get("known", []))
    lost = [LostData(label=r, reason=s.get("error") or "robot did not finish") for r, s in summaries.items() if not s.get("completed")]
    for rid in scenario.team():
        if rid not in summaries:
            lost.append(LostData(label=rid, reason="robot process wrote no summary"))
    return MissionResult(
        world=world_name,
        robots=scenario.robots,
        seed=scenario.seed,
        locations_total=total,
        locations_known_at_base=known,
        complete=known == total and not base.get("frontiers", True) and all(s.get("completed") for s in summaries.values()),
        robots_home=all(s.get("at") == base_at for r, s in summaries.items() if r != "base") and len(summaries) == len(scenario.team()),
        steps=int(base.get("steps", 0)),
        cycles=len(cycles),
        transitions={r: int(s.get("moves") or 0) for r, s in sorted(summaries.items()) if r != "base"},
        plans=plan_summaries(cycles),
        planning_seconds_total=round(float(base.get("planning_seconds", 0.0)), 3),
        wall_seconds=round(wall, 3),
        lost_data=lost,
        events=events,
    )


def _stop(procs: list[subprocess.Popen[bytes]], grace: float = 5.0) -> None:
    """SIGTERM every process that still runs, then SIGKILL what does not exit in time."""
    for p in procs:
        if p.poll() is None:
            try:
                p.send_signal(signal.SIGTERM)
            except ProcessLookupError:  # pragma: no cover
                pass
    deadline = time.monotonic() + grace
    for p in procs:
        left = max(0.1, deadline - time.monotonic())
        try:
            p.wait(left)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _cycles_planned(path: Path) -> int:
    """How many cycles the base station has planned so far, from its event log."""
    cycles = 0
    try:
        with open(path, encoding="utf-8") as f:
            for line in f:
                try:
                    e = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if e.get("kind") == "planned":
                    cycles = max(cycles, int(e.get("cycle", 0)))
    except FileNotFoundError:
        pass
    return cycles


def run_scenario(
    scenario: Scenario,
    scenario_file: Path,
    log_dir: Path,
    base_dir: Path | None = None,
    progress: Callable[[int, str], None] | None = None,
) -> MissionResult:
    """Run ``scenario`` as one process per robot; always stops every process it started."""
    from sim.hub import start_router
    from sim.world_service import wait_for_world

    log_dir.mkdir(parents=True, exist_ok=True)
    world = resolve_world(scenario, base_dir)
    world_file = log_dir / "world.json"
    write_json(world_file, world)
    mission = f"{scenario.name}-{os.getpid()}"
    scenario_copy = log_dir / "scenario.json"
    data = scenario.model_dump(mode="json", exclude_none=True)
    data["world"] = str(world_file.resolve())
    scenario_copy.write_text(json.dumps(data, indent=1))
    faults_args: list[str] = []
    if scenario.faults is not None:
        faults_file = log_dir / "faults.json"
        faults_file.write_text(scenario.faults.model_dump_json())
        faults_args = ["--faults", str(faults_file)]
    began = time.monotonic()
    procs: list[subprocess.Popen[bytes]] = []

    def terminated(signum: int, _frame: object) -> None:
        raise SystemExit(128 + signum)  # unwinds through the finally below, which stops every process

    previous = signal.signal(signal.SIGTERM, terminated) if threading.current_thread() is threading.main_thread() else None
    session, endpoint = start_router()
    try:
        team = scenario.team()
        world_cmd = _cavex(
            "world", str(world_file), "--mission", mission, "--connect", endpoint,
            "--time-scale", str(scenario.time_scale), "--log-dir", str(log_dir), *faults_args,
            *[x for r in team for x in ("--robot", r)],
        )
        out = open(log_dir / "world.out", "wb")
        procs.append(subprocess.Popen(world_cmd, stdout=out, stderr=subprocess.STDOUT))
        wait_for_world(session, mission, timeout=30.0)
        robots: dict[str, subprocess.Popen[bytes]] = {}
        for rid in team:
            cmd = _cavex("robot", "--id", rid, "--scenario", str(scenario_copy), "--mission", mission,
                         "--connect", endpoint, "--log-dir", str(log_dir))
            rout = open(log_dir / f"{rid}.out", "wb")
            p = subprocess.Popen(cmd, stdout=rout, stderr=subprocess.STDOUT)
            procs.append(p)
            robots[rid] = p
        deadline = began + scenario.limits.max_wall_seconds + 30
        last = -1
        while any(p.poll() is None for p in robots.values()):
            if time.monotonic() > deadline:
                raise ExecutiveError(f"mission {scenario.name!r} exceeded {scenario.limits.max_wall_seconds} s")
            failed = [r for r, p in robots.items() if p.poll() not in (None, 0)]
            if failed:
                break
            cycles = _cycles_planned(log_dir / "base.jsonl")
            if progress is not None and cycles != last:
                progress(cycles, f"cycle {cycles}")
                last = cycles
            time.sleep(0.2)
        # a robot that failed takes the mission down: stop the others, keep what they wrote
        for r, p in robots.items():
            if p.poll() is None:
                try:
                    p.wait(2.0)
                except subprocess.TimeoutExpired:
                    pass
    finally:
        _stop(procs)
        session.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    summaries: dict[str, dict[str, Any]] = {}
    for rid in scenario.team():
        f = log_dir / f"{rid}.summary.json"
        if f.exists():
            summaries[rid] = json.loads(f.read_text())
    result = mission_result(
        scenario, world.name or scenario.world, len(world.network.locations), world.base, summaries,
        time.monotonic() - began, str(log_dir / "base.jsonl"),
    )
    if not summaries:
        raise CavexError(f"no robot of mission {scenario.name!r} reported; see the *.out files in {log_dir}")
    return result
