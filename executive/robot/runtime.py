"""One robot's mission state: :class:`RobotRuntime`, the context every operation receives.

It holds who the robot is, its transport and body, what it holds, where it
is in the current cycle plan (a :class:`~planner.schedule.CycleSchedule`),
its moves and exploration walks under way, and what it knows of its
teammates.  The operations that read and change it are in
:mod:`executive.robot.operations`; the loop that drives the engine is
:class:`executive.robot.host.RobotHost`.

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
from typing import TYPE_CHECKING, Any, Callable, TextIO

from cavex.errors import CavexError, TransportError
from executive.comm.messages import (
    InfoMessage,
    Message,
    MessageFactory,
    PlanMessage,
    PositionMessage,
)
from executive.comm.phases import leaders
from executive.comm.protocol import Courier
from executive.comm.store import InformationStore, MapFragment, union_fragments
from executive.comm.transport import Transport
from executive.robot.body import Body
from executive.robot.checkpoint import CheckpointFile
from executive.robot.driving import Driving
from executive.robot.jobs import ExplorationJob, MoveJob
from executive.robot.planning import BasePlanning
from executive.robot.recovery import Recovery
from executive.robot.state import RobotConfig
from executive.robot.vigil import MissionOver, Vigil, check_ins, handover, hear, keep_watch
from planner.problem import MASTER

if TYPE_CHECKING:  # a robot loads these when it first needs them: the base station's planning, a cycle plan's models
    from executive.robot.base_station import BaseStation
    from planner.schedule import CycleSchedule

__all__ = ["RobotConfig", "RobotRuntime"]

log = logging.getLogger("cavex.robot")


class RobotRuntime(Driving, Recovery, BasePlanning):
    """The context of one robot's handlers: identity, transport, body, knowledge, plan position.

    Split by concern: cycle adoption, message dispatch, heartbeats and lost teammates are here;
    moves and walks are :class:`~executive.robot.driving.Driving`, checkpoints
    :class:`~executive.robot.recovery.Recovery`, the base station's planning
    :class:`~executive.robot.planning.BasePlanning`; the state they share is declared once in
    :class:`~executive.robot.state.RobotState` and set here.
    """

    def __init__(
        self,
        config: RobotConfig,
        transport: Transport,
        body: Body,
        clock: Callable[[], float] = time.monotonic,
        log_file: TextIO | None = None,
    ) -> None:
        self.config = config
        self.robot = config.robot
        self.is_base = config.robot == config.base_robot
        self.transport = transport
        self.body = body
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
        self.mission_ended = False
        """Whether this robot ended its mission (the base station: the last plan done, nobody left to plan home)."""
        self.ended_alone: str | None = None
        """Why this robot ended its mission without the base station's word (:func:`~executive.robot.vigil.home_after_last_plan`)."""
        self.explorer: ExplorationJob | None = None
        self.explore_step = 0
        self.move_job: MoveJob | None = None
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
        self.body_failure: str | None = None
        """Why the robot's body failed (the robot stops then), or None."""
        self.moves = 0
        """Moves this robot made; counted when a move request completes (also one a crash interrupted)."""
        self.resent_before = 0
        """Re-sends of couriers no longer kept (and of earlier lives of this process)."""
        self.wake = threading.Event()
        """Set when the host loop has something to look at (a message, a finished move or walk)."""
        self.lost: set[str] = set()
        """Teammates given up for lost (:mod:`executive.robot.vigil`)."""
        self.vigil = Vigil(config.robot, config.team, grace=config.grace_steps * config.step_seconds + config.grace_seconds,
                           lost_after=config.lost_after, now=clock())
        self.handover: Any = None
        """The message by which this robot, back after it was given up, hands the base station its label."""
        self.unplanned: set[tuple[str, str]] = set()
        """``(receiver, label)`` of this step's messages that are not the plan's (hand-over, check-in): not in ``sent``."""
        self.regroup = False
        """A teammate was lost this cycle: everybody drives home, the base replans without it."""
        self.absorbed_at = float("-inf")
        """Base station: when (monotonic) it absorbed the last cycle; later reports of robots waiting move them."""
        self.absorbed_start = 0
        """Base station: the first step of the last cycle absorbed."""
        self.newest_seq: dict[str, int] = {}
        """The newest sequence number heard from each teammate (one numbering per robot for the whole mission)."""
        self.planned_at = float("-inf")
        """Base station: when (monotonic) it made the last plan (:meth:`behind`)."""
        self.longest_planning = 0.0
        """The longest planning (seconds) of the cycle plans this robot held: the pace of the mission's cycles."""
        self.gave_up: int | None = None
        """The cycle this robot gave up after a loss, until it follows a new plan (its reports say so)."""
        self.regroup_since: float | None = None
        self.reports: dict[str, tuple[str, int | None, bool, float]] = {}
        """Teammates' last position reports: location, step, idle (waiting for a plan), when received."""
        self.base_planning_at: float | None = None
        """When (on :attr:`clock`) the base station last reported that it plans (waits for a plan): a fresh report."""
        self.last_network: Any = None
        """The map of the last plan this robot held (to find its way home on known locations)."""
        self.home_location: str | None = None
        self.home_walk: threading.Thread | None = None
        self.walk_step = 0
        self.busy_until = 0
        """The step at which this robot's latest move arrives (a move of several steps keeps it busy till then)."""
        self.handing_home: float | None = None
        """When (on :attr:`clock`) this robot, home after giving a cycle up, began to hand over what it holds."""
        self.start_checked: tuple[int, int] | None = None
        """``(cycle, start)`` of the plan whose start position this robot checked (:func:`executive.robot.operations.off_plan`)."""
        self._next_watch = 0.0
        self._next_heartbeat = 0.0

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
            self.old_couriers.append((self.schedule.start, self.schedule.end_for(self.robot), self.courier))
            for _s, _e, dropped in self.old_couriers[:-2]:
                self.resent_before += dropped.stats().resends
            self.old_couriers = self.old_couriers[-2:]
        self.cycle = cycle
        self.regroup = False
        self.regroup_since = None
        self.handing_home = None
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
        from planner.cycle_plan import CyclePlan
        from planner.schedule import CycleSchedule

        cyc = CyclePlan.model_validate(payload["plan"])
        if self.regroup and self.lost <= set(payload.get("lost", [])):
            self.regroup = False  # planned after the losses we know of: follow it
            self.regroup_since = None
        self.last_network = cyc.pre.problem.network
        self.longest_planning = max(self.longest_planning, cyc.planning_seconds)
        self.home_location = next(r.start for r in cyc.pre.problem.robots if r.id == cyc.base_robot)
        self.cycle = cyc.cycle  # a robot the last plans could not reach joins at this cycle
        self.schedule = CycleSchedule(cyc, int(payload["start"]), bool(payload.get("final")))
        self.mission_over = self.schedule.final
        if not self.regroup:
            self.lost -= set(self.schedule.robots)  # the base station counts on them again
            self.gave_up = None
        owes = self.robot in payload.get("deliver", [])
        self.handover = handover(self.schedule, self.robot, cyc.base_robot) if owes else None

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
            # news only from a message newer than any of its sender's before: a copy, a late or a replayed one
            # (a rogue replaying a dead robot's reports) is no sign of life and no word of where it waits
            fresh = msg.seq > self.newest_seq.get(msg.sender, -1)
            if fresh:
                self.newest_seq[msg.sender] = msg.seq
                if isinstance(msg, PositionMessage):
                    self.reports[msg.sender] = (msg.location, msg.step, msg.idle, now)
                    if msg.sender == self.config.base_robot and msg.idle:
                        self.base_planning_at = self.clock()
                for loss in hear(self, msg):
                    self.lose(set(loss.robots), loss.reason)
            if isinstance(msg, PositionMessage):
                return
            if isinstance(msg, (PlanMessage, InfoMessage)):
                self.last_message_at = now  # something a teammate needs acknowledged
            step = msg.step if msg.step is not None else self.next_start
            for start, end, courier in self.old_couriers:
                if start <= step <= end:
                    courier.on_message(msg)
                    return
            sch = self.schedule
            end = sch.end_for(self.robot) if sch is not None else 0
            if sch is not None and self.courier is not None and (sch.start <= step <= end or (self.regroup and step > end)):
                self.courier.on_message(msg)  # this cycle, also once its last step is behind us (and after, given up:
                return                        # a teammate hands over from home what it holds, at its own step)
            if self.courier is None or (step < self.next_start and not self._awaited_plan(msg)):
                self._ack_finished(msg)
                return
            if self.schedule is not None and step > self.schedule.end_for(self.robot):
                return  # a later cycle: not acknowledged, its sender re-sends
            self.courier.on_message(msg)
            if self.schedule is None and self.store is not None and self.store.holds(MASTER):
                self.adopt(self.store.get(MASTER))
                self.received_plan_at = self.schedule.cycle_step(step) if self.schedule else 0

    def _awaited_plan(self, msg: Message) -> bool:
        """Whether ``msg`` is the plan of the cycle this robot waits for, whatever its step.

        A robot that drove home on its own while the base station planned has
        moved its step on; the plan, planned from where it waited, starts
        earlier. It is taken (not acknowledged as a finished cycle's re-send and
        dropped, which left the robot waiting for ever), and found not to start
        where the robot stands (:func:`executive.robot.operations.off_plan`).
        """
        if not isinstance(msg, PlanMessage) or self.schedule is not None:
            return False
        inner = msg.plan.get("plan")
        return isinstance(inner, dict) and inner.get("cycle") == self.cycle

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


    def begin_exchange(self) -> None:
        """Start the Communication Action of step k: the schedule's messages, in its positions and leaders."""
        sch = self.schedule
        assert sch is not None and self.courier is not None
        m = sch.messages(self.k)
        extra = [self.handover] if self.handover is not None and self.handover.t == self.k else []
        if self.k == sch.last:
            extra += [c for c in check_ins(sch, sch.cycle.base_robot) if self.robot in (c.sender, c.receiver)]
        self.unplanned = {(c.receiver, c.info) for c in extra if c.sender == self.robot}
        # in a homeward cycle every robot hands its label over on its own clock: the base station takes it whatever its step
        any_step = sch.homeward and self.is_base and sch.activity(self.robot, self.k) == "post"
        self.courier.begin(self.k, m.communications + extra, positions=m.positions, leaders=leaders(m.positions, m.named),
                           step=sch.global_step(self.k), abandon=True, any_step=any_step)


    # ----------------------------------------------------------------- lost robots
    def watch(self) -> None:
        """Report where we are over the radio (the heartbeat); judge teammates by the plan (:mod:`executive.robot.vigil`)."""
        now = time.monotonic()
        if now < self._next_watch:
            return
        self._next_watch = now + 0.25
        if now >= self._next_heartbeat and self.factory is not None:
            cfg = self.config
            quiet = min(cfg.quiet_heartbeat_interval, cfg.lost_after / 3)
            self._next_heartbeat = now + (max(cfg.heartbeat_interval, quiet) if self.quiet() else cfg.heartbeat_interval)
            self.report()
        for decision in keep_watch(self):
            if isinstance(decision, MissionOver):
                self.end_alone(decision.reason)
            else:
                self.lose(set(decision.robots), decision.reason)

    def end_alone(self, reason: str) -> None:
        """End this robot's mission on its own: home after the mission's last plan, no word of the base station.

        The host loop then leaves the workflow where it waits
        (:meth:`~executive.robot.host.RobotHost.run`), and the process ends
        as one whose mission completed.
        """
        with self.lock:
            self.ended_alone = reason
            self.mission_ended = True
            self.event("mission_ended", cycle=self.cycle, at=self.here(), reason=reason)
            log.warning("%s: mission ended at %s (%s)", self.robot, self.here(), reason)

    def here(self) -> str:
        """Where this robot stands, as its body last said (without asking it again when it keeps that)."""
        return getattr(self.body, "last_known", None) or self.body.position()

    def walking_home(self) -> bool:
        """Whether a drive home of this robot's own is under way (:meth:`~executive.robot.driving.Driving.walk_home`)."""
        return self.home_walk is not None and self.home_walk.is_alive()

    def report(self) -> None:
        """Broadcast one position report: where this robot is, whether it waits for a plan, what it gave up."""
        if self.factory is None:
            return
        try:
            idle = self.schedule is None and not self.walking_home()
            self.transport.send(self.factory.position(self.here(), self.global_step(), idle=idle, lost=sorted(self.lost),
                                                      gave_up=self.gave_up))
        except CavexError as exc:  # no radio for a moment; the next report will do
            log.debug("%s: position report not sent: %s", self.robot, exc)

    def reporting(self, work: Callable[[], Any]) -> Any:
        """``work()`` (the base station's planning) with position reports going out meanwhile, every heartbeat.

        The host loop, which sends them otherwise, waits for ``work``. Planning
        a large cave takes many seconds, more on a loaded machine; the robots
        waiting for the plan in the base station's range hear it all along
        and keep waiting (:func:`executive.robot.vigil.plan_overdue`).
        """
        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(self.config.heartbeat_interval):
                self.report()

        beating = threading.Thread(target=beat, name=f"{self.robot}-reports", daemon=True)
        beating.start()
        try:
            return work()
        finally:
            stop.set()
            beating.join()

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
                and not self.walking_home()
            )

    def until_heartbeat(self) -> float:
        """Seconds until the next position report is due (0 if due now; infinite before the first cycle)."""
        if self.factory is None:  # nothing to number a report with yet: none is sent
            return float("inf")
        return max(0.0, max(self._next_heartbeat, self._next_watch) - time.monotonic())  # it goes out in watch()

    def lose(self, robots: set[str], reason: str) -> None:
        """Teammates given up for lost (none: a teammate gave up the cycle): give up the cycle, drive home, keep the data."""
        with self.lock:
            self.lost |= robots
            for r in sorted(robots):
                self.event("lost", teammate=r, cycle=self.cycle, reason=reason)
                log.warning("%s: robot %s is lost (%s)", self.robot, r, reason)
            if self.station is not None:
                self.station.lose(robots, self.cycle, reason)
            if not self.regroup:
                if self.schedule is not None:  # a robot that only gave up waiting for a plan gave no cycle up
                    self.gave_up = self.cycle
                self.regroup = True
                self.regroup_since = time.monotonic()
                self.event("regroup", cycle=self.cycle, k=self.k, reason=reason)
            if self.schedule is None and not self.is_base:
                self.walk_home()
            self._next_watch = self._next_heartbeat = 0.0  # report at once: the base station plans from reports


    def own_fragment(self) -> MapFragment:
        """What this robot offers under its own label: everything it has explored so far."""
        return union_fragments(self.robot, self.collected)


