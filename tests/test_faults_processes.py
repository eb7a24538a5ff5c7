"""A bad radio on the real stack: delays up to 2 s, 20 % loss, duplicates and reordering.

One OS process per robot, Zenoh on 127.0.0.1 and the radio inside the world
process, as ``cavex run`` starts them. The same scenario runs once with a
perfect radio and once with a bad one; the faults may only slow the mission
down: it completes, every cycle executes exactly what was planned (and the
checker accepts it), and the plans, moves and map equal the fault-free run's.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from executive.robot.trace import executed_phases
from planner.check import check_plan
from planner.cycle_plan import CyclePlan
from sim.mission import MissionResult

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")

MAX_WALL = 150.0
"""The bad run's ``limits.max_wall_seconds``: a robot still waiting then counts as deadlocked."""
JITTER = 2.0
"""Every copy is delayed uniformly in [0, JITTER] seconds."""
REORDER_DELAY = 0.5
"""A reordered copy is held this much longer than its drawn delay."""
BAD_RADIO = {
    "seed": 11,
    "default": {"jitter": JITTER, "loss": 0.2, "duplicate": 0.2, "reorder": 0.2, "reorder_delay": REORDER_DELAY},
}
SCENARIO = {"format": "cavex-scenario/1", "world": "cave20", "seed": 3, "robots": 3, "time_scale": 0.02,
            "resend_interval": 0.2, "planner": {"time_limit": 30}, "exploration_steps": 1}
"""Budget 1: the default policy's walks may take 3/4 of the depth and 12 steps, two cycles on cave20 (with 6 one)."""


@dataclass
class Run:
    """One finished ``cavex run``: exit status, result, every robot's summary, the radio's decisions."""

    log_dir: Path
    process: subprocess.CompletedProcess[str]
    result: MissionResult | None
    summaries: dict[str, dict[str, Any]]
    radio: list[dict[str, Any]]

    def cycles(self) -> list[CyclePlan]:
        """The cycle plans the base station made, in order."""
        return [CyclePlan.model_validate(c) for c in self.summaries["base"]["cycles"]]

    def records(self) -> list[tuple[str, list[dict], list[dict]]]:
        """``(robot, trace, sent)`` of every robot, as :func:`executive.robot.trace.executed_phases` reads them."""
        return [(rid, s["trace"], s["sent"]) for rid, s in sorted(self.summaries.items())]

    def explain(self) -> str:
        """What went wrong, for a failing assertion: exit output, each robot's end state and last events."""
        lines = [f"exit {self.process.returncode}", self.process.stdout[-2000:], self.process.stderr[-2000:]]
        for rid in ("base", "r1", "r2", "r3"):
            s = self.summaries.get(rid)
            state = "no summary" if s is None else f"completed={s['completed']} error={s['error']} at={s['at']}"
            lines.append(f"--- {rid}: {state}")
            events = self.log_dir / f"{rid}.jsonl"
            if events.exists():
                lines += events.read_text().splitlines()[-6:]
        return "\n".join(lines)


def _run(root: Path, name: str, **extra: Any) -> Run:
    scenario = {**SCENARIO, "name": name, **extra}
    f = root / f"{name}.json"
    f.write_text(json.dumps(scenario))
    out, logs = root / f"{name}.result.json", root / name
    limit = scenario.get("limits", {}).get("max_wall_seconds", 300)
    p = subprocess.run([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(logs)],
                       capture_output=True, text=True, timeout=limit + 90)
    summaries = {g.name.removesuffix(".summary.json"): json.loads(g.read_text()) for g in logs.glob("*.summary.json")}
    radio_log = logs / "radio.jsonl"
    radio = [json.loads(x) for x in radio_log.read_text().splitlines()] if radio_log.exists() else []
    result = MissionResult.model_validate_json(out.read_text()) if out.exists() else None
    return Run(logs, p, result, summaries, radio)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Run]:
    """The same mission with a perfect radio and with the bad one, side by side.

    Each is its own ``cavex run`` (its own mission name, router port and log folder), so neither hears the
    other. The bad run spends most of its time waiting for delayed copies, so the calm one runs in its shadow
    instead of after it. Neither depends on the machine's speed: the plans are the MILP's optimum, found
    well within the planner's time limit, and a delay only holds a robot up.
    """
    root = tmp_path_factory.mktemp("faults")
    with ThreadPoolExecutor(max_workers=2) as pool:
        bad = pool.submit(_run, root, "bad", faults=BAD_RADIO, limits={"max_wall_seconds": MAX_WALL})
        calm = pool.submit(_run, root, "calm")
        return calm.result(), bad.result()


