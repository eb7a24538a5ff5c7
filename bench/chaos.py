"""Chaos soak: missions on the real stack with random faults, each checked against what must hold.

Usage (from the repository root)::

    .venv/bin/python bench/chaos.py [--missions 40] [--first-seed 1] [--jobs 1] [--json bench/results/chaos.json]
    .venv/bin/python bench/chaos.py --seed 17            # one mission alone; its log folder is kept
    .venv/bin/python bench/chaos.py --seeds 15,28,59     # these missions

Each mission is ``cavex run`` (the world with its radio, one process per
robot, Zenoh on 127.0.0.1). Its seed draws everything (:func:`draw`): a
generated cave of 20-60 locations, 2-5 robots, the policy; radio loss
0-40 %, delays, duplicates and reordering; 0-3 SIGKILL-and-restart of random
processes (robots, the base station, the world) at random times; at most one
robot silent for some seconds from a mission step, or for good; at most one robot
killed for good; and in some missions a rogue Zenoh client that forges and
replays messages (``tests/rogue_client.py``, with a mission key).

Every mission is checked (:func:`check`) and each failure printed with its reason:

* it completes (exit 0, every location at the base, no frontier) within its wall limit;
* the base holds every location, except what ``lost_data`` names;
* ``lost_data`` names exactly the robots the base station gave up and did not
  take back, and a robot was given up only after the radio carried nothing of
  it to the one that gave it up for at least ``lost_after`` seconds (the
  radio log's forwarded copies are the evidence: an outage, a dead process,
  a dead world, or plain loss);
* every survivor is home;
* every cycle plan the base station made, and its homing plan, pass the independent checker;
* no robot accepted a message (sender, sequence number) twice, and nothing a
  rogue forged was accepted.

It prints a table (seed, world, team, faults, result, wall time) and writes
JSON; it exits 1 when a mission failed. Times depend on the machine's load
(the JSON keeps the load average per mission): the wall limits are generous
and the faults that must be load-independent (silence) are given in mission
steps, not seconds.
"""

from __future__ import annotations

import sys
from pathlib import Path

# Run as ``python bench/chaos.py`` the script's folder comes first on sys.path: use the root instead.
_ROOT = Path(__file__).resolve().parent.parent
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(_ROOT)

import argparse
import datetime as _dt
import hashlib
import json
import os
import platform
import random
import shutil
import signal
import subprocess
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

CAVEX = Path(sys.executable).with_name("cavex")
ROGUE = _ROOT / "tests" / "rogue_client.py"
ROGUE_SEQ = 10**9
"""The rogue numbers what it forges from here (``tests/rogue_client.py``)."""
FORGED_MARK = "forged_by"
"""What every plan the rogue forges carries."""
TIME_SCALE = 0.02
"""Wall seconds per simulated second (a move takes 20 ms)."""
SLACK = 0.5
"""Seconds of radio silence the loss check forgives (a copy forwarded just before the hearer's clock read)."""


