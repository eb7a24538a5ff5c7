"""``cavex run``: a whole mission as separate OS processes talking over Zenoh.

The launcher starts the world process (ground truth, moves, sensing and the
radio medium, which judges every message at the step it was sent) as the
mission's Zenoh router on a free 127.0.0.1 port, then one process per robot,
the base station included, each a client of that router: a radio message
passes no process but the world between two robots (see :mod:`sim.hub`). It
shows progress from the base station's event log (cycle, map, data delivered),
stops every process at the end or on failure (never leaving orphans), and
writes the ``cavex-mission/1`` result.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cavex.errors import BodyFailure, CavexError, ExecutiveError, TransportError
from executive.robot.base_station import mission_seconds
from planner.cycle_plan import CyclePlan
from planner.files import write_json
from planner.network import location_order
from sim.log_folder import LogManifest, describe
from sim.result import LostData, MissionResult, plan_summaries
from sim.scenario import Scenario, check_diagrams, resolve_world

__all__ = ["keep_diagrams", "mission_result", "run_scenario"]


def _cavex(*args: str) -> list[str]:
    return [sys.executable, "-m", "cavex", *args]


def _last_runtime(log_dir: Path, robot: str, mission: str) -> tuple[dict[str, Any] | None, str]:
    """The runtime part of a robot's last checkpoint, or None and why there is none."""
    from executive.robot.checkpoint import CheckpointFile

    try:
        saved = CheckpointFile(log_dir / "checkpoints", robot, mission).load()
    except CavexError as exc:
        return None, f"what it held is unknown: {exc}"
    if saved is None:
        return None, "it left no checkpoint, what it held is unknown"
    return saved.body["runtime"], ""


def _given_up(log_dir: Path) -> set[str]:
    """The robots the base station's summary reports lost (none before it is written)."""
    try:
        return set(json.loads((log_dir / "base.summary.json").read_text()).get("lost", {}))
    except (OSError, ValueError):
        return set()


def _lost_report(robot: str, lost: dict[str, Any], known: set[str], last: tuple[dict[str, Any] | None, str]) -> LostData:
    """What only a lost robot held, from its last checkpoint against what reached the base from it."""
    from executive.comm.store import MapFragment, union_fragments

    why = f"robot {robot!r} lost for good in cycle {lost['cycle']} ({lost['reason']})"
    runtime, unknown = last
    if runtime is None:
        return LostData(label=robot, reason=f"{why}; {unknown}")
    exploring = (runtime.get("exploring") or {}).get("sightings", [])  # what it sensed on the walk it never finished
    held = union_fragments(robot, [MapFragment.model_validate(f) for f in runtime.get("collected", [])]
                           + [MapFragment.model_validate(s["seen"]) for s in exploring])
    delivered = MapFragment.model_validate(lost["delivered"])
    only = sorted(set(held.explored) - set(delivered.explored), key=location_order)
    if not only:
        return LostData(label=robot, reason=f"{why}; everything it had explored had reached the base station")
    later = [x for x in only if x in known]
    mapped = (f"; the base station mapped {'all' if len(later) == len(only) else len(later)} of them later through other robots"
              if later else "")
    return LostData(label=robot, reason=f"{why}; {len(only)} location(s) it had explored never reached the base station "
                                        f"from it: {', '.join(only)}{mapped}")


