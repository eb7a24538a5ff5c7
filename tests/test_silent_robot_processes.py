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
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from mission_logs import comparable, events
from sim.mission import Mission, MissionResult
from sim.scenario import Scenario, load_scenario, resolve_world

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")
LOST_AFTER = 4.0
MAX_WALL = 240.0
TEAM = ("base", "r1", "r2", "r3")
WORLD = "cave60"
"""Four homeward cycles with budget 1: after r2's silence in cycle 2 the mission lasts long enough for it to come back."""
SHORT_WORLD = "cave20"
"""Three homeward cycles with budget 1: enough for the tests that need no comeback (silent for good from cycle 2, with
a plan after it; silent in cycle 2 for less than the rule allows; never silent), at a third of cave60's steps."""


def _run(tmp: Path, name: str, world: str = WORLD, **extra: Any) -> tuple[subprocess.CompletedProcess[str], MissionResult, Path]:
    scenario = {"format": "cavex-scenario/1", "name": name, "world": world, "seed": 3, "robots": 3, "exploration_steps": 1,
                "time_scale": 0.02, "limits": {"max_wall_seconds": MAX_WALL, "lost_after": LOST_AFTER}, **extra}
    f = tmp / f"{name}.json"
    f.write_text(json.dumps(scenario))
    out, logs = tmp / f"{name}.result.json", tmp / name
    r = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(logs)],
                       capture_output=True, text=True, timeout=MAX_WALL + 120)
    assert out.exists(), r.stdout + r.stderr
    return r, MissionResult.model_validate_json(out.read_text()), logs


