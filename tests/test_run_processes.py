"""The real stack: one OS process per robot, Zenoh on 127.0.0.1, the radio in the world process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sim.mission import MissionResult

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")


def _run(tmp: Path, name: str, **extra) -> tuple[subprocess.CompletedProcess, MissionResult | None]:
    scenario = {"format": "cavex-scenario/1", "name": name, "world": "cave20", "seed": 3, "robots": 3,
                "time_scale": 0.02, "planner": {"time_limit": 30}, **extra}
    f = tmp / f"{name}.json"
    f.write_text(json.dumps(scenario))
    out = tmp / f"{name}.result.json"
    r = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(tmp / name)],
                       capture_output=True, text=True, timeout=300)
    return r, (MissionResult.model_validate_json(out.read_text()) if out.exists() else None)


def test_mission_over_zenoh_completes(tmp_path: Path) -> None:
    r, result = _run(tmp_path, "calm")
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.robots_home
    assert result.locations_known_at_base == result.locations_total == 20
    # every executed cycle was planned by the base station: one planned cycle per plan summary
    assert result.cycles >= len(result.plans) >= 1
    assert all(p.horizon > 0 and p.ext_com + p.int_com > 0 for p in result.plans)
    assert sum(result.transitions.values()) > 0
    # no process is left behind
    leftover = subprocess.run(["pgrep", "-f", f"--log-dir {tmp_path}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == ""


def test_mission_survives_delays_and_loss(tmp_path: Path) -> None:
    faults = {"seed": 5, "default": {"delay": 0.01, "jitter": 0.05, "loss": 0.1}}
    r, result = _run(tmp_path, "lossy", faults=faults)
    assert r.returncode == 0, r.stdout + r.stderr
    assert result is not None and result.complete and result.locations_known_at_base == 20
    radio = [json.loads(x) for x in (tmp_path / "lossy" / "radio.jsonl").read_text().splitlines()]
    assert any(d.get("reason") == "loss" for d in radio), "the radio did drop messages"