def mission_result(
    scenario: Scenario,
    world_name: str,
    total: int,
    base_at: str,
    summaries: dict[str, dict[str, Any]],
    wall: float,
    events: str | None,
    log_dir: Path | None = None,
    mission: str = "",
    step_seconds: float = 1.0,
) -> MissionResult:
    """The ``cavex-mission/1`` result from every robot's summary file (the base station's decides the numbers).

    A robot the team lost for good is reported in ``lost_data`` with what only
    it held (read from its last checkpoint); the mission is complete when the
    others finished it.
    """
    base = summaries.get("base", {})
    cycles = [CyclePlan.model_validate(c) for c in base.get("cycles", [])]
    known_ids = set(base.get("known", []))
    known = len(known_ids)
    gone: dict[str, Any] = base.get("lost", {})
    last = {r: _last_runtime(log_dir, r, mission) for r in sorted(gone, key=location_order)} if log_dir is not None else {}
    lost = [_lost_report(r, gone[r], known_ids, saved) for r, saved in last.items()]
    survivors = {r: s for r, s in summaries.items() if r not in gone}
    lost += [LostData(label=r, reason=s.get("error") or "robot did not finish")
             for r, s in survivors.items() if not s.get("completed")]
    for rid in scenario.team():
        if rid not in summaries and rid not in gone:
            lost.append(LostData(label=rid, reason="robot process wrote no summary"))
    moves = {r: int(s.get("moves") or 0) for r, s in summaries.items()}
    for r, (runtime, _why) in last.items():
        if r not in moves:
            moves[r] = int(runtime.get("moves", 0)) if runtime is not None else 0
    alive = [r for r in scenario.team() if r not in gone]
    return MissionResult(
        world=world_name,
        robots=scenario.robots,
        seed=scenario.seed,
        locations_total=total,
        locations_known_at_base=known,
        complete=known == total and not base.get("frontiers", True) and all(survivors.get(r, {}).get("completed") for r in alive),
        robots_home=all(survivors.get(r, {}).get("at") == base_at for r in alive if r != "base"),
        steps=int(base.get("steps", 0)),
        home_step=int(base.get("home_step", 0)),
        data_seconds=mission_seconds(int(base.get("steps", 0)), step_seconds, float(base.get("data_planning_seconds", 0.0))),
        mission_seconds=mission_seconds(int(base.get("home_step", 0)), step_seconds, float(base.get("planning_seconds", 0.0))),
        cycles=len(cycles),
        transitions={r: moves.get(r, 0) for r in sorted(scenario.team(), key=location_order) if r != "base"},
        plans=plan_summaries(cycles),
        planning_seconds_total=round(float(base.get("planning_seconds", 0.0)), 3),
        wall_seconds=round(wall, 3),
        lost_data=lost,
        events=events,
    )


def _stop(procs: list[subprocess.Popen[bytes]], grace: float = 5.0) -> None:
    """SIGTERM every process that still runs, then SIGKILL what does not exit in time."""
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):  # pragma: no cover
                p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace
    for p in procs:
        left = max(0.1, deadline - time.monotonic())
        try:
            p.wait(left)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()



class _LogFollower:
    """The lines a JSON-lines log gained since the last look (a partly written last line waits)."""

    def __init__(self, path: Path, from_end: bool = False) -> None:
        self.path = path
        self.offset = path.stat().st_size if from_end and path.exists() else 0

    def new(self) -> list[dict[str, Any]]:
        try:
            with open(self.path, "rb") as f:
                f.seek(self.offset)
                data = f.read()
        except FileNotFoundError:
            return []
        end = data.rfind(b"\n") + 1
        self.offset += end
        out = []
        for line in data[:end].splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out


_PORT_ATTEMPTS = 3
"""How many free ports the launcher tries for the world's router."""

WORLD = "world"
"""The world process's name among the supervised ones (and in a scenario's crashes)."""