@dataclass
class Draw:
    """One mission's world, team and faults, all drawn from its seed."""

    seed: int
    locations: int
    robots: int
    policy: str
    loss: float
    jitter: float
    duplicate: float
    reorder: float
    lost_after: float
    crashes: list[dict[str, Any]] = field(default_factory=list)
    """SIGKILL and restart: ``cavex-scenario/1`` crashes with ``restart`` true."""
    silent: dict[str, Any] | None = None
    """The robot silent for ``seconds`` from its first copy at step ``start`` (``seconds`` None: for good).

    Not a window of steps: a robot held up in an exchange keeps its step, so a
    window of steps would never end for it, and messages stamped with another
    robot's step would pass one way only (a one-way link: seed 8 of the first
    soak hung on one)."""
    killed: dict[str, Any] | None = None
    """The crash that kills one robot for good."""
    rogue: bool = False

    @property
    def world(self) -> str:
        return f"cave{self.locations}"

    def team(self) -> list[str]:
        return [f"r{i}" for i in range(1, self.robots + 1)]

    def max_wall(self) -> float:
        """Generous: the machine may be loaded many times over (seed 6, cave51 with 2 robots under the paper
        policy, needed more than 720 s at a load of 30 on 2 cores while making progress every cycle)."""
        return 1200.0 + 120.0 * self.robots

    def scenario(self) -> dict[str, Any]:
        """The ``cavex-scenario/1`` JSON of this mission."""
        faults: dict[str, Any] = {"seed": self.seed, "default": {"loss": self.loss, "jitter": self.jitter,
                                                                  "duplicate": self.duplicate, "reorder": self.reorder}}
        if self.silent is not None:
            seconds = self.silent["seconds"] if self.silent["seconds"] is not None else 1e9
            faults["outages"] = [{"robot": self.silent["robot"], "start": self.silent["start"], "unit": "steps",
                                  "seconds": seconds}]
        crashes = list(self.crashes) + ([self.killed] if self.killed is not None else [])
        return {"format": "cavex-scenario/1", "name": f"chaos{self.seed}", "world": self.world, "seed": self.seed,
                "robots": self.robots, "policy": self.policy, "time_scale": TIME_SCALE, "exploration_steps": 6,
                "planner": {"time_limit": 5},
                "limits": {"max_wall_seconds": self.max_wall(), "lost_after": self.lost_after, "max_restarts": 4},
                "faults": faults, "crashes": crashes}

    def faults_text(self) -> str:
        """The faults in a few words, for the table."""
        parts = [f"loss {self.loss:.0%}"]
        if self.jitter:
            parts.append(f"jitter {self.jitter:g}s")
        if self.duplicate:
            parts.append(f"dup {self.duplicate:.0%}")
        if self.reorder:
            parts.append(f"reorder {self.reorder:.0%}")
        for c in self.crashes:
            parts.append(f"kill {c['robot']} c{c['cycle']}" + (f" on {c['on']}" if c.get("on") else f" +{c['after']:g}s"))
        if self.silent is not None:
            span = "for good" if self.silent["seconds"] is None else f"for {self.silent['seconds']:g}s"
            parts.append(f"{self.silent['robot']} silent from step {self.silent['start']} {span}")
        if self.killed is not None:
            parts.append(f"{self.killed['robot']} killed for good c{self.killed['cycle']}")
        if self.rogue:
            parts.append("rogue")
        parts.append(f"lost_after {self.lost_after:g}")
        return ", ".join(parts)


def _placeable(locations: int, seed: int) -> int:
    """``locations``, or the next size the cave generator can lay out with ``seed`` (some seeds cannot place them all)."""
    from cavex.errors import CavexError
    from sim.cave import generate_cave

    for n in range(locations, locations + 20):
        try:
            generate_cave(locations=n, seed=seed)
            return n
        except CavexError:
            continue
    return locations


def draw(seed: int) -> Draw:
    """The mission of ``seed``: the same seed, the same world, team and faults."""
    rng = random.Random(seed)
    robots = rng.randint(2, 5)
    d = Draw(
        seed=seed,
        locations=_placeable(rng.randint(20, 60), seed),
        robots=robots,
        policy=rng.choice(["cavex", "paper"]),
        loss=round(rng.uniform(0.0, 0.4), 2),
        jitter=round(rng.choice([0.0, rng.uniform(0.0, 1.0)]), 2),
        duplicate=round(rng.choice([0.0, rng.uniform(0.0, 0.2)]), 2),
        reorder=round(rng.choice([0.0, rng.uniform(0.0, 0.2)]), 2),
        lost_after=float(rng.choice([6, 10, 15])),
    )
    team = d.team()
    for _ in range(rng.randint(0, 3)):
        victim = rng.choice(["base", "world", *team])
        crash: dict[str, Any] = {"robot": victim, "cycle": rng.randint(1, 3), "after": round(rng.uniform(0.0, 4.0), 1),
                                 "down": round(rng.uniform(0.2, 2.0), 1), "restart": True}
        if victim != "world" and rng.random() < 0.4:
            crash["on"] = rng.choice(["explored", "move_started", "plan_received"])
            crash["after"] = 0.0
        d.crashes.append(crash)
    if rng.random() < 0.4:
        start = rng.randint(2, 40)
        d.silent = {"robot": rng.choice(team), "start": start,  # the same draws as before: other faults stay
                    "seconds": None if rng.random() < 0.3 else rng.randint(5, 80) / 2}
    if rng.random() < 0.25 and robots > 2:
        others = [r for r in team if d.silent is None or r != d.silent["robot"]]
        d.killed = {"robot": rng.choice(others), "cycle": rng.randint(1, 3), "on": "explored", "after": 0.0,
                    "restart": False}
    d.rogue = rng.random() < 0.25
    return d