def test_mission_completes_through_the_bad_radio(runs: tuple[Run, Run]) -> None:
    _calm, bad = runs
    assert bad.process.returncode == 0, bad.explain()
    r = bad.result
    assert r is not None, bad.explain()
    assert r.complete and r.robots_home, bad.explain()
    assert r.locations_known_at_base == r.locations_total == 20
    assert r.lost_data == [], bad.explain()
    # nobody deadlocked: every process ended its mission itself, before the scenario's wall limit
    assert set(bad.summaries) == {"base", "r1", "r2", "r3"}
    assert all(s["completed"] and s["error"] is None for s in bad.summaries.values()), bad.explain()
    assert r.wall_seconds < MAX_WALL


def test_the_radio_lost_duplicated_delayed_and_reordered(runs: tuple[Run, Run]) -> None:
    _calm, bad = runs
    decisions = bad.radio
    assert decisions, "the radio wrote its log"
    losses = [d for d in decisions if d["reason"] == "loss"]
    duplicates = [d for d in decisions if d.get("copy") == 2]
    forwards = [d for d in decisions if d["decision"] == "forward"]
    # 20 % of the copies lost, give or take: the loss really hit this mission
    copies = len(forwards) + len(losses)
    assert 0.1 < len(losses) / copies < 0.3, (len(losses), copies)
    assert duplicates, "the radio carried some messages twice"
    assert any(d["decision"] == "forward" for d in duplicates), "both copies of a duplicated message arrived"
    delays = [d.get("delay", 0.0) for d in forwards]
    assert max(delays) <= JITTER + REORDER_DELAY + 1e-6
    assert sum(x > 1.0 for x in delays) > len(delays) / 4, "delays spread up to 2 s"
    assert any(x > JITTER for x in delays), "some copies were held back for reordering"
    # reordered: on one link, a message that reached the radio later was put on the wire earlier
    by_link: dict[tuple[str, str], list[tuple[float, float, int]]] = defaultdict(list)
    for d in forwards:
        by_link[(d["sender"], d["receiver"])].append((d["t"], d["t"] + d.get("delay", 0.0), d["seq"]))
    overtaken = 0
    for copies_on_link in by_link.values():
        copies_on_link.sort()
        for i, (t1, out1, seq1) in enumerate(copies_on_link):
            overtaken += any(t2 > t1 and out2 < out1 and seq2 != seq1 for t2, out2, seq2 in copies_on_link[i + 1:])
    assert overtaken > 0, "later messages overtook earlier ones"
    # and the robots had to re-send: the radio saw the same message more than once
    sends = defaultdict(int)
    for d in decisions:
        if d.get("kind") in ("plan", "info") and d.get("copy", 1) == 1:
            sends[(d["sender"], d["seq"], d["receiver"])] += 1
    assert any(n > 1 for n in sends.values())
    assert sum(int(s["resent"]) for s in bad.summaries.values()) > 0, "the robots report their re-sends"


def test_every_cycle_executed_is_valid_and_equals_its_plan(runs: tuple[Run, Run]) -> None:
    _calm, bad = runs
    cycles = bad.cycles()
    assert len(cycles) >= 2, "several cycles ran"
    records = bad.records()
    checked = 0
    for cyc in cycles:
        for phase, executed in zip((cyc.pre, cyc.post), executed_phases(cyc, records)):
            if phase.plan is None:
                continue
            report = check_plan(phase.problem, executed)
            assert report.valid, (cyc.cycle, report.violations)
            assert executed.trajectories == phase.plan.trajectories, cyc.cycle
            planned = sorted((c.t, c.sender, c.receiver, c.info) for c in phase.plan.communications)
            done = sorted((c.t, c.sender, c.receiver, c.info) for c in executed.communications)
            assert done == planned, cyc.cycle
            checked += 1
    assert checked > len(cycles), "pre- and post-exploration phases were checked"


def test_faults_change_only_the_speed(runs: tuple[Run, Run]) -> None:
    calm, bad = runs
    assert calm.process.returncode == 0 and calm.result is not None and calm.result.complete, calm.explain()
    assert bad.result is not None, bad.explain()
    assert not [d for d in calm.radio if d["reason"] == "loss"], "the fault-free radio lost nothing"
    a, b = calm.result, bad.result
    assert (b.steps, b.cycles, b.transitions) == (a.steps, a.cycles, a.transitions)
    assert [p.model_dump(exclude={"planning_seconds"}) for p in b.plans] == [
        p.model_dump(exclude={"planning_seconds"}) for p in a.plans
    ]
    assert bad.summaries["base"]["known"] == calm.summaries["base"]["known"], "the same map"
    for x, y in zip(calm.cycles(), bad.cycles(), strict=True):
        for phase in ("pre", "post"):
            px, py = getattr(x, phase).plan, getattr(y, phase).plan
            assert (px is None) == (py is None), (x.cycle, phase)
            if px is not None:
                assert py.trajectories == px.trajectories and py.communications == px.communications, (x.cycle, phase)
        assert y.exploration == x.exploration, x.cycle
    for rid in ("r1", "r2", "r3"):  # every robot walked the same way, exploration included
        assert bad.summaries[rid]["trace"] == calm.summaries[rid]["trace"], rid