class _Supervisor:
    """Kills processes as the scenario's crashes say, and starts crashed ones again.

    A robot or world process that dies of a signal (``kill -9`` by the
    scenario, by a user, or a crash) is started again with the same command, up
    to ``limits.max_restarts`` times, unless the scenario loses it for good. The
    world carries on from its saved positions; a robot from its checkpoint.
    Every kill and restart goes to ``launcher.jsonl``.
    """

    def __init__(self, scenario: Scenario, log: Path, launch: Callable[[str], None]) -> None:
        self.crashes = list(scenario.crashes)
        self.armed: dict[int, float] = {}
        self.max_restarts = scenario.limits.max_restarts
        self.restarts: dict[str, int] = {}
        self.restart_at: dict[str, float] = {}
        self.lost: set[str] = set()
        self.log = log
        self.folder = log.parent
        self.follow: dict[int, _LogFollower] = {}
        self.launch = launch

    def _event(self, kind: str, **fields: Any) -> None:
        with open(self.log, "a", encoding="utf-8") as f:
            f.write(json.dumps({"time": round(time.time(), 3), "kind": kind, **fields}) + "\n")

    def running(self, robots: dict[str, subprocess.Popen[bytes]]) -> bool:
        """Whether the mission goes on: a robot (not lost for good) runs or is about to start again."""
        return bool(set(self.restart_at) - {WORLD}) or any(
            p.poll() is None for r, p in robots.items() if r not in self.lost and r != WORLD
        )

    def inject(self, cycles: int, robots: dict[str, subprocess.Popen[bytes]]) -> None:
        now = time.monotonic()
        for i, c in enumerate(self.crashes):
            if i in self.armed or cycles < c.cycle:
                continue
            if c.on is None:
                self.armed[i] = now + c.after
                continue
            follow = self.follow.setdefault(i, _LogFollower(self.folder / f"{c.robot}.jsonl", from_end=True))
            if any(e.get("kind") == c.on for e in follow.new()):
                self.armed[i] = now + c.after
        for i, c in enumerate(self.crashes):
            due = self.armed.get(i)
            if due is not None and due <= now and robots[c.robot].poll() is None:
                robots[c.robot].kill()
                robots[c.robot].wait()
                self.armed[i] = float("inf")
                self._event("killed", robot=c.robot, cycle=cycles, restart=c.restart)
                if c.restart:
                    self.restart_at[c.robot] = now + c.down
                else:
                    self.lost.add(c.robot)
        for rid, at in list(self.restart_at.items()):
            if at <= now:
                del self.restart_at[rid]
                self._start_again(rid, "scenario")

    def _start_again(self, rid: str, why: str) -> None:
        self.restarts[rid] = self.restarts.get(rid, 0) + 1
        self._event("restarted", robot=rid, why=why, restarts=self.restarts[rid])
        self.launch(rid)

    def failed(self, robots: dict[str, subprocess.Popen[bytes]]) -> bool:
        """Whether the base station or the world failed for good (then the mission stops); crashed ones start again.

        A robot whose body failed (exit status 5) is lost, not a failure: the
        mission goes on without it (``body_failed``). So is a mobile robot whose
        process ends with another error, or dies once more than
        ``max_restarts`` allows: it is gone for good like one the scenario
        kills, its teammates give it up by the rule of :mod:`executive.robot.vigil`
        (``failed`` in ``launcher.jsonl``; its summary, if it wrote one, says why).
        """
        for rid, p in robots.items():
            rc = p.poll()
            if rc is None or rc == 0 or rid in self.lost or rid in self.restart_at:
                continue
            if rc < 0 and self.restarts.get(rid, 0) < self.max_restarts:
                self._event("crashed", robot=rid, signal=-rc)
                self._start_again(rid, f"signal {-rc}")
                continue
            if rc == BodyFailure.exit_code and rid != WORLD:  # the robot stopped on its diagram's BODY_FAILED path
                self._event("body_failed", robot=rid)
                self.lost.add(rid)  # the team goes on without it, as without a robot lost for good
                continue
            if rid in (WORLD, "base"):
                return True
            self._event("failed", robot=rid, exit=rc)
            self.lost.add(rid)
        return False


class _Status:
    """What the progress line shows, from the base station's event log: cycle, map, data delivered."""

    def __init__(self) -> None:
        self.cycle = 0
        self.known: int | None = None
        self.frontiers: int | None = None
        self.deliveries = 0
        self.delivered_locations = 0

    def update(self, events: list[dict[str, Any]]) -> bool:
        """Take in new events; whether anything shown changed."""
        changed = False
        for e in events:
            if e.get("kind") == "planned":
                self.cycle = max(self.cycle, int(e.get("cycle", 0)))
                self.known, self.frontiers = e.get("known"), e.get("frontiers")
                changed = True
            elif e.get("kind") == "information" and "step" in e:  # a fragment merged at the base station
                self.deliveries += 1
                self.delivered_locations += int(e.get("locations", 0))
                changed = True
        return changed

    def note(self) -> str:
        parts = [f"cycle {self.cycle}"]
        if self.known is not None:
            parts.append(f"{self.known} locations known, {self.frontiers} frontiers")
        parts.append(f"{self.deliveries} map fragments at base ({self.delivered_locations} locations)")
        return " · ".join(parts)


