"""The real stack under attack: a signed mission over Zenoh while a rogue client forges and replays.

``cavex run`` starts the world and one process per robot, with the mission key
in ``CAVEX_MISSION_KEY``; a rogue Zenoh client (``tests/rogue_client.py``)
joins the same router, publishes forged plans (unsigned and wrongly signed),
and plays captured messages back once they are old. The mission must complete
as usual, every robot must reject the rogue's messages (counted from the
``auth:`` lines in its log), and nothing the rogue sent may show up in what the
robots did.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from executive.comm.auth import KEY_ENV, MAX_AGE_ENV, WINDOW_ENV, MissionKey
from sim.mission import MissionResult

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
CAVEX = Path(sys.executable).with_name("cavex")
ROGUE = ROOT / "tests" / "rogue_client.py"
ROGUE_SEQ = 10**9
"""The rogue numbers its forged messages from here (``rogue_client.FIRST_SEQ``)."""

FORGED_MARK = "rogue-client"
"""What every forged plan carries (``rogue_client.FORGED_PLAN``)."""

_LINE = re.compile(r"^auth: (\S+) rejected (\w+): (\w+) #(\d+) from '([^']+)': .*\((\d+) \2 so far\)$")
_TOTAL = re.compile(r"^auth: (\S+) rejected \d+ message\(s\) in all: (.*)$")


def _world_process(log_dir: Path, timeout: float) -> tuple[str, str]:
    """``(endpoint, mission)`` from the command line of the mission's world process (the router of ``cavex run``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for proc in Path("/proc").iterdir():
            if not proc.name.isdigit():
                continue
            try:
                argv = (proc / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            args = [a.decode(errors="replace") for a in argv]
            flag = next((f for f in ("--out-dir", "--log-dir") if f in args), None)  # the convention's name, or the old
            if "world" in args and flag is not None and args[args.index(flag) + 1] == str(log_dir):
                return args[args.index("--listen") + 1], args[args.index("--mission") + 1]
        time.sleep(0.1)
    raise AssertionError(f"no world process for {log_dir} within {timeout} s")


def _processes_of(log_dir: Path) -> list[int]:
    """Pids of the processes whose command line names ``log_dir`` (the ones this test started)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and str(log_dir).encode() in (proc / "cmdline").read_bytes():
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


def _stop_leftovers(log_dir: Path) -> None:
    """SIGTERM, by pid, any process of this mission that outlived its launcher."""
    for pid in _processes_of(log_dir):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)


def _rejections(out_file: Path) -> tuple[Counter[str], list[tuple[str, str, int, str]]]:
    """Per reason, how many messages the robot rejected; and each rejection logged one by one."""
    totals: Counter[str] = Counter()
    logged: list[tuple[str, str, int, str]] = []
    for line in out_file.read_text(errors="replace").splitlines():
        if m := _LINE.match(line):
            reason, kind, seq, sender, n = m.group(2), m.group(3), int(m.group(4)), m.group(5), int(m.group(6))
            logged.append((reason, kind, seq, sender))
            totals[reason] = max(totals[reason], n)
        elif m := _TOTAL.match(line):
            for part in m.group(2).split(", "):
                reason, n = part.rsplit(" ", 1)
                totals[reason] = max(totals[reason], int(n))
    return totals, logged


def run_attacked_mission(tmp: Path) -> None:
    """Run the mission with the rogue next to it and check everything (the body of the test)."""
    name = "attacked"
    log_dir = tmp / name
    scenario = {"format": "cavex-scenario/1", "name": name, "world": "cave20", "seed": 3, "robots": 3,
                "time_scale": 0.02, "planner": {"time_limit": 5}, "limits": {"max_wall_seconds": 150},
                "exploration_steps": 1}  # two homeward cycles: long enough for the rogue's replays from 4 s on
    robots = ["base", "r1", "r2", "r3"]
    f = tmp / f"{name}.json"
    f.write_text(json.dumps(scenario))
    out = tmp / f"{name}.result.json"
    env = dict(os.environ)
    env[KEY_ENV] = MissionKey.generate().hex()
    # a small window and age, so that the rogue's late replays fall outside them during a short mission
    env[WINDOW_ENV] = "16"
    env[MAX_AGE_ENV] = "2"
    with open(tmp / "run.out", "wb") as run_out:
        run = subprocess.Popen([str(CAVEX), "run", str(f), "--json", str(out), "--log-dir", str(log_dir)],
                               stdout=run_out, stderr=subprocess.STDOUT, env=env)
    rogue: subprocess.Popen[bytes] | None = None
    try:
        endpoint, mission = _world_process(log_dir, timeout=60)
        rogue_env = {k: v for k, v in os.environ.items() if not k.startswith("CAVEX_")}  # it has no key
        rogue_env["PYTHONPATH"] = str(ROOT)
        with open(tmp / "rogue.out", "wb") as rogue_out:
            rogue = subprocess.Popen(
                [sys.executable, str(ROGUE), "--connect", endpoint, "--mission", mission, "--robots", ",".join(robots),
                 "--report", str(tmp / "rogue.json"), "--replay-after", "4"],
                stdout=rogue_out, stderr=subprocess.STDOUT, env=rogue_env, cwd=ROOT,
            )
        code = run.wait(timeout=240)
    finally:
        if run.poll() is None:  # SIGINT: the launcher's finally stops the processes it started
            run.send_signal(signal.SIGINT)
            try:
                run.wait(30)
            except subprocess.TimeoutExpired:
                run.kill()
                run.wait()
        if rogue is not None and rogue.poll() is None:
            rogue.send_signal(signal.SIGTERM)
            rogue.wait(30)
        _stop_leftovers(log_dir)
    logs = (tmp / "run.out").read_text(errors="replace")
    assert code == 0, logs
    assert _processes_of(log_dir) == [], "no process of the mission is left behind"
    result = MissionResult.model_validate_json(out.read_text())
    assert result.complete and result.robots_home and result.locations_known_at_base == 20

    assert (tmp / "rogue.json").exists(), (tmp / "rogue.out").read_text()
    report = json.loads((tmp / "rogue.json").read_text())
    published = report["published"]
    assert report["captured"] > 0, (tmp / "rogue.out").read_text()
    for what in ("unsigned_direct", "bad_signature_direct", "replay_direct", "unsigned_radio", "replay_radio"):
        assert published.get(what, 0) > 0, published
    replayed_refs = {(s, q) for s, q in report["replayed_messages"]}

    totals: Counter[str] = Counter()
    for robot in robots:
        counts, logged = _rejections(log_dir / f"{robot}.out")
        totals.update(counts)
        for reason, kind, seq, sender in logged:
            if reason == "replayed":  # a robot's own message refused: it reused a sequence number
                assert (sender, seq) in replayed_refs, (
                    f"{robot} refused {kind} #{seq} from {sender}, which the rogue never replayed: did {sender} "
                    "number two messages alike (one MessageFactory per cycle in executive/robot/runtime.py)?"
                )
            else:  # only the rogue's own messages are forged; a robot's messages are never refused
                assert reason in ("unsigned", "bad_signature") and seq >= ROGUE_SEQ, (robot, reason, kind, seq, sender)
        # nothing forged shaped what the robot did
        for record in (log_dir / f"{robot}.jsonl", log_dir / f"{robot}.summary.json"):
            text = record.read_text()
            assert FORGED_MARK not in text and "forged_by" not in text, record
    assert totals["unsigned"] > 0 and totals["bad_signature"] > 0 and totals["replayed"] > 0, totals
    assert totals["unknown_sender"] == 0
    # what went straight to the robots is at least what they rejected for being forged
    forged = sum(
        published.get(k, 0) for k in ("unsigned_direct", "unsigned_radio", "bad_signature_direct", "bad_signature_radio")
    )
    assert totals["unsigned"] + totals["bad_signature"] <= forged


def test_signed_mission_completes_while_a_rogue_forges_and_replays(tmp_path: Path) -> None:
    run_attacked_mission(tmp_path)
