"""One robot's mission: the operations of ``bpmn/robot.bpmn`` and the loop that drives them.

:class:`RobotRuntime` is the context every handler receives: who the robot
is, its transport and motion, what it holds, and where it is in the current
cycle plan.  :data:`OPERATIONS` binds the diagram's service tasks to handlers:

=====================  ===================================================================
``is_leader``          the base station plans (OK); every other robot waits (EBE)
``plan_cycle``         COPS: merge the map, plan the next cycle (or bring everyone home)
``wait_for_plan``      Pending until the cycle's plan (``m``) arrives; join at that step
``should_explore``     OK at the step after a robot reached its frontier, else EBE
``communicate``        Pending until the step's messages are sent, acknowledged, received
``transition``         Pending while the robot drives this step's mobility edge
``plan_finished``      OK after the cycle's last step, else EBE (next step)
``explore``            Pending: Algorithm 1 beyond the frontier, until the timer or budget
``return_to_frontier`` Pending: drive back to the frontier over known locations
``store_information``  Pending for the whole mission (the background information store)
=====================  ===================================================================

:class:`RobotHost` runs the engine: it pumps the workflow, completes pending
tasks when their condition holds, feeds received messages to the courier, and
writes a JSON-lines event log.

Steps on the wire are mission-wide: cycle c covers global steps
``start_c .. start_c + L_c`` and the next cycle starts one step later, so a
message names its cycle by its step.  A message for a later cycle than the one
a robot is in is not acknowledged (its sender re-sends); one for an earlier
cycle is acknowledged again by that cycle's courier.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Literal, TextIO


from cavex.errors import CavexError, CheckpointError, ExecutiveError, TransportError
from executive.base_station import BaseStation
from executive.engine import MISSION_OPERATIONS, RobotEngine
from executive.exploration import Exploration, Explorer, Sighting, location_order
from executive.messages import InfoMessage, Message, MessageFactory, PlanMessage, PositionMessage
from executive.motion import Motion
from executive.protocol import Courier, leaders
from executive.registry import BpmnError, Pending, Registry
from executive.checkpoint import CheckpointFile
from executive.store import InformationStore, MapFragment, union_fragments
from executive.transport import Transport
from planner.cycle import CyclePlan
from planner.schedule import CycleSchedule
from planner.network import first_move
from planner.plan import Communication
from planner.problem import MASTER

__all__ = ["RobotConfig", "RobotRuntime", "RobotHost", "OPERATIONS"]

log = logging.getLogger("cavex.robot")


@dataclass
class RobotConfig:
    """Settings of one robot's executive (the same for every robot of a mission)."""

    robot: str
    base_robot: str = "base"
    mission: str = "mission"
    step_seconds: float = 0.05
    """Least duration of a plan step (the Action Timer)."""
    resend_interval: float = 0.2
    exploration_steps: int = 6
    solver: str = "highs"
    time_limit: float = 10.0
    max_cycles: int = 50
    clusters: Literal["auto", "off"] | int = "auto"
    poll_seconds: float = 0.005
    team: tuple[str, ...] = ()
    """Every robot of the mission, this one included (whom to watch for signs of life)."""
    lost_after: float = 15.0
    """Seconds without a sign of life (liveliness, any message) after which a teammate counts as lost."""
    heartbeat_interval: float = 1.0
    """Seconds between position reports broadcast over the radio (heartbeats)."""
    quiet_heartbeat_interval: float = 3.0
    """Seconds between heartbeats while the robot waits for a plan (:meth:`RobotRuntime.quiet`): nothing it
    reports changes then, and a team of 20 waiting at the base hears a third of the reports (at most
    ``lost_after / 3``, so a teammate still hears it several times before giving it up)."""
    regroup_timeout: float = 120.0
    """Seconds the base station waits for the survivors to come home after a loss."""


def _sighting(seen: MapFragment, location: str) -> Sighting:
    """What the robot's sensors report, in the form Algorithm 1 reads."""
    locs = {loc.id: loc for loc in seen.locations}
    near = sorted({e.v if e.u == location else e.u for e in seen.mobility_edges} - {location}, key=location_order)
    return Sighting(
        location=locs[location],
        neighbours=tuple(locs[n] for n in near if n in locs),
        mobility_edges=tuple(seen.mobility_edges),
        communication_edges=tuple(seen.communication_edges),
    )


@dataclass
class _Exploring:
    """An exploration running on its worker thread, with the log that lets a restart replay it.

    ``sightings`` (``{"at", "seen"}``) and ``moves`` (``[to, step, done]``) are
    what the walk sensed and drove so far; Algorithm 1 is deterministic, so a
    new walker fed the same sightings takes the same moves.
    """

    frontier: str
    index: int
    budget: int
    start_step: int
    thread: threading.Thread | None = None
    sightings: list[dict[str, Any]] = field(default_factory=list)
    moves: list[list[Any]] = field(default_factory=list)
    result: Exploration | None = None
    error: BaseException | None = None
    done: bool = False

    def log(self) -> dict[str, Any]:
        return {"frontier": self.frontier, "index": self.index, "budget": self.budget, "start_step": self.start_step,
                "sightings": list(self.sightings), "moves": [list(m) for m in self.moves]}


@dataclass
class _Move:
    to: str
    origin: str
    step: int
    thread: threading.Thread | None = None
    error: BaseException | None = None
    done: bool = False