# ------------------------------------------------------------------ reading a run's logs
def _lines(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text(errors="replace").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line a SIGKILL cut short
    return out


def _summary(run: Path, robot: str) -> dict[str, Any]:
    """A robot's summary file ({} when it wrote none)."""
    f = run / f"{robot}.summary.json"
    return json.loads(f.read_text()) if f.exists() else {}


def _robot_logs(run: Path, team: list[str]) -> dict[str, list[dict[str, Any]]]:
    return {r: _lines(run / f"{r}.jsonl") for r in ["base", *team]}


def heard_by(radio: list[dict[str, Any]]) -> dict[tuple[str, str], list[float]]:
    """``(sender, receiver)`` -> the wall times at which the radio delivered a sign of life (forwarded, plus its delay).

    A sign of life is what a robot counts as one (:meth:`~executive.robot.runtime.RobotRuntime.on_message`): a
    copy numbered above every copy delivered before from that sender to that receiver. A re-send, a duplicate, a
    late copy or the rogue's replay of an old message (seed 12: the rogue replayed r4's messages, killed for good,
    through the radio) is none, and neither is a forgery (numbered from :data:`ROGUE_SEQ`).
    """
    copies: dict[tuple[str, str], list[tuple[float, int]]] = {}
    for d in radio:
        if d.get("decision") == "forward" and d.get("sender") and d.get("receiver") and "time" in d:
            seq = -1 if d.get("seq") is None else int(d["seq"])
            if seq < ROGUE_SEQ:
                copies.setdefault((d["sender"], d["receiver"]), []).append((float(d["time"]) + float(d.get("delay") or 0.0), seq))
    out: dict[tuple[str, str], list[float]] = {}
    for pair, got in copies.items():
        newest, times = -2, out.setdefault(pair, [])
        for at, seq in sorted(got):
            if seq > newest or seq < 0:
                newest = max(newest, seq)
                times.append(at)
    return out


def silence_before(times: list[float], at: float, since: float) -> float:
    """Seconds before ``at`` since the last delivery in ``times`` (since ``since``, the mission's start, if none)."""
    last = since
    for t in times:
        if t > at:
            break
        last = t
    return at - last


def check_plans(base_summary: dict[str, Any]) -> list[str]:
    """Every cycle plan (pre and post) and the homing plan against the independent checker; a reason per invalid one."""
    from planner.check import check_plan
    from planner.cycle_plan import CyclePlan

    out = []
    cycles = [*base_summary.get("cycles", [])] + ([base_summary["homing"]] if base_summary.get("homing") else [])
    for c in cycles:
        cyc = CyclePlan.model_validate(c)
        for name, phase in (("pre", cyc.pre), ("post", cyc.post)):
            if phase.plan is None:
                continue
            report = check_plan(phase.problem, phase.plan)
            if not report.valid:
                rules = ", ".join(str(v) for v in report.violations[:3])
                out.append(f"cycle {cyc.cycle} {name}-exploration plan is invalid: {rules}")
    return out


def check(d: Draw, run: Path, result: dict[str, Any] | None, exit_code: int | None, wall: float,
          rogue: dict[str, Any] | None) -> list[str]:
    """What went wrong in one mission (empty: everything that must hold held); one reason per failure."""
    team = d.team()
    why: list[str] = []
    if exit_code is None:
        why.append(f"did not end within its wall limit ({d.max_wall():g} s + margin)")
    if result is None:
        why.append(f"no result (cavex run exited {exit_code}); see {run}/*.out")
        return why
    if exit_code not in (0, None):
        why.append(f"cavex run exited {exit_code}")
    if wall > d.max_wall():
        why.append(f"took {wall:.0f} s, over its wall limit {d.max_wall():g} s")
    base = _summary(run, "base")
    gone = set(base.get("lost", {}))
    named = {x["label"]: x["reason"] for x in result.get("lost_data", [])}
    # the base holds every location, except what lost_data names
    world = json.loads((run / "world.json").read_text())
    every = {loc["id"] for loc in world["network"]["locations"]}
    missing = sorted(every - set(base.get("known", [])))
    unnamed = [x for x in missing if not any(f" {x}," in f" {r}," or r.endswith(f" {x}") for r in named.values())]
    if unnamed:
        why.append(f"the base station lacks {len(unnamed)} location(s) that lost_data does not name: {', '.join(unnamed[:8])}")
    if base.get("frontiers"):
        why.append(f"the mission ended with {len(base['frontiers'])} frontier(s) open: {', '.join(base['frontiers'][:8])}")
    if not result.get("complete"):
        known, total = result.get("locations_known_at_base"), result.get("locations_total")
        why.append(f"incomplete: {known} of {total} locations at the base")
    # lost_data names exactly the robots given up for good
    for label, reason in named.items():
        if label not in gone:
            why.append(f"lost_data names {label}, which the base station never gave up: {reason}")
    for r in sorted(gone - set(named)):
        why.append(f"the base station gave up {r}, but lost_data does not name it")
    # a robot was given up only after the radio carried nothing of it for lost_after
    logs = _robot_logs(run, team)
    radio = _lines(run / "radio.jsonl")
    delivered = heard_by(radio)
    start = min((float(e["time"]) for e in logs["base"][:1]), default=0.0)
    for hearer, events in logs.items():
        for e in events:
            if e.get("kind") == "lost":
                who, at = e["teammate"], float(e["time"])
                quiet = silence_before(delivered.get((who, hearer), []), at, start)
                if quiet + SLACK < d.lost_after:
                    why.append(f"{hearer} gave up {who} at {at - start:.1f} s after {quiet:.1f} s of radio silence "
                               f"(lost_after {d.lost_after:g} s): a healthy robot given up ({e.get('reason')})")
            elif e.get("kind") == "regroup_timeout":
                for who in e.get("missing", []):
                    at = float(e["time"])
                    quiet = silence_before(delivered.get((who, hearer), []), at, start)
                    if quiet + SLACK < d.lost_after:
                        why.append(f"{hearer} gave up {who} at {at - start:.1f} s for not coming home, though the radio "
                                   f"carried it {quiet:.1f} s before")
    # every survivor is home
    if not result.get("robots_home"):
        away = [r for r in team if r not in gone and _summary(run, r).get("at") != world["base"]]
        why.append(f"survivor(s) not home: {', '.join(away) or '?'}")
    # no robot process failed (the launcher goes on without one that does, but it is a fault nobody injected)
    for e in _lines(run / "launcher.jsonl"):
        if e.get("kind") == "failed":
            why.append(f"{e['robot']}'s process failed (exit {e.get('exit')}); see {run}/{e['robot']}.out")
    for r in team:
        error = _summary(run, r).get("error")
        if error and r not in gone:  # one given up is stopped with the mission, maybe while it asks the world
            why.append(f"{r} failed: {error}")
    # every plan valid
    why += check_plans(base)
    # nothing accepted twice, nothing forged accepted
    for robot, events in logs.items():
        accepted = Counter((e["sender"], int(e["seq"])) for e in events if e.get("kind") == "accepted")
        twice = sorted(k for k, n in accepted.items() if n > 1)
        if twice:
            why.append(f"{robot} accepted {len(twice)} message(s) twice, e.g. #{twice[0][1]} from {twice[0][0]}")
        forged = [k for k in accepted if k[1] >= ROGUE_SEQ]
        if forged:
            why.append(f"{robot} accepted {len(forged)} message(s) the rogue forged")
        if rogue is not None and any(FORGED_MARK in json.dumps(e) for e in events):
            why.append(f"{robot}'s log holds a plan the rogue forged")
    if d.rogue and rogue is None:
        why.append("the rogue client reported nothing (it did not run)")
    return why


# ------------------------------------------------------------------ running one mission
def code_digest() -> str:
    """A short digest of the sources the processes import (the JSON tells runs of different code apart)."""
    h = hashlib.sha256()
    for folder in ("cavex", "planner", "executive", "sim", "bpmn", "rosbody", "bench"):
        for f in sorted((_ROOT / folder).rglob("*")):
            if f.suffix in (".py", ".bpmn") and f.is_file():
                h.update(f.relative_to(_ROOT).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:10]


def _stop(p: subprocess.Popen[bytes] | None, sig: int = signal.SIGTERM) -> None:
    if p is None or p.poll() is not None:
        return
    p.send_signal(sig)
    try:
        p.wait(30)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()


def _start_rogue(run: Path, folder: Path, team: list[str], deadline: float) -> subprocess.Popen[bytes] | None:
    """The rogue client on the mission's router, once the manifest names it (None if the mission never got there)."""
    manifest = run / "manifest.json"
    while time.monotonic() < deadline:
        try:
            m = json.loads(manifest.read_text())
            break
        except (OSError, ValueError):
            time.sleep(0.2)
    else:
        return None
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAVEX_")}  # it has no key
    env["PYTHONPATH"] = str(_ROOT)
    out = open(folder / "rogue.out", "wb")  # noqa: SIM115  # closed with the process
    return subprocess.Popen([sys.executable, str(ROGUE), "--connect", m["endpoint"], "--mission", m["mission"],
                             "--robots", ",".join(["base", *team]), "--report", str(folder / "rogue.json"),
                             "--replay-after", "4"], stdout=out, stderr=subprocess.STDOUT, env=env, cwd=_ROOT)


def run_mission(d: Draw, folder: Path) -> dict[str, Any]:
    """Run the mission of ``d`` with ``cavex run`` in ``folder``; its table row with the failures found."""
    from executive.comm.auth import KEY_ENV, MissionKey

    folder.mkdir(parents=True, exist_ok=True)
    scenario_file, result_file, run = folder / "scenario.in.json", folder / "result.json", folder / "run"
    scenario_file.write_text(json.dumps(d.scenario(), indent=1))
    env = dict(os.environ)
    if d.rogue:
        env[KEY_ENV] = MissionKey.generate().hex()
    row: dict[str, Any] = {"seed": d.seed, "draw": asdict(d), "world": d.world, "team": d.robots, "policy": d.policy,
                           "faults": d.faults_text(), "load_1min": round(os.getloadavg()[0], 2), "code": code_digest()}
    began = time.monotonic()
    rogue: subprocess.Popen[bytes] | None = None
    exit_code: int | None
    with open(folder / "run.out", "wb") as out:
        p = subprocess.Popen([str(CAVEX), "run", str(scenario_file), "--json", str(result_file), "--log-dir", str(run)],
                             stdout=out, stderr=subprocess.STDOUT, env=env)
        try:
            if d.rogue:
                rogue = _start_rogue(run, folder, d.team(), began + 120)
            exit_code = p.wait(timeout=d.max_wall() + 120)
        except subprocess.TimeoutExpired:
            exit_code = None
        finally:
            _stop(p, signal.SIGINT)  # the launcher's finally stops every process it started
            _stop(rogue)
    wall = time.monotonic() - began
    result = json.loads(result_file.read_text()) if result_file.exists() else None
    report = json.loads((folder / "rogue.json").read_text()) if (folder / "rogue.json").exists() else None
    failures = check(d, run, result, exit_code, wall, report)
    row.update(exit=exit_code, wall_s=round(wall, 1), ok=not failures, failures=failures,
               known=None if result is None else f"{result['locations_known_at_base']}/{result['locations_total']}",
               steps=None if result is None else result["steps"],
               given_up=sorted({e["teammate"] for es in _robot_logs(run, d.team()).values()
                                for e in es if e.get("kind") == "lost"}),
               rogue_published=None if report is None else sum(report.get("published", {}).values()))
    return row


# ------------------------------------------------------------------ the table
def print_table(rows: list[dict[str, Any]]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console() if sys.stdout.isatty() else Console(width=220)
    t = Table(title="chaos soak: cavex run with random faults", header_style="bold")
    for col in ("seed", "world", "team", "policy", "faults", "result", "at base", "steps", "given up", "wall s", "load"):
        t.add_column(col, justify="left" if col in ("faults", "result", "policy") else "right")
    for r in rows:
        result = "[green]ok[/]" if r["ok"] else "[red]FAIL[/]"
        t.add_row(str(r["seed"]), r["world"], str(r["team"]), r["policy"], r["faults"], result, r["known"] or "-",
                  str(r["steps"] if r["steps"] is not None else "-"), ",".join(r["given_up"]) or "-",
                  f"{r['wall_s']:.0f}", f"{r['load_1min']:.1f}")
    console.print(t)
    for r in rows:
        for f in r["failures"]:
            console.print(f"seed {r['seed']}: {f}", highlight=False)


def main(argv: list[str] | None = None) -> int:
    """Run the missions; 1 when any failed, else 0."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--missions", type=int, default=40, help="how many missions (default 40)")
    parser.add_argument("--first-seed", type=int, default=1, help="the first mission's seed (default 1)")
    parser.add_argument("--seed", type=int, default=None, help="replay one mission alone and keep its log folder")
    parser.add_argument("--seeds", default=None, help="these seeds, comma-separated (the slow test's short run)")
    parser.add_argument("--logs", type=Path, default=None, help="keep every mission's logs here")
    parser.add_argument("--jobs", type=int, default=1, help="missions at once (default 1; each is ~5 processes)")
    parser.add_argument("--json", type=Path, default=Path("bench/results/chaos.json"), help="where to write the results")
    args = parser.parse_args(argv)
    if args.missions < 1:
        parser.error(f"--missions: must be at least 1, got {args.missions}")
    seeds = [args.seed] if args.seed is not None else list(range(args.first_seed, args.first_seed + args.missions))
    if args.seeds is not None:
        try:
            seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
        except ValueError:
            parser.error(f"--seeds: expected comma-separated whole numbers, got {args.seeds!r}")
    keep = args.logs
    if args.seed is not None and keep is None:
        keep = Path(f"out/chaos-{args.seed}")
    tmp = tempfile.mkdtemp(prefix="cavex-chaos-")
    logs = keep or Path(tmp)
    def one(seed: int) -> dict[str, Any]:
        d = draw(seed)
        print(f"seed {seed}: {d.world}, {d.robots} robots, {d.policy}; {d.faults_text()}", flush=True)
        folder = logs / f"seed{seed}"
        if folder.exists():
            shutil.rmtree(folder)
        row = run_mission(d, folder)
        if keep is not None:
            row["logs"] = str(folder)
        print(f"seed {seed}: {'ok' if row['ok'] else 'FAIL'} in {row['wall_s']:.0f} s" +
              "".join(f"\n  {f}" for f in row["failures"]), flush=True)
        return row

    try:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:  # each job waits on its own cavex run
            rows = list(pool.map(one, seeds))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print_table(rows)
    out = {"benchmark": "chaos", "when": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
           "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
           "load_average_at_end": os.getloadavg(), "seeds": seeds, "rows": rows}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1) + "\n")
    print(f"results: {args.json}" + (f"; logs: {keep}" if keep is not None else ""))
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
