"""Where a mission's time goes: activities per robot and step, the idle share, and `cavex timeline` (bad input named)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest
from PIL import Image
from typer.testing import CliRunner

from cavex.cli import app
from cavex.errors import InvalidInput
from monitor.activity import folder_activity
from sim.activity import ACTIVITIES, IDLE, activity_events, classify, durations, idle_share, read_activity, tally
from sim.cave import generate_cave
from sim.experiments.baselines import run_policy
from sim.mission import Mission

DATA = Path(__file__).parent / "data"


def test_each_step_gets_the_first_activity_that_applies() -> None:
    positions = {"r1": ["0", "1", "1", "1", "1", "0", "0", "0"], "r2": ["0", "0", "0", "1", "0", "0", "1", "1"]}
    got = classify(positions, "0", ["r1", "r2"], exploring={("r1", 1), ("r1", 2)}, awaiting={("r1", 3), ("r2", 0)},
                   talking={("r1", 3), ("r2", 1), ("r2", 6)})
    assert got["r1"] == ["moving", "exploring", "exploring", "communicating", "moving", "home", "home"]
    # r2 ends away from the base: never home; a stay without the plan waits for it; a message at a stay is talk
    assert got["r2"] == ["waiting for a plan", "communicating", "moving", "moving", "waiting at a meeting", "moving",
                         "communicating"]
    assert idle_share(got) == pytest.approx(2 / 14)


def _check(activity: dict[str, list[str]], robots: int, steps: int) -> None:
    assert len(activity) == robots and all(len(v) == steps for v in activity.values())
    counts = tally(activity)
    assert sum(counts.values()) == robots * steps  # the categories add up to the mission's robot-steps
    assert set(counts) <= set(ACTIVITIES)
    assert idle_share(activity) == pytest.approx(sum(counts[a] for a in IDLE) / (robots * steps))
    assert read_activity(activity_events(activity)) == activity


def test_a_planned_mission_accounts_for_every_robot_step_and_explores_only_in_its_windows() -> None:
    mission = Mission(generate_cave(20, seed=2), 3, seed=2, policy="paper")
    mission.run()
    trace = mission.trace
    activity = trace.activity()
    _check(activity, 3, trace.length)
    windows = {(r, t) for c, name, a, b in trace.phases if name == "exploration" for r in mission.team for t in range(a, b)}
    explored = {(r, t) for r, labels in activity.items() for t, a in enumerate(labels) if a == "exploring"}
    assert explored and explored <= windows
    # home is the tail of a row: once home, a robot stays so (the last one home arrives at the last step)
    for r, labels in activity.items():
        first = labels.index("home") if "home" in labels else len(labels)
        assert set(labels[first:]) <= {"home"} and trace.positions[r][first] == mission.world.base
        assert first == len(labels) or all(p == mission.world.base for p in trace.positions[r][first:])


@pytest.mark.parametrize("policy", ["sneakernet", "rendezvous", "oracle"])
def test_plan_less_missions_account_for_every_robot_step(policy: str) -> None:
    m = run_policy(policy, generate_cave(30, seed=3), 3, 3)
    steps = len(next(iter(m.activity.values())))
    _check(m.activity, 3, steps)
    assert m.idle_share == pytest.approx(idle_share(m.activity))
    assert "waiting for a plan" not in tally(m.activity)


def _png(path: Path) -> None:
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 500


def test_timeline_of_a_sim_result_and_of_a_baselines(tmp_path: Path) -> None:
    runner = CliRunner()
    for policy in ("paper", "sneakernet"):
        result, events, png = tmp_path / f"{policy}.json", tmp_path / f"{policy}.jsonl", tmp_path / f"{policy}.png"
        sim = runner.invoke(app, ["sim", "--world", "cave12", "--robots", "2", "--policy", policy,
                                  "--json", str(result), "--events", str(events)])
        assert sim.exit_code == 0, sim.output
        run = runner.invoke(app, ["timeline", str(result), "-o", str(png)])
        assert run.exit_code == 0, run.output
        assert "idle" in run.output and "waiting at a meeting" in run.output
        _png(png)


def test_timeline_of_a_run_log_folder_covers_every_robot_over_the_whole_mission(tmp_path: Path) -> None:
    _name, runs = folder_activity(DATA / "monitor-battery")
    assert sorted(runs) == ["r1", "r2"]
    ends = set()
    for rows in runs.values():
        assert rows[0][0] == 0
        assert all(a[1] == b[0] for a, b in itertools.pairwise(rows))  # no gap, no overlap
        ends.add(rows[-1][1])
    assert len(ends) == 1
    total = sum(durations(runs).values())
    assert total == pytest.approx(2 * ends.pop())
    assert runs["r1"][-1][2] == "home"  # r1 retired home on a low battery
    run = CliRunner().invoke(app, ["timeline", str(DATA / "monitor-battery"), "-o", str(tmp_path / "t.png")])
    assert run.exit_code == 0, run.output
    _png(tmp_path / "t.png")


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case, named", [
    ("missing", "no such file or folder"),
    ("not json", "not JSON"),
    ("no events", "events: the result names no event log"),
    ("events gone", "does not exist"),
    ("no activity", "holds no activity events"),
    ("bad span", "spans[1]: expected [start, end, activity] continuing at step 3"),
    ("not a log folder", "holds no robot event log"),
    ("not png", "give a file name ending in .png"),
])
def test_bad_input_is_named_with_exit_2_and_nothing_written(tmp_path: Path, case: str, named: str) -> None:
    out = tmp_path / "t.png"
    source: Path = tmp_path / "nothing.json"
    if case == "not json":
        source = _write(tmp_path / "r.json", "{ not json")
    elif case == "no events":
        source = _write(tmp_path / "r.json", json.dumps({"world": "w", "events": None}))
    elif case == "events gone":
        source = _write(tmp_path / "r.json", json.dumps({"events": str(tmp_path / "gone.jsonl")}))
    elif case in ("no activity", "bad span"):
        line = {"t": 5, "event": "activity", "robot": "r1", "spans": [[0, 3, "moving"], [4, 5, "home"]]}
        _write(tmp_path / "e.jsonl", json.dumps({"t": 0, "event": "start"}) + "\n"
               + (json.dumps(line) + "\n" if case == "bad span" else ""))
        source = _write(tmp_path / "r.json", json.dumps({"events": "e.jsonl"}))  # relative to the result's folder
    elif case == "not a log folder":
        source = tmp_path / "folder"
        source.mkdir()
    elif case == "not png":
        out = tmp_path / "t.svg"
        source = DATA / "monitor-battery"
    run = CliRunner().invoke(app, ["timeline", str(source), "-o", str(out)])
    assert run.exit_code == 2, run.output
    assert named in " ".join(run.output.split()), run.output
    assert not out.exists()


def test_read_activity_names_a_malformed_event() -> None:
    with pytest.raises(InvalidInput, match="needs a robot and a list of spans"):
        read_activity([{"event": "activity", "robot": 3, "spans": []}])
    with pytest.raises(InvalidInput, match="got \\[0, 2, 'dancing'\\]"):
        read_activity([{"event": "activity", "robot": "r1", "spans": [[0, 2, "dancing"]]}])


def test_on_the_mission_clock_every_plan_waited_for_is_waiting_for_a_plan(tmp_path: Path) -> None:
    from sim.activity import on_clock

    got = on_clock({"r1": ["moving", "exploring", "home"], "r2": ["moving", "moving", "moving"]}, 2.0, [(0, 1.5), (2, 3.0)])
    assert got["r1"] == [(0.0, 1.5, "waiting for a plan"), (1.5, 3.5, "moving"), (3.5, 5.5, "exploring"), (5.5, 10.5, "home")]
    assert got["r2"][-2:] == [(5.5, 8.5, "waiting for a plan"), (8.5, 10.5, "moving")]
    after = on_clock({"r1": ["moving", "home"], "r2": ["moving", "moving"]}, 1.0, [(2, 0.5)])  # the homing plan, solved last
    assert after == {"r1": [(0.0, 1.0, "moving"), (1.0, 2.5, "home")],
                     "r2": [(0.0, 2.0, "moving"), (2.0, 2.5, "waiting for a plan")]}
    result, events, png = tmp_path / "r.json", tmp_path / "e.jsonl", tmp_path / "t.png"
    runner = CliRunner()
    assert runner.invoke(app, ["sim", "--world", "cave12", "--robots", "2", "--json", str(result),
                               "--events", str(events)]).exit_code == 0
    run = runner.invoke(app, ["timeline", str(result), "-o", str(png), "--mission-clock"])
    assert run.exit_code == 0, run.output
    mission = json.loads(result.read_text())
    from sim.experiments.timeline import result_timeline

    tl = result_timeline(result, mission_clock=True)
    planning = sum(p["planning_seconds"] for p in mission["plans"])
    assert durations(tl.runs)["waiting for a plan"] >= 2 * planning * 0.999  # both robots wait for every cycle's plan
    steps = max(len(v) for v in read_activity(json.loads(x) for x in events.read_text().splitlines()).values())
    # the clock's end: every step at the world's step_seconds (1 s) plus every plan solved, the homing plan too
    assert tl.end == pytest.approx(steps * 1.0 + mission["planning_seconds_total"], abs=0.01)
    refused = runner.invoke(app, ["timeline", str(DATA / "monitor-battery"), "-o", str(png), "--mission-clock"])
    assert refused.exit_code == 2 and "--mission-clock" in refused.output and "does not apply" in refused.output