class RobotRuntime:
    """The context of one robot's handlers: identity, transport, motion, knowledge, plan position."""

    def __init__(
        self,
        config: RobotConfig,
        transport: Transport,
        motion: Motion,
        clock: Callable[[], float] = time.monotonic,
        log_file: TextIO | None = None,
    ) -> None:
        self.config = config
        self.robot = config.robot
        self.is_base = config.robot == config.base_robot
        self.transport = transport
        self.motion = motion
        self.clock = clock
        self.log_file = log_file
        self.lock = threading.RLock()
        self.cycle = 0
        self.next_start = 0  # global step at which the next cycle starts
        self.schedule: CycleSchedule | None = None
        self.k = 0
        self.store: InformationStore | None = None
        self.courier: Courier | None = None
        self.old_couriers: list[tuple[int, int, Courier]] = []  # (start, end, courier)
        self.seq = 0
        self.factory: MessageFactory | None = None
        self.last_message_at = time.monotonic()
        self.received_plan_at: int | None = None
        self.mission_over = False
        self.explorer: _Exploring | None = None
        self.explore_step = 0
        self.move_job: _Move | None = None
        self.trace: list[dict[str, Any]] = []
        self.sent: list[dict[str, Any]] = []
        self.collected: list[MapFragment] = []
        """Every fragment this robot explored: its label carries all of them, every cycle."""
        self.station: BaseStation | None = None
        """The base station's knowledge and decisions (the base station only)."""
        self.checkpoint: CheckpointFile | None = None
        self.engine_text: str | None = None
        """The workflow as last serialized by the host (the engine part of every checkpoint)."""
        self.restarts = 0
        self.moves = 0
        """Moves this robot made; counted when a move request completes (also one a crash interrupted)."""
        self.resent_before = 0
        """Re-sends of couriers no longer kept (and of earlier lives of this process)."""
        self.wake = threading.Event()
        """Set when the host loop has something to look at (a message, a finished move or walk)."""
        self.lost: set[str] = set()
        """Teammates gone for good (no sign of life for ``lost_after`` seconds)."""
        self.regroup = False
        """A teammate was lost this cycle: everybody drives home, the base replans without it."""
        self.regroup_since: float | None = None
        self.reports: dict[str, tuple[str, int | None, bool, float]] = {}
        """Teammates' last position reports: location, step, idle (waiting for a plan), when received."""
        self.last_seen: dict[str, float] = {}
        self.last_network: Any = None
        """The map of the last plan this robot held (to find its way home on known locations)."""
        self.home_location: str | None = None
        self.home_walk: threading.Thread | None = None
        self.walk_step = 0
        self._next_watch = 0.0
        self._next_heartbeat = 0.0
        self._born = time.monotonic()

    # ----------------------------------------------------------------- logging
    def event(self, kind: str, **fields: Any) -> None:
        if self.log_file is None:
            return
        record = {"time": round(time.time(), 4), "robot": self.robot, "kind": kind, **fields}
        self.log_file.write(json.dumps(record, default=str) + "\n")
        self.log_file.flush()

    # ----------------------------------------------------------------- cycles
    def resends(self) -> int:
        """Messages this robot sent again (no acknowledgement in time), over the whole mission."""
        with self.lock:
            couriers = {id(c): c for c in [*(c for _s, _e, c in self.old_couriers), self.courier] if c is not None}
            return self.resent_before + sum(c.stats().resends for c in couriers.values())

    def new_cycle(self, cycle: int, start: int) -> None:
        """Fresh store and courier for ``cycle``, which starts at global step ``start``."""
        if self.courier is not None and self.schedule is not None:
            self.seq = self.courier.factory.next_seq
            self.old_couriers.append((self.schedule.start, self.schedule.end, self.courier))
            for _s, _e, dropped in self.old_couriers[:-2]:
                self.resent_before += dropped.stats().resends
            self.old_couriers = self.old_couriers[-2:]
        self.cycle = cycle
        self.regroup = False
        self.regroup_since = None
        self.store = InformationStore(self.robot)
        self.store.add(self.robot, self.own_fragment().model_dump(mode="json"), source=self.robot)
        self.courier = Courier(
            self.robot,
            self.store,
            self.transport,
            mission=self.config.mission,
            require_master=True,
            clock=self.clock,
            resend_interval=self.config.resend_interval,
            first_seq=self.seq,
            persist=self.save,
        )
        # one numbering for the whole mission: couriers of earlier cycles still re-send and re-ack
        if self.factory is None:
            self.factory = self.courier.factory
        self.courier.factory = self.factory
        self.schedule = None
        self.next_start = start

    def adopt(self, payload: dict[str, Any]) -> None:
        """Take the plan ``m`` of the current cycle (a robot's own copy, or one received)."""
        cyc = CyclePlan.model_validate(payload["plan"])
        if self.regroup and self.lost <= set(payload.get("lost", [])):
            self.regroup = False  # planned after the losses we know of: follow it
            self.regroup_since = None
        self.last_network = cyc.pre.problem.network
        self.home_location = next(r.start for r in cyc.pre.problem.robots if r.id == cyc.base_robot)
        self.cycle = cyc.cycle  # a robot the last plans could not reach joins at this cycle
        self.schedule = CycleSchedule(cyc, int(payload["start"]), bool(payload.get("final")))
        self.mission_over = self.schedule.final

    def on_message(self, msg: Message) -> None:
        """Route a received message to the courier of the cycle its step belongs to.

        Every message but a teammate's position report wakes the host loop; a
        report wakes it only while the team regroups (the base station waits
        for the survivors' reports then); else the next turn reads it.
        """
        if not isinstance(msg, PositionMessage) or self.regroup:
            self.wake.set()
        with self.lock:
            now = time.monotonic()
            self.last_seen[msg.sender] = now
            if isinstance(msg, PositionMessage):
                self.reports[msg.sender] = (msg.location, msg.step, msg.idle, now)
                return
            if isinstance(msg, (PlanMessage, InfoMessage)):
                self.last_message_at = now  # something a teammate needs acknowledged
            step = msg.step if msg.step is not None else self.next_start
            for start, end, courier in self.old_couriers:
                if start <= step <= end:
                    courier.on_message(msg)
                    return
            sch = self.schedule
            if sch is not None and self.courier is not None and sch.start <= step <= sch.end:
                self.courier.on_message(msg)  # this cycle, also once its last step is behind us
                return
            if self.courier is None or step < self.next_start:
                self._ack_finished(msg)
                return
            if self.schedule is not None and step > self.schedule.end:
                return  # a later cycle: not acknowledged, its sender re-sends
            self.courier.on_message(msg)
            if self.schedule is None and self.store is not None and self.store.holds(MASTER):
                self.adopt(self.store.get(MASTER))
                self.received_plan_at = self.schedule.cycle_step(step) if self.schedule else 0

    def _ack_finished(self, msg: Message) -> None:
        """Acknowledge a re-send of a cycle this robot has finished (and whose courier it no longer has).

        Having finished that cycle, it got everything it expected then; the
        sender, whose acknowledgement was lost, only needs one to go on.
        """
        if self.factory is None or msg.receiver != self.robot or not isinstance(msg, (PlanMessage, InfoMessage)):
            return
        try:
            self.transport.send(self.factory.ack(msg))
        except TransportError as exc:
            log.warning("%s could not acknowledge %s #%d of a finished cycle: %s", self.robot, msg.kind, msg.seq, exc)

    # ----------------------------------------------------------------- moves
    def start_move(self, to: str, origin: str) -> None:
        """Drive from ``origin`` to ``to`` on a worker thread; the host loop sees when it is done."""
        if self.explorer is not None:
            step = self.explore_step  # exploration moves take one step each, from the step after the frontier
            self.explore_step += 1
        else:
            step = self.global_step()
        self.event("move_started", to=to, step=self.global_step())
        self.drive(_Move(to=to, origin=origin, step=step), lambda: self.motion.move(to, step))

    def drive(self, job: _Move, move: Callable[[], None]) -> None:
        """Run ``move`` (one move) on a worker thread; it counts once made, and the host loop sees it done."""

        def run() -> None:
            try:
                move()
                with self.lock:
                    self.moves += 1
                    job.done = True
            except BaseException as exc:  # reported by the host loop
                job.error = exc
                job.done = True
            self.wake.set()

        job.thread = threading.Thread(target=run, name=f"{self.robot}-move", daemon=True)
        self.move_job = job
        job.thread.start()

    def move_finished(self) -> bool:
        job = self.move_job
        if job is None:
            return True
        if not job.done:
            return False
        self.move_job = None
        if job.error is not None:
            raise ExecutiveError(f"robot {self.robot!r} could not move to {job.to!r}: {job.error}")
        self.event("move_finished", at=job.to, step=self.global_step())
        return True

    def resume_move(self, to: str, origin: str, step: int) -> None:
        """After a restart: finish a move the checkpoint says had begun (the caller counts it).

        The world may have completed it while this process was down, or be still
        driving it (``motion.move`` waits for the arrival then).
        """
        here = self.motion.position()
        if here not in (to, origin):
            settle = getattr(self.motion, "settle", None)
            if settle is not None:
                settle()
                here = self.motion.position()
        if here not in (to, origin):
            raise ExecutiveError(f"robot {self.robot!r} was driving {origin!r} -> {to!r} at step {step}, but is at {here!r}")
        self.motion.move(to, step)

    def global_step(self) -> int:
        return self.schedule.global_step(self.k) if self.schedule else self.next_start

    def begin_exchange(self) -> None:
        """Start the Communication Action of step k: the schedule's messages, in its positions and leaders."""
        sch = self.schedule
        assert sch is not None and self.courier is not None
        m = sch.messages(self.k)
        self.courier.begin(self.k, m.communications, positions=m.positions, leaders=leaders(m.positions, m.named),
                           step=sch.global_step(self.k), abandon=True)

    def record_position(self) -> None:
        if self.schedule is not None:
            self.trace.append({"cycle": self.cycle, "k": self.k, "at": self.motion.position()})

    # ----------------------------------------------------------------- lost robots
    def watch(self) -> None:
        """Signs of life: liveliness tokens and messages; report where we are; notice teammates gone."""
        now = time.monotonic()
        if now < self._next_watch:
            return
        self._next_watch = now + 0.25
        peers = getattr(self.transport, "peers", None)
        alive = peers() if callable(peers) else set()
        for r in alive:
            self.last_seen[r] = now
        if now >= self._next_heartbeat and self.factory is not None:
            cfg = self.config
            quiet = min(cfg.quiet_heartbeat_interval, cfg.lost_after / 3)
            self._next_heartbeat = now + (max(cfg.heartbeat_interval, quiet) if self.quiet() else cfg.heartbeat_interval)
            try:
                idle = self.schedule is None and not (self.home_walk is not None and self.home_walk.is_alive())
                here = getattr(self.motion, "last_known", None) or self.motion.position()
                self.transport.send(self.factory.position(here, self.global_step(), idle=idle))
            except CavexError as exc:  # no radio for a moment; the next report will do
                log.debug("%s: position report not sent: %s", self.robot, exc)
        gone = {
            r
            for r in self.config.team
            if r != self.robot and r not in self.lost and now - self.last_seen.get(r, self._born) > self.config.lost_after
        }
        if gone:
            self.lose(gone)

    def quiet(self) -> bool:
        """Whether nothing is under way that needs the host loop before the next heartbeat.

        True while the robot waits for a plan with every message acknowledged:
        no plan being carried out, no regroup, no walk home. Then the loop
        naps until the next heartbeat (a message that matters wakes it at once).
        """
        with self.lock:
            return (
                self.schedule is None
                and not self.regroup
                and (self.courier is None or self.courier.done)
                and not (self.home_walk is not None and self.home_walk.is_alive())
            )

    def until_heartbeat(self) -> float:
        """Seconds until the next position report is due (0 if due now; infinite before the first cycle)."""
        if self.factory is None:  # nothing to number a report with yet: none is sent
            return float("inf")
        return max(0.0, max(self._next_heartbeat, self._next_watch) - time.monotonic())  # it goes out in watch()

    def lose(self, robots: set[str]) -> None:
        """Teammates gone for good: give up the cycle, drive home on known locations, keep the data."""
        with self.lock:
            self.lost |= robots
            for r in sorted(robots):
                self.event("lost", teammate=r, cycle=self.cycle, after=self.config.lost_after)
                log.warning("%s: robot %s is lost (no sign of life for %g s)", self.robot, r, self.config.lost_after)
            if self.station is not None:
                self.station.lose(robots, self.cycle, f"no sign of life for {self.config.lost_after:g} s")
            if not self.regroup:
                self.regroup = True
                self.regroup_since = time.monotonic()
                self.event("regroup", cycle=self.cycle, k=self.k)
            if self.schedule is None and not self.is_base:
                self.walk_home()

    def home(self) -> str:
        """The base location, where every robot started (the base station's, from the last plan held)."""
        if self.station is not None:
            return self.station.home
        return self.home_location if self.home_location is not None else self.motion.position()

    def next_hop_home(self) -> str | None:
        """The next location on a shortest known way home, or None at home (or with no known way)."""
        here = self.motion.position()
        home = self.home()
        if here == home:
            return None
        arcs = [arc for net in [self.last_network, *self.collected] if net is not None
                for e in net.mobility_edges for arc in e.arcs()]
        return first_move(arcs, here, home)

    def walk_home(self) -> None:
        """Drive home while waiting for a plan (the safe behaviour of a robot that lost its team mate)."""
        if self.home_walk is not None and self.home_walk.is_alive():
            return
        self.walk_step = max(self.walk_step, self.next_start)

        def walk() -> None:
            try:
                while not self.mission_over and self.schedule is None:
                    hop = self.next_hop_home()
                    if hop is None:
                        return
                    self.motion.move(hop, self.walk_step)
                    with self.lock:
                        self.moves += 1
                        self.walk_step += 1
                        self.next_start = max(self.next_start, self.walk_step)
                    self.event("walked_home", at=hop)
            except CavexError as exc:  # it stays where it is; the base station replans around it
                log.error("%s could not drive home: %s", self.robot, exc)

        self.home_walk = threading.Thread(target=walk, name=f"{self.robot}-home", daemon=True)
        self.home_walk.start()

    def regroup_end(self) -> int:
        """The last global step of a regrouped cycle: ours, or the latest a survivor reported."""
        assert self.schedule is not None
        steps = [self.global_step(), self.schedule.end] + [r[1] for r in self.reports.values() if r[1] is not None]
        return max(steps)

    def regrouped(self) -> bool:
        """Base station: whether every survivor reported from home (or the wait timed out)."""
        assert self.station is not None and self.regroup_since is not None
        home, since = self.station.home, self.regroup_since
        missing = []
        for r in self.station.team:
            at, _step, idle, when = self.reports.get(r, ("", None, False, 0.0))
            if not (at == home and idle and when >= since):  # home, done with the cycle, and said so since the loss
                missing.append(r)
        if not missing:
            return True
        if time.monotonic() - since > self.config.regroup_timeout:
            self.event("regroup_timeout", missing=missing)
            self.station.lose(set(missing), self.cycle, f"did not come home within {self.config.regroup_timeout:g} s after a loss")
            return True
        return False

    def explore_beyond(self, job: _Exploring) -> None:
        """Algorithm 1 beyond the frontier (on the exploration thread); replays ``job``'s log first."""
        sch = self.schedule
        assert sch is not None
        problem = sch.cycle.pre.problem
        frontiers = [f.location for f in problem.frontiers]
        sightings, moves = list(job.sightings), list(job.moves)
        try:
            walker = Explorer(self.robot, job.frontier, job.index, job.budget, problem.network, frontiers)
            self.explore_step = job.start_step
            while True:
                if walker.needs_sighting:
                    if sightings:
                        seen = sightings.pop(0)
                        walker.see(_sighting(MapFragment.model_validate(seen["seen"]), seen["at"]))
                    else:
                        fragment = self.motion.sense()
                        with self.lock:
                            job.sightings.append({"at": walker.position, "seen": fragment.model_dump(mode="json")})
                        self.save()
                        walker.see(_sighting(fragment, walker.position))
                if walker.done:
                    break
                here = walker.position
                nxt = walker.step()
                if nxt != here:
                    if moves:
                        to, step, done = moves.pop(0)
                        if to != nxt or step != self.explore_step:
                            raise ExecutiveError(f"robot {self.robot!r}: the replayed walk goes to {nxt!r} at step "
                                                 f"{self.explore_step}, the log says {to!r} at step {step}")
                        if not done:
                            self.resume_move(nxt, here, step)
                            self._moved(job, len(job.moves) - len(moves) - 1)
                    else:
                        with self.lock:
                            job.moves.append([nxt, self.explore_step, False])
                        self.save()
                        self.motion.move(nxt, self.explore_step)
                        self._moved(job, len(job.moves) - 1)
                    self.event("explored", at=nxt)
                self.explore_step += 1
            job.result = walker.result()
        except BaseException as exc:  # reported by the host loop
            job.error = exc
        job.done = True
        self.wake.set()

    def _moved(self, job: _Exploring, i: int) -> None:
        with self.lock:
            self.moves += 1
            job.moves[i][2] = True
        self.save()

    def start_exploring(self, job: _Exploring) -> None:
        job.thread = threading.Thread(target=self.explore_beyond, args=(job,), name=f"{self.robot}-explore", daemon=True)
        self.explorer = job
        job.thread.start()

    # ----------------------------------------------------------------- checkpoints
    RESTART_SEQ_GAP = 100_000
    """Sequence numbers skipped after a restart: messages sent after the last checkpoint keep theirs."""

    def snapshot(self) -> dict[str, Any]:
        """This robot's mission state as JSON data (the runtime part of a checkpoint)."""
        with self.lock:
            sch, job, mv = self.schedule, self.explorer, self.move_job
            return {
                "cycle": self.cycle,
                "next_start": self.next_start,
                "k": self.k,
                "seq": self.factory.next_seq if self.factory is not None else self.seq,
                "schedule": None if sch is None else {"start": sch.start, "final": sch.final},
                "received_plan_at": self.received_plan_at,
                "mission_over": self.mission_over,
                "store": self.store.snapshot().model_dump(mode="json") if self.store is not None else None,
                "ledger": self.courier.ledger.snapshot() if self.courier is not None else None,
                "collected": [f.model_dump(mode="json") for f in self.collected],
                "trace": self.trace,
                "sent": self.sent,
                "moves": self.moves,
                "explore_step": self.explore_step,
                "exploring": job.log() if job is not None else None,
                "move": None if mv is None else {"to": mv.to, "origin": mv.origin, "step": mv.step, "done": mv.done},
                "station": self.station.snapshot() if self.station is not None else None,
                "restarts": self.restarts,
                "resent": self.resends(),
                "lost": sorted(self.lost),
                "regroup": self.regroup,
                "home_location": self.home_location,
            }

    def save(self) -> None:
        """Write the checkpoint (engine as last serialized, runtime as now); nothing without a checkpoint file."""
        if self.checkpoint is None or self.engine_text is None:
            return
        with self.lock:
            body = {"engine": self.engine_text, "runtime": self.snapshot()}
            self.checkpoint.write(body)

    def restore(self, data: dict[str, Any]) -> dict[str, Any]:
        """Take the runtime part of a checkpoint; returns what was under way (``move``, ``exploring``)."""
        from executive.protocol import Ledger

        with self.lock:
            self.restarts = int(data.get("restarts", 0)) + 1
            self.cycle = int(data["cycle"])
            self.next_start = int(data["next_start"])
            self.k = int(data["k"])
            self.seq = int(data["seq"]) + self.RESTART_SEQ_GAP
            self.received_plan_at = data.get("received_plan_at")
            self.collected = [MapFragment.model_validate(f) for f in data.get("collected", [])]
            self.trace = list(data.get("trace", []))
            self.sent = list(data.get("sent", []))
            self.explore_step = int(data.get("explore_step", 0))
            self.moves = int(data.get("moves", 0))
            self.resent_before = int(data.get("resent", 0))
            self.lost = set(data.get("lost", []))
            self.regroup = bool(data.get("regroup", False))
            self.regroup_since = time.monotonic() if self.regroup else None
            self.home_location = data.get("home_location")
            if self.station is not None and data.get("station") is not None:
                self.station.restore(data["station"])
            if data.get("store") is not None:
                self.store = InformationStore.from_json(data["store"], f"checkpoint of {self.robot}")
                ledger = Ledger.from_snapshot(data["ledger"] or {})
                self.courier = Courier(
                    self.robot, self.store, self.transport, mission=self.config.mission, require_master=True,
                    clock=self.clock, resend_interval=self.config.resend_interval, first_seq=self.seq,
                    ledger=ledger, persist=self.save,
                )
                self.factory = self.courier.factory
            self.schedule = None
            if self.store is not None and self.store.holds(MASTER):
                self.adopt(self.store.get(MASTER))
                if data.get("schedule") is None:  # m was stored (and saved) just before it was adopted
                    held = next(h for h in self.store.snapshot().holdings if h.label == MASTER)
                    self.received_plan_at = self.schedule.cycle_step(held.step) if held.step is not None else 0
            self.mission_over = bool(data.get("mission_over", self.mission_over))
            return {"move": data.get("move"), "exploring": data.get("exploring")}

    def own_fragment(self) -> MapFragment:
        """What this robot offers under its own label: everything it has explored so far."""
        return union_fragments(self.robot, self.collected)

    # ----------------------------------------------------------------- base station
    def initial_knowledge(self, team: list[str]) -> None:
        """The base station's start: it knows only what it sees from where it stands."""
        cfg = self.config
        self.station = BaseStation(
            self.robot,
            [r for r in team if r != self.robot],
            self.motion.position(),
            name=cfg.mission,
            exploration_steps=cfg.exploration_steps,
            solver=cfg.solver,
            time_limit=cfg.time_limit,
            max_cycles=cfg.max_cycles,
            clusters=cfg.clusters,
        )
        self.station.sense(self.motion.sense())

    def plan(self) -> dict[str, Any]:
        """COPS: the next cycle's plan, or the homing plan once the base station stops exploring."""
        assert self.station is not None
        began = time.perf_counter()
        cyc = self.station.next_cycle()
        final = self.station.over
        mapped, frontiers = self.station.known()
        self.event("planned", cycle=self.cycle, final=final, seconds=round(time.perf_counter() - began, 3),
                   explorers=[a.robot for a in cyc.exploration], reason=self.station.reason or None,
                   known=len(mapped.ids), frontiers=len(frontiers))
        return {"plan": cyc.model_dump(mode="json", by_alias=True), "start": self.next_start, "final": final,
                "lost": sorted(self.station.lost)}

    def absorb(self) -> None:
        """End of a cycle at the base station: merge the fragments received, note where robots are.

        After a regroup the survivors are home and the cycle lasted as long as
        it took them to get there.
        """
        assert self.store is not None and self.schedule is not None and self.station is not None
        received = {}
        for label in sorted(self.store.labels()):
            frag = self.store.fragment(label) if label not in (MASTER, self.robot) else None
            if frag is not None and label not in self.lost:
                received[label] = frag
        options: dict[str, Any] = {}
        if self.regroup:
            options = {"positions": {r: self.station.home for r in self.station.team},
                       "length": self.regroup_end() - self.schedule.start}
        for d in self.station.absorb(self.schedule.cycle, received, **options):
            self.event("information", label=d.label, locations=len(received[d.label].locations), step=d.step)