def _no_process_left(logs: Path) -> None:
    leftover = subprocess.run(["pgrep", "-f", "--", f"--out-dir {logs}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == ""


def test_a_radio_silent_robot_is_given_up_and_the_others_complete_the_mission(tmp_path: Path) -> None:
    _reference, rejoin, _first = _fault_free(SHORT_WORLD)  # silent for good from its hand-over in cycle 2: it holds its data
    r, result, logs = _run(tmp_path, "silent", world=SHORT_WORLD, faults=_silence_at(rejoin, 1e6))
    assert r.returncode == 0, r.stdout + r.stderr
    assert result.complete and result.locations_known_at_base == result.locations_total == 20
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
    assert later, f"no plan after cycle {given_up}: {SHORT_WORLD} has too few cycles for this test"
    assert all("r2" not in {x["id"] for x in c["pre"]["problem"]["robots"]} for c in later)
    _no_process_left(logs)


BACK_LIMITS = {"max_wall_seconds": MAX_WALL, "lost_after": LOST_AFTER, "grace_steps": 2, "grace_seconds": 0.5}
"""A short grace: r2's partners wait 0.54 s before they suspect it, and give it up 4 s later."""


@cache
def _fault_free(world: str = WORLD) -> tuple[MissionResult, int, int]:
    """The fault-free mission of the comeback tests on ``world`` (the simulator's, which the real stack repeats plan
    for plan), the mission step of r2's first exchange after its exploration in cycle 2 (its hand-over, which the
    base station expects by the latest a walk may end) and that of its first exchange of cycle 2 (taking the plan,
    at once). Cached, not a module-scoped fixture: the simulator takes a second, and each test stays a unit of
    its own that either xdist worker may take (tests/slowest_first.py)."""
    scenario = Scenario.model_validate({"world": world, "seed": 3, "robots": 3, "exploration_steps": 1, "time_scale": 0.02,
                                        "limits": BACK_LIMITS})  # the mission _run runs
    mission = Mission.from_scenario(scenario, resolve_world(scenario))
    result = mission.run()
    after, first = mission.exchange_step(2, "r2"), mission.exchange_step(2, "r2", after_walk=False)
    assert after is not None and first is not None
    return result, after, first


def _silence_at(step: int, seconds: float) -> dict[str, Any]:
    """r2 silent for ``seconds`` from its first copy at ``step`` or later that the radio would carry: on purpose,
    at its rejoin, whatever the machine's load (seconds since the radio started would not be)."""
    return {"seed": 3, "outages": [{"robot": "r2", "start": step, "unit": "steps", "seconds": seconds}]}


def _about(logs: Path, robot: str) -> list[dict[str, Any]]:
    return [e for r in TEAM for e in events(logs / f"{r}.jsonl") if e.get("teammate") == robot]


def test_a_robot_given_up_that_comes_back_costs_little_and_nothing_is_lost(tmp_path: Path) -> None:
    _reference, rejoin, _first = _fault_free()  # what the comeback costs against it is measured by bench/comeback.py
    silence = 1.75 * LOST_AFTER  # the base station gives it up 4.5 s after it expects it; it is back 2.5 s later
    r, result, logs = _run(tmp_path, "back", limits=BACK_LIMITS, faults=_silence_at(rejoin, silence))
    assert r.returncode == 0, r.stdout + r.stderr
    assert result.complete and result.robots_home and result.locations_known_at_base == 60
    assert result.lost_data == []
    about = _about(logs, "r2")
    given_up = [e for e in about if e["kind"] == "lost"]
    assert given_up, "r2's partners gave it up while it was silent"
    assert any(e["kind"] in ("returned", "rejoined") for e in about), "and heard it again"
    summary = json.loads((logs / "base.summary.json").read_text())
    assert summary["lost"] == {}
    base = events(logs / "base.jsonl")
    if any(e["kind"] == "lost" and e["teammate"] == "r2" for e in base):  # the base station took the loss over
        rejoined = [e for e in base if e["kind"] == "rejoined" and e["teammate"] == "r2"]
        assert rejoined, "the base station gave r2 up and took it back"
    later = [c for c in summary["cycles"] if c["cycle"] > given_up[0]["cycle"]] + [summary["homing"]]  # the homing plan too:
    assert any("r2" in {x["id"] for x in c["pre"]["problem"]["robots"]} for c in later), "planned again"  # it may be the next
    # the survivors handed the base station, from home, what they explored in the cycle given up: the next plan
    # does not send anyone to explore their frontiers again
    cycles = {c["cycle"]: c for c in summary["cycles"]}
    gave_up = given_up[0]["cycle"]
    handed = {e["robot"] for r in ("r1", "r3") for e in events(logs / f"{r}.jsonl") if e["kind"] == "handing_home"}
    regrouped = {r for r in ("r1", "r3") for e in events(logs / f"{r}.jsonl") if e["kind"] == "regroup" and e["cycle"] == gave_up}
    explorers = {a["robot"] for a in cycles[gave_up]["exploration"]}
    # who gave the cycle up hands over what it holds; in a homeward cycle nobody but the base station waits for r2,
    # so the survivors finish it and their labels arrive as planned
    assert regrouped & explorers <= handed, (regrouped, handed)
    explored = {a["frontier"] for a in cycles[gave_up]["exploration"] if a["robot"] != "r2"}
    again = {a["frontier"] for a in cycles[gave_up + 1]["exploration"]} & explored if gave_up + 1 in cycles else set()
    assert not again, f"cycle {gave_up + 1} explores {sorted(again)} again"
    _no_process_left(logs)


def test_a_robot_silent_shorter_than_the_rule_allows_is_suspect_but_never_given_up(tmp_path: Path) -> None:
    _reference, _rejoin, first = _fault_free(SHORT_WORLD)  # where the base station waits for r2 at once: its ack of the plan
    silence = 2.0  # past the grace (0.54 s), well short of the grace and lost_after (4.54 s)
    r, result, logs = _run(tmp_path, "suspect", world=SHORT_WORLD, limits=BACK_LIMITS, faults=_silence_at(first, silence))
    assert r.returncode == 0, r.stdout + r.stderr
    about = _about(logs, "r2")
    assert any(e["kind"] == "suspect" for e in about), "the silence fell where the plan expected r2"
    assert any(e["kind"] == "suspicion_cleared" and e["heard"] for e in about)
    assert not [e for e in about if e["kind"] == "lost"]
    for robot in TEAM:
        assert not [e for e in events(logs / f"{robot}.jsonl") if e["kind"] == "regroup"], robot
    # nobody gave a cycle up (checked above), nothing lost. The plans are not compared with the fault-free
    # ones: each MILP runs under a time limit, which a loaded machine reaches at another point of the search.
    assert result.lost_data == [] and result.complete and result.robots_home
    _no_process_left(logs)


def test_exploring_out_of_range_longer_than_lost_after_is_not_suspicious(tmp_path: Path) -> None:
    lost_after = 0.5
    limits = {"max_wall_seconds": MAX_WALL, "lost_after": lost_after}  # the default grace: a partner some steps behind
    r, result, logs = _run(tmp_path, "calm", world=SHORT_WORLD, time_scale=0.1, limits=limits)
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
