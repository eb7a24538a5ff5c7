"""A robot lost for good: the others give up the cycle, regroup at the base and finish the mission (real stack)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mission_logs import events
from planner.cycle_plan import CyclePlan
from sim.mission import MissionResult

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")


LOST = "r4"
"""The robot killed for good: on cave20, seed 3, 4 robots, budget 1, it senses new locations in cycle 2's walk, alone
at its frontier. It was r3 until 2026-12-25, when followers of small groups began to follow longer: cycle 2 now
gives r3 a walk of no step, and killed on its first sensing it takes no data with it."""
SURVIVORS = ("base", "r1", "r2", "r3")


def test_a_robot_killed_for_good_is_reported_and_the_others_complete_the_mission(tmp_path: Path) -> None:
    scenario = {
        "format": "cavex-scenario/1", "name": "lossy-team", "world": "cave20", "seed": 3, "robots": 4, "exploration_steps": 1,
        "time_scale": 0.02, "planner": {"time_limit": 30}, "limits": {"max_wall_seconds": 240, "lost_after": 5},
        "crashes": [{"robot": LOST, "cycle": 2, "on": "explored", "after": 0.0, "restart": False}],
    }
    f = tmp_path / "s.json"
    f.write_text(json.dumps(scenario))
    logs, out = tmp_path / "logs", tmp_path / "result.json"
    r = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(logs)],
                       capture_output=True, text=True, timeout=400)
    result = MissionResult.model_validate_json(out.read_text())
    assert r.returncode == 0, r.stdout + r.stderr
    assert result.complete and result.robots_home and result.locations_known_at_base == 20

    # exactly one loss is reported: the killed robot's, with the cycle and the locations only it had sensed
    (lost,) = result.lost_data
    assert lost.label == LOST and "lost for good in cycle 2" in lost.reason
    listed = re.search(r"explored never reached the base station from it: ([0-9, ]+)", lost.reason)
    assert listed, lost.reason
    only = set(listed.group(1).replace(" ", "").split(","))
    gone = events(logs / f"{LOST}.jsonl")
    last_plan = max(i for i, e in enumerate(gone) if e["kind"] == "plan_received")
    walked = {e["at"] for e in gone[last_plan:] if e["kind"] == "explored"}
    assert only and only <= walked | {a.frontier for a in _cycles(logs)[1].exploration if a.robot == LOST}

    # the team noticed by the plan (executive/robot/vigil.py): the base station gave up the killed robot and nobody else (a robot
    # may give up a partner that left to regroup, but the base station hears that one), cycle 2 was given up,
    # and later plans leave it out
    assert {e["teammate"] for e in events(logs / "base.jsonl") if e["kind"] == "lost"} == {LOST}
    gave_up = {e["robot"] for r in SURVIVORS for e in events(logs / f"{r}.jsonl") if e["kind"] == "regroup"}
    assert "base" in gave_up, gave_up  # a survivor gives it up too if it heard so before its own part was done
    later = [*(c for c in _cycles(logs) if c.cycle > 2), _homing(logs)]  # the survivors may have mapped the rest in cycle 2
    assert all(LOST not in {x.id for x in c.pre.problem.robots} for c in later)
    leftover = subprocess.run(["pgrep", "-f", "--", f"--out-dir {logs}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == ""


def _homing(logs: Path) -> CyclePlan:
    summary = json.loads((logs / "base.summary.json").read_text())
    return CyclePlan.model_validate(summary["homing"])


def _cycles(logs: Path) -> list[CyclePlan]:
    summary = json.loads((logs / "base.summary.json").read_text())
    return [CyclePlan.model_validate(c) for c in summary["cycles"]]