# --------------------------------------------------------------------- operations
OPERATIONS = Registry()


@OPERATIONS.operation()
def store_information(ctx: RobotRuntime) -> Pending:
    """The background information store: runs beside the whole mission."""
    return Pending(kind="storage")


@OPERATIONS.operation()
def is_leader(ctx: RobotRuntime, cycle: int) -> dict[str, Any]:
    """The base station leads (plans); every other robot returns EBE and waits for the plan."""
    with ctx.lock:
        ctx.new_cycle(cycle + 1, ctx.next_start)
    if not ctx.is_base:
        raise BpmnError("NOT_LEADER", f"{ctx.robot} waits for the plan of cycle {cycle + 1}")
    return {"cycle": cycle + 1}


@OPERATIONS.operation("plan_cycle")
def cops(ctx: RobotRuntime, cycle: int) -> dict[str, Any]:
    """COPS: plan the cycle at the base station; the base station holds m from now on."""
    payload = ctx.plan()
    with ctx.lock:
        assert ctx.store is not None
        ctx.store.add(MASTER, payload, source=ctx.robot, step=ctx.next_start)
        ctx.adopt(payload)
        ctx.k = 0
    return {"cycle": cycle, "step": 0, "mission_over": ctx.mission_over}


@OPERATIONS.operation()
def wait_for_plan(ctx: RobotRuntime, cycle: int) -> Pending:
    """A robot without m stays idle (and keeps answering) until the plan reaches it."""
    return Pending(kind="plan", cycle=cycle)


