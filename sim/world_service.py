"""The world process: ground truth, robot motion and sensing, and the radio medium, on Zenoh.

:class:`WorldService` holds the :class:`~sim.world.World`, where every robot is
(a step-indexed :class:`~sim.positions.PositionHistory`, the one authority on
positions) and the :class:`~sim.radio.Radio`, which reads that history
directly under the same lock. It serves, per robot (see
:mod:`executive.comm.zenoh_transport` for the whole key table):

``cavex/<m>/world/move/<robot>``
    query payload ``{"to": location, "step": t}``: move along a mobility arc
    from where the robot stands at step ``t`` to ``to``; the reply (the new
    :class:`~sim.positions.PositionReport`) comes when the move is done,
    ``world.step_seconds * time_scale`` seconds later per step the move takes
    (an edge's ``steps``, :mod:`planner.durations`; inside a long passage the
    radio reaches the robot from nowhere). ``to`` equal to the
    robot's location is a wait and is answered at once. Refused (``reply_err``
    with the reason) for an unknown location, a non-edge, a robot already
    moving, or a step before the robot's latest one.
``cavex/<m>/world/sense/<robot>``
    the neighbourhood the robot sees where it stands: its location, its
    neighbours along the tunnels, and the mobility and communication edges
    touching it (a radio link's far end is not seen from here), in the
    network format of the world file (so a robot can merge them into its map).
``cavex/<m>/world/position/<robot>``
    where the robot is (``*`` answers one reply per robot).
``cavex/<m>/world/info``
    world name, base, ``step_seconds``, ``time_scale``, seconds per move, robots.
``cavex/<m>/world/swap/<robot>``
    a round of the explorers' in-field swaps (:mod:`sim.rounds`): payload
    ``{"step": k, "peers": {robot: first step}, "swap": {...}}``, answered
    with the JSON list of the swaps the robot hears at step ``k`` once the
    round is ready; ``{"step": k, "leave": true}`` says its walk has ended.

and publishes a :class:`~sim.positions.PositionReport` on
``cavex/<m>/pos/<robot>`` whenever a robot joins, starts a move or arrives.

A robot joins (is placed at the base at step 0) when it is named in
``robots``, when its liveliness token ``cavex/<m>/alive/<robot>`` appears, or
at its first request, whichever comes first.

:class:`~sim.world_client.WorldClient` (re-exported here) is the motion and sensing interface a robot's
executive uses; it lives in its own module so that a robot does not load the radio.
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

from executive.comm.keys import MissionKeys
from executive.comm.zenoh_config import zenoh_message
from executive.robot.checkpoint import CheckpointFile
from planner.validation import ID_PATTERN
from sim.positions import PositionHistory, PositionReport, inside_passage
from sim.radio import Radio, RadioFaults
from sim.rounds import SwapRounds, parse_post
from sim.timers import Timers
from sim.world_client import WorldClient, WorldRefused, wait_for_world

if TYPE_CHECKING:  # a robot process imports this module for its client only
    from sim.world import World

__all__ = ["RADIO_LOG", "WorldClient", "WorldRefused", "WorldService", "wait_for_world"]

log = logging.getLogger(__name__)

RADIO_LOG = "radio.jsonl"
"""File name of the radio's decision log inside ``log_dir``."""

_ID = re.compile(ID_PATTERN)


class _Refusal(Exception):
    """Internal: a request the world answers with ``reply_err``."""


@dataclass
class _Move:
    origin: str
    target: str
    step: int
    query: zenoh.Query | None
    steps: int = 1
    """How many steps the move takes (more than 1 through a long passage)."""


