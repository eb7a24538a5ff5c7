"""One robot as its own OS process: Zenoh session, body, BPMN host, summary file.

``cavex robot --id r2 --scenario S.json --mission M --connect tcp/127.0.0.1:PORT``
runs :func:`run_robot_process`.  It writes ``<log-dir>/<id>.jsonl`` (its event
log) and, when it ends, ``<log-dir>/<id>.summary.json`` (moves, executed
trace, messages, and for the base station its map and cycle plans), which the
launcher turns into the mission result.  It stops on SIGINT/SIGTERM and when
its parent (the launcher) goes away, always closing its Zenoh session.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cavex.errors import BodyFailure, ExecutiveError

if TYPE_CHECKING:
    from executive.robot.body import BodyFactory
    from executive.robot.event_log import EventLog
    from executive.robot.runtime import RobotRuntime

__all__ = ["ROUTER_PATIENCE", "run_robot_process", "summary_of"]

ROUTER_PATIENCE = 60.0
"""Seconds a robot process tries to reach its router before it gives up (the router may be starting again)."""


def summary_of(runtime: RobotRuntime, completed: bool, error: str | None = None) -> dict[str, Any]:
    """What the launcher needs from one robot after the mission."""
    from executive.comm.auth import AuthenticatedTransport
    out: dict[str, Any] = {
        "robot": runtime.robot,
        "completed": completed,
        "error": error,
        "ended_alone": runtime.ended_alone,
        "moves": runtime.moves,
        "at": runtime.here(),
        "trace": runtime.trace,
        "sent": runtime.sent,
        "resent": runtime.couriers.resends(),
        "restarts": runtime.checkpoints.restarts,
        "checkpoints": runtime.checkpoints.writes,
        "auth": runtime.transport.stats.rejections() if isinstance(runtime.transport, AuthenticatedTransport) else None,
    }
    station = runtime.station
    if station is not None:
        net, frontiers = station.known()
        out["known"] = sorted(net.ids)
        out["frontiers"] = frontiers
        out["steps"] = station.steps
        out["home_step"] = station.home_step
        out["reason"] = station.reason
        out["stranded"] = station.stranded
        out["lost"] = {r: {"cycle": c, "reason": why, "delivered": station.received_from(r).model_dump(mode="json")}
                       for r, (c, why) in station.lost.items()}
        out["planning_seconds"] = station.planning_seconds
        out["data_planning_seconds"] = station.data_planning_seconds
        out["cycles"] = [c.model_dump(mode="json", by_alias=True) for c in station.cycles]
        out["homing"] = station.homing.model_dump(mode="json", by_alias=True) if station.homing is not None else None
    return out


def run_robot_process(
    robot: str,
    scenario_path: str,
    mission: str,
    connect: list[str],
    log_dir: str | None = None,
    zenoh_file: str | None = None,
    diagram: str | None = None,
    key_file: str | None = None,
    checkpoint_dir: str | None = None,
    body: str | None = None,
) -> int:
    """Run one robot until the mission ends; returns the process exit status.

    ``body`` names the robot's body (:mod:`executive.robot.body`): a ``cavex.bodies``
    entry point or ``module:factory``; None takes the scenario's (``world`` unless it says). ``diagram`` overrides the scenario's.

    Its checkpoint lives in ``checkpoint_dir`` (default ``<log_dir>/checkpoints``);
    started again with the same command after a crash, it resumes from there.
    """
    # Before the token only what the token needs (each ms here is 10 ms of 20 robots' discovery on two cores):
    # the checkpoint (hashlib), the bodies and the rest load once the world can see this robot.
    from cavex.textfile import read_text
    from executive.comm.presence import Presence
    from executive.comm.zenoh_config import open_when_up, zenoh_config

    read_text(scenario_path)  # a missing file is reported before anything touches the network
    from cavex.checks import Checks

    c = Checks(f"cavex robot {robot}")  # the paths, before the network: a stat each, nothing heavy loaded
    c.folder_to_write(Path(log_dir) if log_dir else None, "--out-dir")
    c.folder_to_write(Path(checkpoint_dir) if checkpoint_dir else None, "--checkpoint-dir")
    for flag, name in (("--diagram", diagram), ("--key-file", key_file), ("--zenoh-config", zenoh_file)):
        c.file_to_read(Path(name) if name else None, flag)
    c.done()
    make_body: BodyFactory | None = None
    if body is not None:  # a bad --body fails before the network
        from executive.robot.body import body_factory

        make_body = body_factory(body)
    # a router started (again, after a crash) at the same time may take seconds to listen on a loaded machine
    session = open_when_up(lambda: zenoh_config("client", connect=connect, config_file=zenoh_file), f"robot {robot}",
                           ROUTER_PATIENCE)
    log_file: EventLog | None = None
    parent = os.getppid()
    try:
        # The inbox and the liveliness token come first, with nothing but Zenoh loaded: the world places
        # this robot while it loads pydantic, the scenario and the engine (20 robots started at once on
        # two cores are all placed in about 1 s, not 2.5 s), and what reaches it meanwhile
        # waits in the inbox. A robot whose scenario turns out bad withdraws its token as it exits.
        presence = Presence(session, mission, robot, follow=False)  # tokens are no sign of life (executive.robot.vigil)
        from executive.comm.auth import with_mission_key
        from executive.comm.zenoh_transport import ZenohTransport, install_signal_handlers
        from executive.robot.body import BodyContext, body_factory
        from executive.robot.checkpoint import CheckpointFile
        from executive.robot.scenario import load_mission

        scenario, base_dir = load_mission(scenario_path)
        team = scenario.team()
        if robot not in team:
            raise ExecutiveError(
                f"robot {robot!r} is not in scenario {scenario.name!r}; its robots are {', '.join(team)}"
            )
        logs = Path(log_dir) if log_dir else None
        if logs is not None:
            logs.mkdir(parents=True, exist_ok=True)
        folder = Path(checkpoint_dir) if checkpoint_dir else (logs / "checkpoints" if logs is not None else None)
        checkpoint = CheckpointFile(folder, robot, mission) if folder is not None else None
        resuming = checkpoint is not None and (checkpoint.path.exists() or checkpoint.previous.exists())
        from executive.comm.keys import MissionKeys
        from executive.robot.event_log import EventLog

        file = open(logs / f"{robot}.jsonl", "a" if resuming else "w", encoding="utf-8") if logs is not None else None  # noqa: SIM115 - the event log closes it
        log_file = EventLog(file, session, MissionKeys(mission).events(robot))  # the file, and live on events/<robot>
        from executive.robot.host import RobotHost
        from executive.robot.operations import check_diagram, mission_registry
        from executive.robot.reporting import ReportingRuntime
        from executive.robot.runtime import RobotConfig

        registry = mission_registry()  # and users' own operations (entry point group cavex.operations)
        chosen = diagram if diagram is not None else scenario.diagram_for(robot, base_dir)
        check_diagram(chosen, registry)  # a bad diagram fails before the wait for the body
        transport = with_mission_key(ZenohTransport(robot, mission, session, presence=presence), team, key_file)
        if make_body is None:
            make_body = body_factory(scenario.body_for(robot))
        robot_body = make_body(BodyContext(robot, mission, session, timeout=30.0, settings={"ros2": scenario.ros2}))

        cfg = RobotConfig(
            robot=robot,
            base_robot="base",
            mission=mission,
            step_seconds=robot_body.step_seconds,
            resend_interval=scenario.resend_interval,
            exploration_steps=scenario.exploration_steps,
            policy=scenario.policy,
            solver=scenario.planner.solver,
            time_limit=scenario.planner.time_limit,
            max_cycles=scenario.limits.max_cycles,
            clusters=scenario.planner.clusters,
            team=tuple(team),
            lost_after=scenario.limits.lost_after,
            grace_steps=scenario.limits.grace_steps,
            plan_wait_cycles=scenario.limits.plan_wait_cycles,
            plan_wait_steps=scenario.limits.plan_wait_steps,
            grace_seconds=scenario.limits.grace_seconds,
        )
        runtime = ReportingRuntime(cfg, transport, robot_body, log_file=log_file)  # type: ignore[arg-type]
        runtime.report_messages()
        if runtime.is_base:
            runtime.planning.initial_knowledge(team)
        host = RobotHost(runtime, diagram=chosen, registry=registry, checkpoint=checkpoint)

        def shut_down() -> None:
            host.stop.set()
            robot_body.close()

        restore = install_signal_handlers(shut_down)

        def watch_parent() -> None:
            while not host.stop.is_set():
                if os.getppid() != parent:
                    shut_down()
                time.sleep(0.5)

        threading.Thread(target=watch_parent, daemon=True).start()
        error = None
        status = 1
        try:
            done = host.run(scenario.limits.max_wall_seconds)
        except Exception as exc:  # reported in the summary and the exit status
            done, error = False, f"{type(exc).__name__}: {exc}"
            status = exc.exit_code if isinstance(exc, BodyFailure) else 1
        finally:
            restore()
        if runtime.body_failure is not None:  # the diagram's BODY_FAILED path ended the workflow
            done, error, status = False, f"BodyFailure: {runtime.body_failure}", BodyFailure.exit_code
        if logs is not None:
            (logs / f"{robot}.summary.json").write_text(json.dumps(summary_of(runtime, done, error)))
        transport.close()
        return 0 if done else status
    finally:
        if log_file is not None:
            log_file.close()
        with contextlib.suppress(Exception):  # pragma: no cover - closing twice
            session.close()