@OPERATIONS.operation()
def should_explore(ctx: RobotRuntime, step: int) -> dict[str, Any]:
    """OK (explore) at the step after the robot reached its frontier; EBE otherwise."""
    sch = ctx.schedule
    a = sch.cycle.explorer(ctx.robot) if sch is not None and not ctx.regroup else None
    if a is None or a.steps <= 0 or ctx.k != a.start + 1 or ctx.explorer is not None:
        raise BpmnError("NOT_EXPLORING", f"{ctx.robot} follows the plan at step {ctx.k}")
    # out and back within the budget, one move per step from the step at which it stands at the frontier
    # (that step's messages are behind it), so it stands at its frontier again when post-exploration starts
    assert sch is not None
    ctx.start_exploring(_Exploring(frontier=a.frontier, index=a.index, budget=a.steps, start_step=sch.global_step(a.start)))
    # The Exploration Timer lasts the budget's nominal time; when it ends the exploration action, the
    # walk (which keeps to its budget and ends at the frontier) finishes during Transit to Return Node.
    seconds = a.steps * ctx.config.step_seconds
    return {"exploration_timer": f"PT{seconds:.3f}S", "step": ctx.k}


@OPERATIONS.operation()
def explore(ctx: RobotRuntime, step: int) -> Pending:
    """Algorithm 1 beyond the frontier, until the Exploration Timer or the budget ends it."""
    return Pending(kind="explore")


