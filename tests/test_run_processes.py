"""The real stack: one OS process per robot, Zenoh on 127.0.0.1, the radio in the world process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from executive.robot import policy
from mission_logs import comparable
from planner.cycle_plan import CyclePlan
from sim.mission import Mission, MissionResult
from sim.scenario import load_scenario, resolve_world

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")


def _run(tmp: Path, name: str, **extra) -> tuple[subprocess.CompletedProcess, MissionResult | None]:
    scenario = {"format": "cavex-scenario/1", "name": name, "world": "cave20", "seed": 3, "robots": 3, "exploration_steps": 6,
                "time_scale": 0.02, "planner": {"time_limit": 30}}
    scenario.update(extra)
    f = tmp / f"{name}.json"
    f.write_text(json.dumps(scenario))
    out = tmp / f"{name}.result.json"
    r = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(tmp / name)],
                       capture_output=True, text=True, timeout=300)
    return r, (MissionResult.model_validate_json(out.read_text()) if out.exists() else None)


def _same_as_the_simulator(tmp: Path, name: str, result: MissionResult) -> list[CyclePlan]:
    """The scenario in the discrete-time simulator gives the processes' result, plan for plan; its cycles."""
    scenario, base_dir = load_scenario(tmp / f"{name}.json")
    mission = Mission.from_scenario(scenario, resolve_world(scenario, base_dir))
    simulated = mission.run()
    assert comparable(result) == comparable(simulated)  # plans, transitions, steps and home_step
    assert result.home_step >= result.steps > 0
    summary = json.loads((tmp / name / "base.summary.json").read_text())
    ran = [CyclePlan.model_validate(c) for c in summary["cycles"]]
    assert len(ran) == len(mission.station.cycles)
    for a, b in zip(ran, mission.station.cycles, strict=True):
        assert a.timing == b.timing and a.cluster_timing == b.cluster_timing
        for phase in ("pre", "post"):
            pa, pb = getattr(a, phase).plan, getattr(b, phase).plan
            assert (pa is None) == (pb is None)
            if pa is not None:
                assert pa.trajectories == pb.trajectories and pa.communications == pb.communications
        assert a.exploration == b.exploration
    return ran


@pytest.mark.parametrize(("policy", "world", "locations"), [
    pytest.param("cavex", "cave20", 20, id="cavex"),
    # two cycles with a pre- and a post-exploration plan each (cave20 takes four; test_crash_processes runs those
    # four on the real stack and compares them with the simulator, plan for plan, across its crashes)
    pytest.param("paper", "cave15", 15, id="paper"),
])
def test_mission_over_zenoh_gives_the_simulator_s_result(tmp_path: Path, policy: str, world: str, locations: int) -> None:
    r, result = _run(tmp_path, "calm", policy=policy, world=world)
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.robots_home
    assert result.locations_known_at_base == result.locations_total == locations
    assert policy != "paper" or result.cycles == 2
    ran = _same_as_the_simulator(tmp_path, "calm", result)
    budgets = {a.steps for c in ran for a in c.exploration}  # the scenario's exploration_steps is 6
    assert budgets == {6} if policy == "paper" else min(budgets) > 6
    swapped = [line for r in ("r1", "r2", "r3") for line in (tmp_path / "calm" / f"{r}.jsonl").read_text().splitlines()
               if '"swapped"' in line]
    assert bool(swapped) == (policy == "cavex"), "homeward explorers swap in the world's rounds; the paper's do not"
    # no process is left behind
    leftover = subprocess.run(["pgrep", "-f", "--", f"--out-dir {tmp_path}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == ""


def test_clustered_cycles_through_the_robot_runtime_give_the_simulator_s_result(tmp_path: Path,
                                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    # cave40 (seed 4) and six robots, up to three clusters: a cycle planned in clusters, as cave100 with ten robots gives
    # (in the simulator both plan their one cycle in two clusters), with 8 processes instead of 12
    r, result = _run(tmp_path, "clustered", world="cave40", seed=4, robots=6, time_scale=0.005,
                     planner={"time_limit": 30, "clusters": 3})
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.robots_home
    ran = _same_as_the_simulator(tmp_path, "clustered", result)
    assert any(c.clusters > 1 for c in ran)
    assert all(c.courier_after == policy.COURIER_STEPS * 6 for c in ran), "COURIER_STEPS x the scenario's exploration_steps of 6"
    # some explorer turned courier on the real stack as in the simulator: without couriers the walks differ
    monkeypatch.setattr(policy, "COURIER_STEPS", 10**6)
    scenario, base_dir = load_scenario(tmp_path / "clustered.json")
    following = Mission.from_scenario(scenario, resolve_world(scenario, base_dir)).run()
    assert following.transitions != result.transitions


def test_mission_survives_delays_and_loss(tmp_path: Path) -> None:
    faults = {"seed": 5, "default": {"delay": 0.01, "jitter": 0.05, "loss": 0.1}}
    r, result = _run(tmp_path, "lossy", faults=faults)
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.locations_known_at_base == 20
    radio = [json.loads(x) for x in (tmp_path / "lossy" / "radio.jsonl").read_text().splitlines()]
    assert any(d.get("reason") == "loss" for d in radio), "the radio did drop messages"
    # the same command again, into the same folder: a new mission, which no saved state of the last one stops
    r, again = _run(tmp_path, "lossy", faults=faults)
    assert r.returncode == 0, r.stdout + r.stderr
    assert again is not None and again.complete and again.locations_known_at_base == 20


def test_sigterm_to_the_launcher_leaves_no_process(tmp_path: Path) -> None:
    import os
    import signal
    import time

    scenario = {"format": "cavex-scenario/1", "name": "stopped", "world": "cave20", "seed": 3, "robots": 2, "time_scale": 0.05}
    f = tmp_path / "stopped.json"
    f.write_text(json.dumps(scenario))
    logs = tmp_path / "stopped"
    p = subprocess.Popen(
        [str(CAVEX), "run", str(f), "--log-dir", str(logs)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 60
    while not (logs / "base.jsonl").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    os.kill(p.pid, signal.SIGTERM)
    p.wait(30)
    time.sleep(1.0)
    leftover = subprocess.run(["pgrep", "-f", "--", f"--out-dir {logs}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", "world or robot processes outlived the launcher"


def test_moves_that_take_their_time_give_the_simulator_s_result(tmp_path: Path) -> None:
    """Passages of 1, 2 and 3 steps (tests/data/passages): the processes drive them as the simulator does."""
    data = Path(__file__).parent / "data" / "passages"
    (tmp_path / "world.json").write_text((data / "world.json").read_text())
    r, result = _run(tmp_path, "passages", world="world.json", speed=1.0, time_scale=0.0004)
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.robots_home
    _same_as_the_simulator(tmp_path, "passages", result)
    radio = [json.loads(x) for x in (tmp_path / "passages" / "radio.jsonl").read_text().splitlines()]
    inside = [d for d in radio if str(d.get("receiver_at", "")).startswith("~") or str(d.get("sender_at", "")).startswith("~")]
    # inside a passage the radio reaches nobody (a homeward robot sends only its heartbeats there, if one falls due)
    assert all(d["decision"] == "drop" for d in inside)