def _start_standin(scenario: Scenario, rid: str, mission: str, endpoint: str, log_dir: Path) -> subprocess.Popen[bytes]:
    """``cavex ros2-standin`` for robot ``rid`` of the mission, with the scenario's ros2 names and its faults."""
    r = scenario.ros2
    args = ["ros2-standin", "--robot", rid, "--mission", mission, "--connect", endpoint, "--domain", str(r.domain),
            "--namespace", r.namespace(rid), "--odometry", r.odometry, "--action", r.action, "--graph", r.graph,
            "--frame", r.frame]
    for fault in scenario.body_faults:
        if fault.robot == rid:
            args += ["--misbehave", fault.how, "--misbehave-goal", str(fault.goal)]
    out = open(log_dir / f"standin-{rid}.out", "wb")  # noqa: SIM115 - open while the stand-in runs
    return subprocess.Popen(_cavex(*args), stdout=out, stderr=subprocess.STDOUT)


def keep_diagrams(
    scenario: Scenario, base_dir: Path | None, log_dir: Path, checked: bool = False,
) -> str | dict[str, str] | None:
    """Check the scenario's diagrams as the robots will load them, and keep a copy of each in the log folder.

    Returns the scenario's ``diagram`` field pointing at the copies (None: every
    robot runs the shipped diagram). A bad diagram fails here (unless ``checked``
    says :func:`sim.scenario.check_diagrams` passed already), before anything is
    deleted or any process starts, naming its file and element.
    """
    chosen = scenario.diagrams(base_dir)
    if not chosen:
        return None
    if not checked:
        check_diagrams(scenario, base_dir)
    folder = log_dir / "diagrams"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    copies: dict[Path, str] = {}
    for rid, path in chosen.items():
        if path not in copies:
            name = path.name if not (folder / path.name).exists() else f"{rid}-{path.name}"
            shutil.copyfile(path, folder / name)
            copies[path] = str((folder / name).resolve())
    if isinstance(scenario.diagram, str):
        return copies[chosen["base"]]
    return {rid: copies[path] for rid, path in chosen.items()}


