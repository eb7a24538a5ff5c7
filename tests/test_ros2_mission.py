"""Missions with ROS 2 bodies: ``cavex run`` starts a stand-in robot for each ros2 robot, on the mission's world.

cave20 with three robots: r1 and r2 drive through the ros2 body (nav2's action
over rmw_zenoh, served by their stand-ins), r3 through the simulator's body.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mission_logs import comparable
from sim.mission import Mission, MissionResult
from sim.scenario import load_scenario, resolve_world

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")


def _run(tmp: Path, name: str, **extra: object) -> tuple[subprocess.CompletedProcess[str], MissionResult | None]:
    scenario = {"format": "cavex-scenario/1", "name": name, "world": "cave20", "seed": 3, "robots": 3,
                "time_scale": 0.02, "planner": {"time_limit": 30}, "body": {"r1": "ros2", "r2": "ros2"}, **extra}
    (tmp / f"{name}.json").write_text(json.dumps(scenario))
    out = tmp / f"{name}.result.json"
    r = subprocess.run([str(CAVEX), "run", str(tmp / f"{name}.json"), "--json", str(out), "--log-dir", str(tmp / name)],
                       capture_output=True, text=True, timeout=300)
    return r, (MissionResult.model_validate_json(out.read_text()) if out.exists() else None)


def _events(tmp: Path, name: str, robot: str) -> list[dict[str, object]]:
    return [json.loads(line) for line in (tmp / name / f"{robot}.jsonl").read_text().splitlines() if line.strip()]


def test_a_mission_with_two_ros2_robots_gives_the_simulator_s_result(tmp_path: Path) -> None:
    r, result = _run(tmp_path, "mixed")
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.robots_home and not result.lost_data
    assert result.locations_known_at_base == result.locations_total == 20
    scenario, base_dir = load_scenario(tmp_path / "mixed.json")
    simulated = Mission.from_scenario(scenario, resolve_world(scenario, base_dir)).run()
    assert comparable(result) == comparable(simulated)  # plans, transitions, steps and home_step
    for rid in ("r1", "r2"):  # they did drive through their stand-ins
        assert (tmp_path / "mixed" / f"standin-{rid}.out").exists()
        assert result.transitions[rid] > 0
    assert not (tmp_path / "mixed" / "standin-r3.out").exists(), "r3 keeps the simulator's body"
    mission = json.loads((tmp_path / "mixed" / "manifest.json").read_text())["mission"]
    leftover = subprocess.run(["pgrep", "-f", "--", f"--mission {mission} "], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", "a stand-in or robot outlived the mission"


@pytest.mark.parametrize(("how", "goal", "said"), [
    ("reject", 1, "rejected"),  # its first move, planned: Transition Action
    ("silence", 3, "timed out: no odometry"),  # a move while it explores, then cancelled
])
def test_a_failed_goal_takes_the_diagram_s_error_path_and_the_team_goes_on_without_the_robot(
    tmp_path: Path, how: str, goal: int, said: str
) -> None:
    r, result = _run(tmp_path, how, limits={"lost_after": 3}, body_faults=[{"robot": "r2", "how": how, "goal": goal}])
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None
    r2 = _events(tmp_path, how, "r2")
    failed = [e for e in r2 if e["kind"] == "body_failed"]
    assert len(failed) == 1 and "goal to" in str(failed[0]["error"]) and said in str(failed[0]["error"])
    path = [str(e["element"]) for e in r2 if e["kind"] == "task" and e.get("task_event") == "finished"]
    # the boundary ends its workflow (the Exploration Timer's branch may close between them)
    assert any(p.startswith("Boundary_body_failed_") for p in path[-3:]) and path[-1].startswith("End_body_failed_"), \
        f"the BODY_FAILED boundary ends its workflow: {path[-4:]}"
    if how == "reject":
        assert path[-1] == "End_body_failed_moving"
    else:
        assert "cancel_goal returned 0" in str(failed[0]["error"]), "the stand-in took the cancel"
    summary = json.loads((tmp_path / how / "r2.summary.json").read_text())
    assert not summary["completed"] and said in summary["error"]
    launcher = [json.loads(line) for line in (tmp_path / how / "launcher.jsonl").read_text().splitlines()]
    assert [e["robot"] for e in launcher if e["kind"] == "body_failed"] == ["r2"]
    # the others finish the mission, as with a robot lost for good
    assert [d.label for d in result.lost_data] == ["r2"] and "lost for good" in result.lost_data[0].reason
    assert result.complete and result.locations_known_at_base == result.locations_total == 20