@OPERATIONS.operation()
def return_to_frontier(ctx: RobotRuntime, step: int) -> Pending:
    """Transit to Return Node: drive back to the frontier over known locations."""
    return Pending(kind="return")


@OPERATIONS.operation()
def communicate(ctx: RobotRuntime, step: int) -> Pending:
    """Communication Action: this step's messages, PreIntCom, ExtCom, PostIntCom, until all are done.

    After a loss (regroup) the cycle's remaining messages are given up.
    """
    with ctx.lock:
        if ctx.regroup:
            return Pending(kind="comm", k=ctx.k)
        ctx.record_position()
        ctx.begin_exchange()
    return Pending(kind="comm", k=ctx.k)


@OPERATIONS.operation()
def transition(ctx: RobotRuntime, step: int) -> dict[str, Any] | Pending:
    """Transition Action: drive this step's mobility edge (the Action Timer runs beside it).

    After a loss (regroup) it drives one step home instead.
    """
    sch = ctx.schedule
    assert sch is not None
    if ctx.regroup:
        hop = None if ctx.is_base else ctx.next_hop_home()
        if hop is None:
            return {}
        ctx.start_move(hop, ctx.motion.position())
        return Pending(kind="move", to=hop)
    to = sch.move(ctx.robot, ctx.k)
    if to is None:
        return {}
    ctx.start_move(to, sch.position(ctx.robot, ctx.k))
    return Pending(kind="move", to=to)