class WorldService:
    """The simulated world of one mission, served on a Zenoh session.

    Parameters
    ----------
    session
        an open Zenoh session (a client of the hub); the service never closes it.
    world
        the ground truth.
    mission
        the mission id (key prefix).
    time_scale
        wall seconds per simulated second: a move takes
        ``world.step_seconds * time_scale`` seconds (0: instant).
    faults
        radio fault injection (default: a perfect radio).
    log_dir
        where the radio writes its decision log (:data:`RADIO_LOG`); default: no log file.
    robots
        robots to place at the base at step 0 right away.
    join_on_liveliness
        also place each robot whose liveliness token appears.
    publish_events
        let the radio publish each decision on ``cavex/<m>/events/radio``.
    state
        where the world keeps every robot's position history (written
        atomically on each change); started again after a crash, it carries on
        from there. A move under way at the crash counts as done: its arrival
        is in the history from the moment it began.
    radio_seed
        seeds the draws of the world's ``tunnel`` radio (the scenario's seed);
        unused under ``range``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        world: World,
        mission: str,
        *,
        time_scale: float = 1.0,
        faults: RadioFaults | None = None,
        log_dir: str | Path | None = None,
        robots: Iterable[str] = (),
        join_on_liveliness: bool = True,
        publish_events: bool = False,
        state: CheckpointFile | None = None,
        radio_seed: int = 0,
    ) -> None:
        if time_scale < 0:
            raise ValueError(f"time_scale must be >= 0, got {time_scale}")
        self.session = session
        self.world = world
        self.mission = mission
        self.keys = MissionKeys(mission)
        self.time_scale = time_scale
        self.lock = threading.RLock()
        self.history = PositionHistory(self.lock)
        self._moving: dict[str, _Move] = {}
        self._timers = Timers(f"world-moves-{mission}")
        self._closed = False
        self._declared: list[Any] = []
        self.state = state
        self.restored = self._restore()
        for robot in robots:
            self.place(robot)
        self.log_path = Path(log_dir) / RADIO_LOG if log_dir is not None else None
        self.radio = Radio(
            session,
            mission,
            world.network,
            positions=self.history,
            faults=faults,
            log_path=self.log_path,
            publish_events=publish_events,
            tunnel=world.tunnel,
            base=world.base,
            seed=radio_seed,
            capacity_window=time_scale,  # one simulated second of radio time
        )
        self.rounds = SwapRounds(self.history, world.network, self.lock, out=self.radio.out)
        try:
            declare = session.declare_queryable
            self._declared += [
                declare(self.keys.world("move", "*"), self._on_move),
                declare(self.keys.world("sense", "*"), self._on_sense),
                declare(self.keys.world("position", "*"), self._on_position),
                declare(self.keys.world("info"), self._on_info),
                declare(self.keys.world("swap", "*"), self._on_swap),
            ]
            if join_on_liveliness:
                self._declared.append(
                    session.liveliness().declare_subscriber(self.keys.alive("*"), self._on_alive, history=True)
                )
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------- state
    def _restore(self) -> bool:
        """Take the position history a crashed world left behind; True if there was one."""
        if self.state is None:
            return False
        saved = self.state.load()
        if saved is None:
            return False
        with self.lock:
            for robot, records in saved.body["history"].items():
                for step, location in records:
                    self.history.record(robot, int(step), str(location))
        return True

    def _save(self) -> None:
        if self.state is not None:
            with self.lock:
                self.state.write({"history": {r: self.history.records(r) for r in self.history.robots()}})

    @property
    def move_seconds(self) -> float:
        """Wall seconds one move takes."""
        return self.world.step_seconds * self.time_scale

    def place(self, robot: str, location: str | None = None, step: int = 0) -> None:
        """Put ``robot`` at ``location`` (default: the base) at ``step``, if it is not placed already.

        Raises
        ------
        ValueError
            for a bad robot id or an unknown location.
        """
        if not _ID.match(robot):
            raise ValueError(f"bad robot id {robot!r}")
        location = self.world.base if location is None else location
        if location not in self.world.network.mobility:
            raise ValueError(f"unknown location {location!r}")
        with self.lock:
            if robot in self.history:
                return
            self.history.record(robot, step, location)
            self._save()
            report = self._report(robot)
        self._publish(report)

    def _report(self, robot: str) -> PositionReport:
        """Where ``robot`` is now (hold the lock)."""
        move = self._moving.get(robot)
        if move is not None:
            return PositionReport(robot=robot, location=move.origin, step=move.step, moving_to=move.target,
                                  arrival=move.step + move.steps if move.steps > 1 else None)
        latest = self.history.latest(robot)
        assert latest is not None
        return PositionReport(robot=robot, location=latest[1], step=latest[0])

    def position(self, robot: str) -> PositionReport | None:
        """Where ``robot`` is now (``moving_to`` set during a move), or ``None`` if it has not joined."""
        with self.lock:
            return self._report(robot) if robot in self.history else None

    def robots(self) -> list[str]:
        """Robots that have joined, sorted."""
        return self.history.robots()

    def _publish(self, report: PositionReport) -> None:
        try:
            key = self.keys.pos(report.robot)
            self.session.put(key, report.model_dump_json(), encoding=zenoh.Encoding.APPLICATION_JSON)
        except zenoh.ZError as exc:
            if not self._closed:
                log.warning("world could not publish the position of %s: %s", report.robot, zenoh_message(exc))

    # --------------------------------------------------------------- moving
    def request_move(self, robot: str, to: str, step: int, query: zenoh.Query | None = None) -> PositionReport | None:
        """Start moving ``robot`` to ``to`` from where it stands at ``step``.

        Returns the report to answer at once (a wait, or an instant move), or
        ``None`` when the move completes later (then ``query`` is answered then).

        Raises
        ------
        _Refusal
            with the reason when the move is not allowed.
        """
        net = self.world.network
        if not isinstance(to, str) or to not in net.mobility:
            raise _Refusal(f"unknown location {to!r}")
        if not isinstance(step, int) or isinstance(step, bool) or step < 0:
            raise _Refusal(f"step must be a whole number >= 0, got {step!r}")
        self.place(robot)
        with self.lock:
            if self._closed:
                raise _Refusal("the world is shutting down")
            if robot in self._moving:
                m = self._moving[robot]
                raise _Refusal(f"already moving from {m.origin!r} to {m.target!r} (started at step {m.step})")
            latest_step, here = self.history.latest(robot)  # type: ignore[misc]
            if step < latest_step:
                raise _Refusal(f"step {step} is before the robot's latest step {latest_step} (at {here!r})")
            if to == here:
                return PositionReport(robot=robot, location=here, step=step)
            if not net.mobility.has_edge(here, to):
                raise _Refusal(f"no mobility edge from {here!r} to {to!r}")
            steps: int = net.mobility[here][to]["steps"]
            self.history.record(robot, step, here)
            if steps > 1:  # inside the passage it is nowhere the radio reaches
                self.history.record(robot, step + 1, inside_passage(robot))
            self.history.record(robot, step + steps, to)
            self._save()
            self._timers.call_later(0, self.rounds.check)  # a round may have waited on where it is now
            if self.move_seconds <= 0:
                report = PositionReport(robot=robot, location=to, step=step + steps)
                self._publish(report)
                return report
            self._moving[robot] = _Move(here, to, step, query, steps)
            started = self._report(robot)
        self._publish(started)
        self._timers.call_later(self.move_seconds * steps, lambda: self._arrive(robot))
        return None

    def _arrive(self, robot: str) -> None:
        with self.lock:
            move = self._moving.pop(robot, None)
            if move is None:
                return
            report = PositionReport(robot=robot, location=move.target, step=move.step + move.steps)
        self._publish(report)
        if move.query is not None:
            with move.query as query:
                query.reply(self.keys.world("move", robot), report.model_dump_json())

    # -------------------------------------------------------------- sensing
    def sense(self, robot: str) -> dict[str, Any]:
        """The neighbourhood ``robot`` sees where it stands (see the module docstring).

        Raises
        ------
        _Refusal
            while the robot is moving.
        """
        self.place(robot)
        with self.lock:
            if robot in self._moving:
                m = self._moving[robot]
                raise _Refusal(f"cannot sense while moving from {m.origin!r} to {m.target!r}")
            step, here = self.history.latest(robot)  # type: ignore[misc]
        net = self.world.network
        mobility = [e for e in net.mobility_edges if here in (e.u, e.v)]
        communication = [e for e in net.communication_edges if here in (e.u, e.v)]
        seen = {here} | {x for e in mobility for x in (e.u, e.v)}  # a radio link does not show where it leads
        return {
            "robot": robot,
            "step": step,
            "location": here,
            "locations": [loc.model_dump(mode="json", exclude_none=True) for loc in net.locations if loc.id in seen],
            "mobility_edges": [e.model_dump(mode="json") for e in mobility],
            "communication_edges": [e.model_dump(mode="json") for e in communication],
        }

    def info(self) -> dict[str, Any]:
        """What a client may want to know about the world and its timing."""
        return {
            "mission": self.mission,
            "world": self.world.name,
            "base": self.world.base,
            "step_seconds": self.world.step_seconds,
            "time_scale": self.time_scale,
            "move_seconds": self.move_seconds,
            "longest_move_seconds": self.move_seconds * max((e.steps for e in self.world.network.mobility_edges), default=1),
            "robots": self.robots(),
        }

    # --------------------------------------------------------- queryables
    def _robot_of(self, query: zenoh.Query) -> str:
        robot = self.keys.last_chunk(str(query.key_expr))
        if not _ID.match(robot):
            raise _Refusal(f"bad robot id {robot!r} in key {query.key_expr}")
        return robot

    @staticmethod
    def _body(query: zenoh.Query) -> dict[str, Any]:
        raw = query.payload.to_bytes() if query.payload is not None else b""
        try:
            body = json.loads(raw or b"{}")
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise _Refusal(f"request payload is not JSON: {exc}") from None
        if not isinstance(body, dict):
            raise _Refusal("request payload must be a JSON object")
        return body

    def _on_move(self, query: zenoh.Query) -> None:
        try:
            robot = self._robot_of(query)
            body = self._body(query)
            unknown = sorted(set(body) - {"to", "step"})
            if unknown or "to" not in body or "step" not in body:
                raise _Refusal(f'move needs {{"to": location, "step": t}}, got keys {sorted(body)}')
            report = self.request_move(robot, body["to"], body["step"], query)
        except _Refusal as exc:
            with query:
                query.reply_err(str(exc))
            return
        except Exception as exc:  # answer anyway: a query left open keeps the robot waiting
            log.exception("world failed on a move request")
            with query:
                query.reply_err(f"world error: {exc}")
            return
        if report is not None:
            with query:
                query.reply(query.key_expr, report.model_dump_json())

    def _on_swap(self, query: zenoh.Query) -> None:
        try:
            robot = self._robot_of(query)
            step, peers, swap = parse_post(self._body(query))
        except (_Refusal, ValueError) as exc:
            with query:
                query.reply_err(str(exc))
            return
        if peers is None or swap is None:
            self.rounds.leave(robot, step)
            with query:
                query.reply(query.key_expr, b"[]")
            return

        def answer(heard: list[dict[str, Any]]) -> None:
            with query:
                query.reply(query.key_expr, json.dumps(heard))

        self.rounds.post(robot, step, peers, swap, answer)
        self.rounds.watch(self._timers)

    def _on_sense(self, query: zenoh.Query) -> None:
        with query:
            try:
                query.reply(query.key_expr, json.dumps(self.sense(self._robot_of(query))))
            except _Refusal as exc:
                query.reply_err(str(exc))
            except Exception as exc:
                log.exception("world failed on a sense request")
                query.reply_err(f"world error: {exc}")

    def _on_position(self, query: zenoh.Query) -> None:
        with query:
            try:
                chunk = self.keys.last_chunk(str(query.key_expr))
                robots = self.robots() if chunk == "*" else [self._robot_of(query)]
                for robot in robots:
                    report = self.position(robot)
                    if report is None:
                        raise _Refusal(f"robot {robot!r} has not joined the world")
                    query.reply(self.keys.world("position", robot), report.model_dump_json())
            except _Refusal as exc:
                query.reply_err(str(exc))

    def _on_info(self, query: zenoh.Query) -> None:
        with query:
            query.reply(self.keys.world("info"), json.dumps(self.info()))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        robot = self.keys.last_chunk(str(sample.key_expr))
        if sample.kind == zenoh.SampleKind.PUT:
            self.rounds.up(robot)
            try:
                self.place(robot)
            except ValueError as exc:
                log.warning("world ignored liveliness token %s: %s", sample.key_expr, exc)
        else:  # its process is down: the explorers' rounds go on without it
            self.rounds.down(robot)

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop serving: refuse the moves under way, undeclare, close the radio; idempotent. The session stays open."""
        with self.lock:
            if self._closed:
                return
            self._closed = True
            pending = [m for m in self._moving.values() if m.query is not None]
            self._moving.clear()
        self._timers.close()
        for move in pending:
            try:
                with move.query as query:  # type: ignore[union-attr]
                    query.reply_err("the world is shutting down")
            except zenoh.ZError:
                pass
        for entity in self._declared:
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        self._declared.clear()
        radio = getattr(self, "radio", None)
        if radio is not None:
            radio.close()

    def __enter__(self) -> WorldService:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