def run_scenario(
    scenario: Scenario,
    scenario_file: Path,
    log_dir: Path,
    base_dir: Path | None = None,
    progress: Callable[[int, str], None] | None = None,
    world_up: Callable[[LogManifest], None] | None = None,
) -> MissionResult:
    """Run ``scenario`` as one process per robot; always stops every process it started.

    The log folder describes itself (:mod:`sim.log_folder`). ``world_up`` is
    called with its manifest once the world (the mission's router) answers and
    before any robot starts: ``cavex run --monitor`` starts the monitor there,
    so that it sees the mission from its first event.
    """
    from executive.comm.zenoh_config import free_port, local_endpoint
    from executive.workflow.diagram import default_diagram
    from sim.hub import connect_when_up
    from sim.world_service import wait_for_world

    world = resolve_world(scenario, base_dir)  # the input is checked before anything is deleted or written
    check_diagrams(scenario, base_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(log_dir / "checkpoints", ignore_errors=True)  # a new mission: no robot resumes an old one
    world_file = log_dir / "world.json"
    write_json(world_file, world)
    mission = f"{scenario.name}-{os.getpid()}"
    scenario_copy = log_dir / "scenario.json"
    data = scenario.model_dump(mode="json", exclude_none=True)
    data["world"] = str(world_file.resolve())
    if scenario.ros2_robots():  # a stand-in robot moves at the world's pace, and so the plan's steps
        data.setdefault("ros2", {})["step_seconds"] = max(0.005, world.step_seconds * scenario.time_scale)
    diagrams = keep_diagrams(scenario, base_dir, log_dir, checked=True)
    if diagrams:
        data["diagram"] = diagrams
    scenario_copy.write_text(json.dumps(data, indent=1))
    faults_args: list[str] = []
    if scenario.faults is not None:
        faults_file = log_dir / "faults.json"
        faults_file.write_text(scenario.faults.model_dump_json())
        faults_args = ["--faults", str(faults_file)]
    began = time.monotonic()
    procs: list[subprocess.Popen[bytes]] = []

    def terminated(signum: int, _frame: object) -> None:
        raise SystemExit(128 + signum)  # unwinds through the finally below, which stops every process

    previous = signal.signal(signal.SIGTERM, terminated) if threading.current_thread() is threading.main_thread() else None
    session = None
    try:
        team = scenario.team()
        robots: dict[str, subprocess.Popen[bytes]] = {}
        """Every supervised process: the robots and, under the name ``world``, the world with its radio."""
        commands: dict[str, list[str]] = {}

        def launch(rid: str) -> None:
            rout = open(log_dir / f"{rid}.out", "ab")  # noqa: SIM115 - open while the robot runs
            p = subprocess.Popen(commands[rid], stdout=rout, stderr=subprocess.STDOUT)
            procs.append(p)
            robots[rid] = p

        (log_dir / "world.out").write_bytes(b"")
        for attempt in range(_PORT_ATTEMPTS):  # another process may take the free port before the world binds it
            endpoint = local_endpoint(free_port())
            commands[WORLD] = _cavex(
                "world", str(world_file), "--mission", mission, "--listen", endpoint,
                "--time-scale", str(scenario.time_scale), "--out-dir", str(log_dir),
                "--state-dir", str(log_dir / "checkpoints"), *faults_args,  # cleared above with the robots
                "--radio-seed", str(scenario.seed),
                *[x for r in team for x in ("--robot", r)],
            )
            launch(WORLD)
            world_proc = robots[WORLD]
            try:
                session = connect_when_up(endpoint, "launcher session", 30.0, alive=lambda: world_proc.poll() is None)
                break
            except TransportError as exc:
                if world_proc.poll() is None:
                    raise
                if attempt == _PORT_ATTEMPTS - 1:
                    said = (log_dir / "world.out").read_text(errors="replace").strip().splitlines()[-5:]
                    raise ExecutiveError(f"the world process exited ({exc}); it said: " + " / ".join(said)) from None
        assert session is not None
        wait_for_world(session, mission, timeout=30.0)
        sources = scenario.diagrams(base_dir)
        shared = sources["base"] if isinstance(scenario.diagram, str) else default_diagram()
        own = {rid: (Path(kept), sources[rid]) for rid, kept in diagrams.items()} if isinstance(diagrams, dict) else {}
        manifest = describe(log_dir, mission, scenario.name, team, world.base, shared, endpoint, own=own)
        if world_up is not None:
            world_up(manifest)
        for rid in scenario.ros2_robots():  # a stand-in ROS 2 robot serves each ros2 body, on the world
            procs.append(_start_standin(scenario, rid, mission, endpoint, log_dir))
        for rid in team:
            commands[rid] = _cavex("robot", "--id", rid, "--scenario", str(scenario_copy), "--mission", mission,
                                   "--connect", endpoint, "--out-dir", str(log_dir))
            (log_dir / f"{rid}.out").write_bytes(b"")
            launch(rid)
        supervisor = _Supervisor(scenario, log_dir / "launcher.jsonl", launch)
        deadline = began + scenario.limits.max_wall_seconds + 30
        status = _Status()
        base_log = _LogFollower(log_dir / "base.jsonl")
        while supervisor.running(robots):
            if time.monotonic() > deadline:
                raise ExecutiveError(f"mission {scenario.name!r} exceeded {scenario.limits.max_wall_seconds} s")
            changed = status.update(base_log.new())
            if robots["base"].poll() == 0:  # the base station finished: robots it gave up are not waited for
                supervisor.lost |= _given_up(log_dir)
            supervisor.inject(status.cycle, robots)
            if supervisor.failed(robots):
                break
            if progress is not None and changed:
                progress(status.cycle, status.note())
            time.sleep(0.1)
        # a robot that failed takes the mission down: stop the others, keep what they wrote
        for r, p in robots.items():
            if r != WORLD and p.poll() is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(2.0)
    finally:
        _stop(procs)
        if session is not None:
            session.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    summaries: dict[str, dict[str, Any]] = {}
    for rid in scenario.team():
        f = log_dir / f"{rid}.summary.json"
        if f.exists():
            summaries[rid] = json.loads(f.read_text())
    result = mission_result(
        scenario, world.name or scenario.world, len(world.network.locations), world.base, summaries,
        time.monotonic() - began, str(log_dir / "base.jsonl"), log_dir, mission, world.step_seconds,
    )
    if not summaries:
        raise CavexError(f"no robot of mission {scenario.name!r} reported; see the *.out files in {log_dir}")
    return result