@OPERATIONS.operation()
def plan_finished(ctx: RobotRuntime, step: int) -> dict[str, Any]:
    """OK after the cycle's last step; EBE (go on with the next step) before it.

    After a loss (regroup) a robot is finished once it is home, the base
    station once every survivor reported from home.
    """
    sch = ctx.schedule
    assert sch is not None
    if ctx.regroup:
        done = ctx.regrouped() if ctx.is_base else ctx.next_hop_home() is None
        if done:
            if ctx.is_base:
                ctx.absorb()
            with ctx.lock:
                ctx.next_start = ctx.regroup_end() + 1 if ctx.is_base else max(sch.end, ctx.global_step()) + 1
            return {"step": ctx.k, "mission_over": False}
        ctx.k += 1
        raise BpmnError("PLAN_NOT_FINISHED", f"step {ctx.k}: driving home after a loss", step=ctx.k)
    if ctx.k >= sch.last:
        if ctx.is_base:
            ctx.absorb()
        with ctx.lock:
            ctx.next_start = sch.end + 1
        return {"step": ctx.k, "mission_over": ctx.mission_over}
    ctx.k += 1
    raise BpmnError("PLAN_NOT_FINISHED", f"step {ctx.k} of {sch.last}", step=ctx.k)


# --------------------------------------------------------------------- host
class RobotHost:
    """Drives one robot's engine on the real diagram: pump, complete pending tasks, handle messages."""

    LINGER_MAX = 30.0
    """Longest time a robot keeps acknowledging after its mission ended (a teammate needs a few re-sends at most)."""

    def __init__(
        self,
        runtime: RobotRuntime,
        diagram: str | Path | None = None,
        registry: Registry | None = None,
        checkpoint: CheckpointFile | None = None,
    ) -> None:
        """With ``checkpoint``, resume from it when it holds one (a restart), and keep it up to date."""
        self.runtime = runtime

        def on_event(e: dict[str, Any]) -> None:
            runtime.event("task", **{("task_event" if k == "kind" else k): v for k, v in e.items()})

        saved = checkpoint.load() if checkpoint is not None else None
        self._underway: dict[str, Any] | None = None
        if saved is not None:
            try:
                self.engine = RobotEngine.restore(
                    saved.body["engine"], registry or OPERATIONS, runtime, required=MISSION_OPERATIONS, on_event=on_event
                )
                self._underway = runtime.restore(saved.body["runtime"])
            except (CavexError, KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
                # its checksum held, so this is a checkpoint another version wrote, or a bug: say so, do not guess
                raise CheckpointError(str(saved.path), f"cannot resume from it: {type(exc).__name__}: {exc}") from None
            runtime.engine_text = saved.body["engine"]
            runtime.event("restored", file=str(saved.path), sequence=saved.sequence, restarts=runtime.restarts,
                          rejected=list(saved.rejected), cycle=runtime.cycle, k=runtime.k)
            for why in saved.rejected:
                log.error("%s: checkpoint %s; resumed from %s", runtime.robot, why, saved.path)
        else:
            self.engine = RobotEngine(
                registry or OPERATIONS, runtime, diagram=diagram, required=MISSION_OPERATIONS, on_event=on_event
            )
        runtime.checkpoint = checkpoint
        self.stop = threading.Event()
        runtime.transport.on_receive(runtime.on_message)

    def _resume(self) -> None:
        """After a restart: take up again what the checkpoint says was under way."""
        rt = self.runtime
        underway, self._underway = self._underway, None
        assert underway is not None
        kinds = {t.info.get("kind") for t in self.engine.pending()}
        if "comm" in kinds and rt.schedule is not None and rt.courier is not None:
            rt.begin_exchange()
        mv = underway.get("move")
        if mv is not None:
            job = _Move(to=mv["to"], origin=mv["origin"], step=int(mv["step"]), done=bool(mv["done"]))
            if job.done:
                rt.move_job = job
            else:
                rt.drive(job, lambda: rt.resume_move(job.to, job.origin, job.step))
        ex = underway.get("exploring")
        if ex is not None and kinds & {"explore", "return"}:
            rt.start_exploring(_Exploring(
                frontier=ex["frontier"], index=int(ex["index"]), budget=int(ex["budget"]), start_step=int(ex["start_step"]),
                sightings=list(ex["sightings"]), moves=[list(m) for m in ex["moves"]],
            ))

    def start(self) -> None:
        cfg = self.runtime.config
        self.engine.start({"action_timer": f"PT{cfg.step_seconds:.3f}S", "exploration_timer": "PT0S"})

    def run(self, timeout: float | None = None) -> bool:
        """Run until the mission ends (True) or ``timeout`` seconds pass (False)."""
        if not self.engine.started:
            self.start()
        deadline = None if timeout is None else time.monotonic() + timeout
        wake = self.runtime.wake
        while not self.engine.is_completed():
            if self.stop.is_set() or (deadline is not None and time.monotonic() > deadline):
                return False
            if self.step():
                time.sleep(self.runtime.config.poll_seconds)
            else:  # nothing to do: sleep until a message, a finished move or walk, or the next timer
                wake.wait(self._idle_wait())
            wake.clear()
        self.linger(deadline)
        return True

    IDLE_WAIT = 0.1
    """Longest nap of an idle loop while something is under way: re-sends (every ``resend_interval``) still run."""

    QUIET_WAIT = 1.0
    """Longest nap of a :meth:`RobotRuntime.quiet` robot (waiting for a plan): it checks on its teammates."""

    def _idle_wait(self) -> float:
        rt = self.runtime
        cap = min(self.QUIET_WAIT, max(rt.config.poll_seconds, rt.until_heartbeat())) if rt.quiet() else self.IDLE_WAIT
        due = self.engine.next_due()
        if due is None:
            return cap
        left = (due - datetime.now(timezone.utc)).total_seconds()
        return min(cap, max(rt.config.poll_seconds, left))

    def linger(self, deadline: float | None = None) -> None:
        """After the mission, keep acknowledging until the radio has been quiet for a while.

        A teammate whose last message we got but whose acknowledgement was lost
        re-sends it; leaving at once would leave it waiting for ever.
        """
        rt = self.runtime
        quiet = max(2.0, 8 * rt.config.resend_interval)
        began = time.monotonic()
        while time.monotonic() - rt.last_message_at < quiet and not self.stop.is_set():
            if deadline is not None and time.monotonic() > deadline:
                return
            if time.monotonic() - began > self.LINGER_MAX:  # somebody keeps replaying old messages at us
                rt.event("linger_cut", seconds=self.LINGER_MAX)
                return
            with rt.lock:
                if rt.courier is not None:
                    rt.courier.poll()
            time.sleep(0.05)

    def step(self) -> bool:
        """One turn of the loop: pump the engine, complete what is done, save the checkpoint if anything changed.

        Returns whether anything changed (else the loop may nap).

        It holds the runtime's lock throughout, so a message is applied (and
        checkpointed) between two turns, never in the middle of one.
        """
        rt = self.runtime
        with rt.lock:
            if self._underway is not None:
                self._resume()
            rt.watch()
            changed = bool(self.engine.pump())
            if rt.courier is not None:
                rt.courier.poll()
            for task in self.engine.pending():
                kind = task.info.get("kind")
                if kind == "plan":
                    if rt.schedule is not None:
                        rt.k = rt.received_plan_at or 0
                        rt.event("plan_received", cycle=rt.cycle, k=rt.k)
                        changed |= self.engine.complete(task.task_id, {"cycle": rt.cycle, "step": rt.k, "mission_over": rt.mission_over})
                elif kind == "comm":
                    if rt.regroup:
                        changed |= self.engine.complete(task.task_id, {"step": rt.k})
                    elif rt.courier is not None and rt.courier.done:
                        if rt.courier.current is not None:
                            for o in rt.courier.current.outgoing:
                                rt.sent.append({"cycle": rt.cycle, "k": rt.k, "to": o[0], "info": o[1]})
                        changed |= self.engine.complete(task.task_id, {"step": rt.k})
                elif kind == "move":
                    if rt.move_finished():
                        changed |= self.engine.complete(task.task_id, {"step": rt.k})
                elif kind == "explore":
                    changed |= self._explore(task.task_id)
                elif kind == "return":
                    changed |= self._return(task.task_id)
            if changed and rt.checkpoint is not None:
                rt.engine_text = self.engine.serialize()
                rt.save()
            return changed

    def _explore(self, task_id: str) -> bool:
        """Exploration Action: done when Algorithm 1's walk (out and back) has ended."""
        job = self.runtime.explorer
        if job is not None and job.done:
            if job.error is not None:
                raise ExecutiveError(f"robot {self.runtime.robot!r} failed exploring: {job.error}")
            return self.engine.complete(task_id, {"step": self.runtime.k})
        return False

    def _return(self, task_id: str) -> bool:
        """Transit to Return Node: wait for the walk to end, drive to the frontier if it is not there, store the data."""
        rt = self.runtime
        job = rt.explorer
        if job is None or not job.done or not rt.move_finished():
            return False
        if job.error is not None:
            raise ExecutiveError(f"robot {rt.robot!r} failed exploring: {job.error}")
        assert rt.schedule is not None and job.result is not None
        here = rt.motion.position()
        if here != job.frontier:  # only if the walk was cut short
            edges = [*job.result.fragment.mobility_edges, *rt.schedule.cycle.pre.problem.network.mobility_edges]
            hop = first_move([arc for e in edges for arc in e.arcs()], here, job.frontier)
            if hop is None:
                raise ExecutiveError(f"robot {rt.robot!r} at {here!r} knows no way back to its frontier {job.frontier!r}")
            rt.start_move(hop, here)
            return True
        fragment = job.result.fragment
        with rt.lock:
            assert rt.store is not None
            rt.collected.append(fragment)
            rt.store.replace(rt.robot, rt.own_fragment().model_dump(mode="json"), source=rt.robot)
            rt.k = rt.schedule.rejoin(rt.robot)
            rt.explorer = None
        rt.event("information", label=rt.robot, locations=len(fragment.locations), forks=len(job.result.forks))
        return self.engine.complete(task_id, {"step": rt.k})
