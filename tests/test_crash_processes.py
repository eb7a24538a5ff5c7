"""Robot and world processes killed with SIGKILL mid-mission resume from their checkpoints (real stack)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from executive.robot.trace import executed_phases
from mission_logs import comparable, events
from planner.check import check_plan
from planner.cycle_plan import CyclePlan
from sim.mission import Mission, MissionResult
from sim.scenario import load_scenario, resolve_world

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")


def _kill_by_hand(log_dir: Path, robot: str, after: str, killed: list[int]) -> None:
    """What a user does in another terminal: wait for the robot to be under way, then kill -9 it."""
    log = log_dir / f"{robot}.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if log.exists() and f'"kind": "{after}"' in log.read_text():
            break
        time.sleep(0.05)
    pids = subprocess.run(
        ["pgrep", "-f", "--", f"--id {robot} .*--out-dir {log_dir}"], capture_output=True, text=True
    ).stdout.split()
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)
        killed.append(int(pid))


def test_killed_robots_resume_and_the_mission_ends_as_without_crashes(tmp_path: Path) -> None:
    scenario = {
        "format": "cavex-scenario/1", "name": "crashy", "world": "cave20", "seed": 3, "robots": 3, "exploration_steps": 6,
        "time_scale": 0.02, "planner": {"time_limit": 30}, "limits": {"max_wall_seconds": 240},
        "policy": "paper",  # the crashes are timed on the paper's four cycles (cavex maps cave20 in two)
        "crashes": [
            {"robot": "base", "cycle": 2, "after": 0.3, "down": 0.5},  # while it plans or sends the plan
            {"robot": "r1", "cycle": 2, "on": "explored", "after": 0.0, "down": 0.3},  # while it explores
            {"robot": "r3", "cycle": 3, "on": "move_started", "after": 0.0, "down": 0.2},  # while it drives
            {"robot": "world", "cycle": 3, "after": 1.0, "down": 0.5},  # the world and its radio
        ],
    }
    f = tmp_path / "crashy.json"
    f.write_text(json.dumps(scenario))
    log_dir, out = tmp_path / "logs", tmp_path / "result.json"
    killed: list[int] = []
    by_hand = threading.Thread(target=_kill_by_hand, args=(log_dir, "r2", "plan_received", killed), daemon=True)
    by_hand.start()
    result = _run(f, log_dir, out)
    by_hand.join(5)

    launcher = events(log_dir / "launcher.jsonl")
    assert {e["robot"] for e in launcher if e["kind"] == "killed"} == {"base", "r1", "r3", "world"}
    assert "carrying on from" in (log_dir / "world.out").read_text(), "the world resumed from its saved positions"
    assert killed and any(e["kind"] == "crashed" and e["robot"] == "r2" for e in launcher), "the launcher restarted r2"
    _assert_resumed_once(log_dir, ("base", "r1", "r2", "r3"))
    r1 = events(log_dir / "r1.jsonl")
    i = next(i for i, e in enumerate(r1) if e["kind"] == "restored")
    assert any(e["kind"] == "explored" for e in r1[i:]), "r1 went on exploring after its restart"
    _assert_executed_as_planned_and_simulated(f, log_dir, result)


def test_killed_robots_resume_under_the_default_policy(tmp_path: Path) -> None:
    """Under the default policy (homeward cycles, two on cave20 with budget 1) killed robots resume too.

    The mission need not be the simulator's: a robot down while it explores misses its swap rounds, and its
    teammates decide without it (a round does not wait for a robot that is down: they would look lost).
    """
    scenario = {
        "format": "cavex-scenario/1", "name": "crashy-cavex", "world": "cave20", "seed": 3, "robots": 3, "exploration_steps": 1,
        "time_scale": 0.02, "planner": {"time_limit": 30}, "limits": {"max_wall_seconds": 240},
        "crashes": [
            {"robot": "r1", "cycle": 1, "on": "explored", "after": 0.0, "down": 0.3},  # while it explores
            {"robot": "base", "cycle": 2, "after": 0.3, "down": 0.5},  # while it plans or sends the plan
            {"robot": "r3", "cycle": 2, "on": "move_started", "after": 0.0, "down": 0.2},  # while it drives
        ],
    }
    f = tmp_path / "crashy-cavex.json"
    f.write_text(json.dumps(scenario))
    log_dir, out = tmp_path / "logs", tmp_path / "result.json"
    _run(f, log_dir, out)  # complete, every robot home, nothing lost
    assert {e["robot"] for e in events(log_dir / "launcher.jsonl") if e["kind"] == "killed"} == {"base", "r1", "r3"}
    _assert_resumed_once(log_dir, ("base", "r1", "r3"))
    # r1 was down while it explored: the swap rounds of that time went on without it (sim/rounds.py), as the radio
    # would in the field, so its teammates may have walked otherwise than in the fault-free simulator; what the
    # plans said was done as they said, and nothing was lost (_run)
    _assert_executed_as_planned(log_dir)
    r1 = events(log_dir / "r1.jsonl")
    i = next(i for i, e in enumerate(r1) if e["kind"] == "restored")
    assert any(e["kind"] == "explored" for e in r1[i:]), "r1 went on exploring after its restart"
    _assert_no_leftover(log_dir)


def _run(f: Path, log_dir: Path, out: Path) -> MissionResult:
    r = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(log_dir)],
                       capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout + r.stderr
    result = MissionResult.model_validate_json(out.read_text())
    assert result.complete and result.robots_home and result.lost_data == []
    return result


def _assert_resumed_once(log_dir: Path, robots: tuple[str, ...]) -> None:
    for robot in robots:
        restored = [e for e in events(log_dir / f"{robot}.jsonl") if e["kind"] == "restored"]
        assert len(restored) == 1 and restored[0]["rejected"] == [], robot
        assert json.loads((log_dir / f"{robot}.summary.json").read_text())["restarts"] == 1


def _assert_executed_as_planned(log_dir: Path) -> None:
    """Every cycle as executed, across the restarts, is valid and is what was planned."""
    team = json.loads((log_dir / "manifest.json").read_text())["team"]
    summaries = {rid: json.loads((log_dir / f"{rid}.summary.json").read_text()) for rid in team}
    records = [(rid, s["trace"], s["sent"]) for rid, s in sorted(summaries.items())]
    for cyc in (CyclePlan.model_validate(c) for c in summaries["base"]["cycles"]):
        for phase, executed in zip((cyc.pre, cyc.post), executed_phases(cyc, records)):
            if phase.plan is not None:
                report = check_plan(phase.problem, executed)
                assert report.valid, (cyc.cycle, report.violations)
                assert executed.trajectories == phase.plan.trajectories, cyc.cycle


def _assert_no_leftover(log_dir: Path) -> None:
    leftover = subprocess.run(["pgrep", "-f", "--", f"--out-dir {log_dir}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == ""


def _assert_executed_as_planned_and_simulated(f: Path, log_dir: Path, result: MissionResult) -> None:
    _assert_executed_as_planned(log_dir)
    # nothing lost, nothing applied twice: the very mission the fault-free simulator runs
    scn, base_dir = load_scenario(f)
    assert comparable(result) == comparable(Mission.from_scenario(scn, resolve_world(scn, base_dir)).run())
    _assert_no_leftover(log_dir)
