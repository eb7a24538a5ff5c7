"""A robot whose radio goes silent, judged by the radio and the plan only (real stack: processes, Zenoh, the radio).

The silence is a ``faults.outages`` entry of the simulated radio: the robot's
process runs on, its liveliness token stays declared, but nothing it sends or
should receive crosses the radio. Teammates must notice it from the plan (an
expected contact that does not happen), not from the token.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mission_logs import comparable, events
from sim.mission import Mission, MissionResult
from sim.scenario import load_scenario, resolve_world

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")
LOST_AFTER = 4.0
MAX_WALL = 240.0
SILENT_FROM = 6.0
"""Seconds of radio time after which r2 is silent for good (the issue's setup)."""
BACK_FROM = 3.0
"""Seconds of radio time at which r2 goes silent for twice ``lost_after`` (while it explores in cycle 2)."""
TEAM = ("base", "r1", "r2", "r3")


def _run(tmp: Path, name: str, **extra: Any) -> tuple[subprocess.CompletedProcess[str], MissionResult, Path]:
    scenario = {"format": "cavex-scenario/1", "name": name, "world": "cave30", "seed": 3, "robots": 3,
                "time_scale": 0.02, "limits": {"max_wall_seconds": MAX_WALL, "lost_after": LOST_AFTER}, **extra}
    f = tmp / f"{name}.json"
    f.write_text(json.dumps(scenario))
    out, logs = tmp / f"{name}.result.json", tmp / name
    r = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(logs)],
                       capture_output=True, text=True, timeout=MAX_WALL + 120)
    assert out.exists(), r.stdout + r.stderr
    return r, MissionResult.model_validate_json(out.read_text()), logs


def _silence(start: float, end: float) -> dict[str, Any]:
    return {"seed": 3, "outages": [{"robot": "r2", "start": start, "end": end}]}


def _no_process_left(logs: Path) -> None:
    leftover = subprocess.run(["pgrep", "-f", "--", f"--log-dir {logs}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == ""


def test_a_radio_silent_robot_is_given_up_and_the_others_complete_the_mission(tmp_path: Path) -> None:
    r, result, logs = _run(tmp_path, "silent", faults=_silence(SILENT_FROM, 1e6))
    assert r.returncode == 0, r.stdout + r.stderr
    assert result.complete and result.locations_known_at_base == result.locations_total == 30
    assert result.wall_seconds < MAX_WALL / 2, "done well before max_wall_seconds"
    assert [d.label for d in result.lost_data] == ["r2"]
    assert "lost for good" in result.lost_data[0].reason
    # the survivors are home; r2 was given up although its process ran (and its token stood) all along
    home = json.loads((logs / "world.json").read_text())["base"]
    for robot in ("base", "r1", "r3"):
        summary = json.loads((logs / f"{robot}.summary.json").read_text())
        assert summary["at"] == home, robot
    base = events(logs / "base.jsonl")
    lost = [e for e in base if e["kind"] == "lost" and e["teammate"] == "r2"]
    assert lost and ("while the plan expected contact" in lost[0]["reason"] or "given up by" in lost[0]["reason"])
    # every later plan leaves r2 out
    summary = json.loads((logs / "base.summary.json").read_text())
    given_up = lost[0]["cycle"]
    later = [c for c in summary["cycles"] if c["cycle"] > given_up]
    assert all("r2" not in {x["id"] for x in c["pre"]["problem"]["robots"]} for c in later)
    _no_process_left(logs)


def test_a_robot_silent_for_twice_lost_after_comes_back_and_nothing_is_lost(tmp_path: Path) -> None:
    # silent from cycle 2's exploration on, with a short grace: its partners give it up while it is silent
    limits = {"max_wall_seconds": MAX_WALL, "lost_after": LOST_AFTER, "grace_steps": 2, "grace_seconds": 0.5}
    r, result, logs = _run(tmp_path, "back", limits=limits, faults=_silence(BACK_FROM, BACK_FROM + 2 * LOST_AFTER))
    assert r.returncode == 0, r.stdout + r.stderr
    assert result.complete and result.robots_home and result.locations_known_at_base == 30
    assert result.lost_data == []
    # the silence mattered (r2 was suspect); if r2 was given up meanwhile, it came back: the base station took it
    # into a plan again (or sent it home). A loss put off once (a partner silent too) may outlast the silence.
    kinds = [e for robot in TEAM for e in events(logs / f"{robot}.jsonl") if e.get("teammate") == "r2"]
    assert any(e["kind"] == "suspect" for e in kinds)
    summary = json.loads((logs / "base.summary.json").read_text())
    assert summary["lost"] == {}
    rejoined = [e for e in events(logs / "base.jsonl") if e["kind"] == "rejoined" and e["teammate"] == "r2"]
    if any(e["kind"] == "lost" for e in events(logs / "base.jsonl") if e.get("teammate") == "r2"):
        assert rejoined, "r2 was given up by the base station and taken back"
        later = [c for c in summary["cycles"] if c["cycle"] > rejoined[0]["cycle"]]
        r2_planned = any("r2" in {x["id"] for x in c["pre"]["problem"]["robots"]} for c in later)
        home = json.loads((logs / "world.json").read_text())["base"]
        assert r2_planned or json.loads((logs / "r2.summary.json").read_text())["at"] == home
    _no_process_left(logs)


def test_exploring_out_of_range_longer_than_lost_after_is_not_suspicious(tmp_path: Path) -> None:
    lost_after = 0.5
    limits = {"max_wall_seconds": MAX_WALL, "lost_after": lost_after}  # the default grace: a partner some steps behind
    r, result, logs = _run(tmp_path, "calm", time_scale=0.1, limits=limits)
    assert r.returncode == 0, r.stdout + r.stderr
    # an exploration (out of everyone's range) lasted longer than lost_after: the rule had a chance to be wrong
    spans = []
    for robot in TEAM[1:]:
        explored = [e["time"] for e in events(logs / f"{robot}.jsonl") if e["kind"] == "explored"]
        starts = [e["time"] for e in events(logs / f"{robot}.jsonl") if e["kind"] == "plan_received"]
        for a, b in zip(starts, [*starts[1:], float("inf")], strict=True):
            inside = [t for t in explored if a <= t < b]
            if inside:
                spans.append(inside[-1] - inside[0])
    assert max(spans) > lost_after
    for robot in TEAM:
        assert not [e for e in events(logs / f"{robot}.jsonl") if e["kind"] in ("lost", "regroup")], robot
    # and the mission is the simulator's, plan for plan
    scenario, base_dir = load_scenario(tmp_path / "calm.json")
    simulated = Mission.from_scenario(scenario, resolve_world(scenario, base_dir)).run()
    assert comparable(result) == comparable(simulated)
    _no_process_left(logs)
