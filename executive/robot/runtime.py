"""One robot's runtime: :class:`RobotRuntime`, its cycles and messages, and the components it is made of.

The runtime itself owns the cycle and its messages: who the robot is, its
transport and body, what it holds, where it is in the current cycle plan (a
:class:`~planner.schedule.CycleSchedule`), the couriers of its cycles, and
whom it gave up. Each other concern is a component that owns its own state
and reaches the runtime only through a narrow protocol of its module (or none):

``driver`` (:class:`~executive.robot.driving.Driver`, through :class:`~executive.robot.driving.Course`)
    moves and exploration walks on worker threads, the way home;
``planning`` (:class:`~executive.robot.planning.BasePlanning`, through :class:`~executive.robot.planning.Station`)
    the base station's planning (every robot has one; only the base station's holds a station);
``checkpoints`` (:class:`~executive.robot.recovery.Checkpoints`, through :class:`~executive.robot.recovery.Part`)
    the checkpoint, gathered from each component's own part;
``heartbeat`` (:class:`~executive.robot.heartbeat.Heartbeat`, through :class:`~executive.robot.heartbeat.Reporter`)
    position reports (their pace and what they say) and the pace of the watch over the teammates;
``couriers`` (:class:`~executive.robot.couriers.Couriers`)
    a courier per cycle, one numbering, each message routed to the courier of its cycle;
``teammates`` (:class:`~executive.robot.teammates.Teammates`)
    what it heard of its teammates: their newest messages and reports, vigil's memory.

Vigil decides, the runtime acts: :meth:`RobotRuntime.sight` gives vigil's rules
(:mod:`executive.robot.vigil`) what they read, as values, and
:meth:`RobotRuntime.act` does what they decide (log a suspicion, give
teammates up, take one back, end the mission alone). The host loop tells the
runtime what happened (:meth:`RobotRuntime.plan_taken`,
:meth:`~RobotRuntime.exchange_done`, :meth:`~RobotRuntime.walk_rejoins`,
:meth:`~RobotRuntime.body_failed`) and writes none of its state.

The operations see the runtime only as a :class:`~executive.robot.context.MissionContext`
(a user's as a :class:`~executive.robot.context.TaskContext`); the loop that
drives the engine is :class:`executive.robot.host.RobotHost`.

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
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO, cast

from executive.comm.messages import Message, PositionMessage
from executive.comm.phases import leaders
from executive.comm.protocol import Courier
from executive.comm.store import InformationStore, MapFragment, union_fragments
from executive.comm.transport import Transport
from executive.robot.body import Body
from executive.robot.couriers import Couriers
from executive.robot.driving import Driver
from executive.robot.heartbeat import Heartbeat
from executive.robot.planning import BasePlanning
from executive.robot.recovery import Checkpoints
from executive.robot.state import RobotConfig
from executive.robot.teammates import Teammates
from executive.robot.vigil import (
    Cleared,
    Decision,
    MissionOver,
    Returned,
    Sight,
    Suspect,
    Vigil,
    check_ins,
    handover,
    hear,
    keep_watch,
)
from planner.problem import MASTER

if TYPE_CHECKING:  # a robot loads these when it first needs them: the base station's planning, a cycle plan's models
    from executive.robot.base_station import BaseStation
    from planner.network import Network
    from planner.schedule import CycleSchedule

__all__ = ["RobotConfig", "RobotRuntime"]

log = logging.getLogger("cavex.robot")


class RobotRuntime:
    """One robot's cycles and messages: the plan and its step, the store, the teammates' reports and losses.

    The other concerns are its components, each with its own state, that see it
    through their modules' protocols (the module docstring).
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
        self.wake = threading.Event()
        """Set when the host loop has something to look at (a message, a finished move or walk)."""
        self.cycle = 0
        self.next_start = 0  # global step at which the next cycle starts
        self.schedule: CycleSchedule | None = None
        self.k = 0
        self.store: InformationStore | None = None
        self.received_plan_at: int | None = None
        self.mission_over = False
        self.mission_ended = False
        """Whether this robot ended its mission (the base station: the last plan done, nobody left to plan home)."""
        self.ended_alone: str | None = None
        """Why this robot ended its mission without the base station's word (vigil's :func:`home_after_last_plan`)."""
        self.trace: list[dict[str, Any]] = []
        self.sent: list[dict[str, Any]] = []
        self.collected: list[MapFragment] = []
        """Every fragment this robot explored: its label carries all of them, every cycle."""
        self.body_failure: str | None = None
        """Why the robot's body failed (the robot stops then), or None."""
        self.lost: set[str] = set()
        """Teammates given up for lost (:mod:`executive.robot.vigil`)."""
        self.handover: Any = None
        """The message by which this robot, back after it was given up, hands the base station its label."""
        self.unplanned: set[tuple[str, str]] = set()
        """``(receiver, label)`` of this step's messages that are not the plan's (hand-over, check-in): not in ``sent``."""
        self.regroup = False
        """A teammate was lost this cycle: everybody drives home, the base replans without it."""
        self.longest_planning = 0.0
        """The longest planning (seconds) of the cycle plans this robot held: the pace of the mission's cycles."""
        self.gave_up: int | None = None
        """The cycle this robot gave up after a loss, until it follows a new plan (its reports say so)."""
        self.regroup_since: float | None = None
        self.last_network: Any = None
        """The map of the last plan this robot held (to find its way home on known locations)."""
        self.home_location: str | None = None
        self.handing_home: float | None = None
        """When (on :attr:`clock`) this robot, home after giving a cycle up, began to hand over what it holds."""
        self.start_checked: tuple[int, int] | None = None
        """``(cycle, start)`` of the plan whose start position this robot checked (the operations' :func:`off_plan`)."""
        self.couriers = Couriers(config, transport, clock, persist=self.save)
        self.driver = Driver(self.robot, body, transport, self, self.lock, self.wake)
        self.teammates = Teammates(config, clock)
        self.planning = BasePlanning(config, self, self.teammates)
        self.heartbeat = Heartbeat(config, self, self.couriers, transport)
        self.checkpoints = Checkpoints(self.lock, [self.driver, self.planning, self.couriers, self])  # this one adopts: last

    @property
    def station(self) -> BaseStation | None:
        """The base station's knowledge and decisions (the base station only; the planning component's)."""
        return self.planning.station

    @property
    def courier(self) -> Courier | None:
        """The courier of the cycle this robot is in (:class:`~executive.robot.couriers.Couriers`' current one)."""
        return self.couriers.current

    @property
    def vigil(self) -> Vigil:
        """Vigil's memory of the teammates (:class:`~executive.robot.teammates.Teammates`' own)."""
        return self.teammates.vigil

    @property
    def moves(self) -> int:
        """Moves this robot made (the driver counts them)."""
        return self.driver.moves

    def global_step(self) -> int:
        """The mission-wide step this robot is at: its plan's step, or (without a plan) the next cycle's start."""
        return self.schedule.global_step(self.k) if self.schedule else self.next_start

    def hold_start(self, step: int) -> None:
        """The next cycle starts no earlier than global step ``step`` (a move of the robot's own ends then)."""
        self.start_at(max(self.next_start, step))

    def start_at(self, step: int) -> None:
        """The next cycle starts at global step ``step`` (the base station's, when it plans)."""
        self.next_start = step

    def retime(self, schedule: CycleSchedule) -> None:
        """Follow ``schedule``: the current cycle's, with the walks its arrived labels tell (the base station's)."""
        self.schedule = schedule

    def known_maps(self) -> list[Network | MapFragment]:
        """The maps this robot knows: the last plan's (once it held one) and every fragment it explored."""
        return [self.last_network, *self.collected] if self.last_network is not None else list(self.collected)

    def home(self) -> str:
        """The base location, where every robot started (the base station's, from the last plan held)."""
        if self.station is not None:
            return self.station.home
        return self.home_location if self.home_location is not None else self.body.position()

    def record_position(self) -> None:
        """Note where this robot stands at this step of its plan (its executed trace)."""
        if self.schedule is not None:
            self.trace.append({"cycle": self.cycle, "k": self.k, "at": self.body.position()})

    def way_home(self) -> list[str] | None:
        """A shortest way from here to the base location over the map this robot knows (both ends), or None."""
        return self.driver.way_home()

    def next_hop_home(self) -> str | None:
        """The next location on a shortest known way home, or None at home (or with no known way)."""
        return self.driver.next_hop_home()

    def start_own_move(self, to: str) -> None:
        """Drive one move of the robot's own choosing, off the plan (a user's task, say, going home to recharge)."""
        self.driver.start_own_move(to)

    def walking_home(self) -> bool:
        """Whether a drive home of this robot's own is under way (:meth:`~executive.robot.driving.Driver.walk_home`)."""
        return self.driver.walking_home()

    def save(self) -> None:
        """Write the checkpoint, every component's part (:meth:`~executive.robot.recovery.Checkpoints.save`)."""
        self.checkpoints.save()

    def snapshot(self) -> dict[str, Any]:
        """This robot's mission state as JSON data (the runtime part of a checkpoint): every component's part."""
        return self.checkpoints.snapshot()

    def restore(self, data: dict[str, Any]) -> dict[str, Any]:
        """Take the runtime part of a checkpoint; returns what was under way (``move``, ``exploring``)."""
        return self.checkpoints.restore(data)

    def checkpoint_part(self) -> dict[str, Any]:
        """The cycle's part of the checkpoint: the plan and step, the store and ledger, what the robot did and gave up."""
        with self.lock:
            sch = self.schedule
            return {
                "cycle": self.cycle,
                "next_start": self.next_start,
                "k": self.k,
                "schedule": None if sch is None else {"start": sch.start, "final": sch.final, "walks": sch.walks},
                "received_plan_at": self.received_plan_at,
                "mission_over": self.mission_over,
                "store": self.store.snapshot().model_dump(mode="json") if self.store is not None else None,
                "collected": [f.model_dump(mode="json") for f in self.collected],
                "trace": self.trace,
                "sent": self.sent,
                "lost": sorted(self.lost),
                "regroup": self.regroup,
                "gave_up": self.gave_up,
                "home_location": self.home_location,
                "ended_alone": self.ended_alone,
            }

    def take_back(self, data: dict[str, Any]) -> None:
        """Take the cycle's part of a checkpoint back, and the plan it held (:meth:`adopt`)."""
        self.cycle = int(data["cycle"])
        self.next_start = int(data["next_start"])
        self.k = int(data["k"])
        self.received_plan_at = data.get("received_plan_at")
        self.collected = [MapFragment.model_validate(f) for f in data.get("collected", [])]
        self.trace = list(data.get("trace", []))
        self.sent = list(data.get("sent", []))
        self.lost = set(data.get("lost", []))
        self.regroup = bool(data.get("regroup", False))
        self.gave_up = data.get("gave_up")
        self.regroup_since = time.monotonic() if self.regroup else None
        self.home_location = data.get("home_location")
        self.ended_alone = data.get("ended_alone")
        self.mission_ended = self.ended_alone is not None
        if data.get("store") is not None:
            self.store = InformationStore.from_json(data["store"], f"checkpoint of {self.robot}")
            self.couriers.resume(self.store, data["ledger"])
        self.schedule = None
        if self.store is not None and self.store.holds(MASTER):
            self.adopt(self.store.get(MASTER))
            adopted = cast("CycleSchedule", self.schedule)  # adopt() set it
            for robot, steps in ((data.get("schedule") or {}).get("walks") or {}).items():
                adopted = adopted.with_walk(robot, int(steps))  # a homeward walk done before the restart
            self.schedule = adopted
            if data.get("schedule") is None:  # m was stored (and saved) just before it was adopted
                held = next(h for h in self.store.snapshot().holdings if h.label == MASTER)
                self.received_plan_at = adopted.cycle_step(held.step) if held.step is not None else 0
        if self.schedule is None or data.get("schedule") is not None:  # (the base station's finish() may have said no)
            self.mission_over = bool(data.get("mission_over", self.mission_over))
        # else m was saved just before it was adopted: its plan says whether it is the last (bench/chaos.py seed 20:
        # a robot restarted so ran the last plan as any, and waited for a next one for ever)

    def event(self, kind: str, **fields: Any) -> None:
        """One line of the robot's event log (JSON), if it keeps one."""
        if self.log_file is None:
            return
        record = {"time": round(time.time(), 4), "robot": self.robot, "kind": kind, **fields}
        self.log_file.write(json.dumps(record, default=str) + "\n")
        self.log_file.flush()

    def new_cycle(self, cycle: int, start: int) -> None:
        """Fresh store and courier for ``cycle``, which starts at global step ``start``."""
        sch = self.schedule
        finished = (sch.start, sch.end_for(self.robot)) if sch is not None else None
        self.cycle = cycle
        self.regroup = False
        self.regroup_since = None
        self.handing_home = None
        self.store = InformationStore(self.robot)
        self.store.add(self.robot, self.own_fragment().model_dump(mode="json"), source=self.robot)
        self.couriers.open(self.store, finished)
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
            # news only from a message newer than any of its sender's before: a copy, a late or a replayed one
            # (a rogue replaying a dead robot's reports) is no sign of life and no word of where it waits
            if self.teammates.heard(msg):
                for decision in hear(self.sight(), self.vigil, msg):
                    self.act(decision)
            if isinstance(msg, PositionMessage):
                return
            sch = self.schedule
            span = (sch.start, sch.end_for(self.robot)) if sch is not None else None
            step = self.couriers.route(msg, span, next_start=self.next_start, regroup=self.regroup, cycle=self.cycle)
            if step is not None and self.store is not None and self.store.holds(MASTER):  # the plan, maybe
                self.adopt(self.store.get(MASTER))
                self.received_plan_at = self.schedule.cycle_step(step) if self.schedule else 0

    def plan_taken(self) -> dict[str, Any]:
        """The plan received is followed from the step it came at: the Wait for Plan task's result."""
        self.k = self.received_plan_at or 0
        self.event("plan_received", cycle=self.cycle, k=self.k)
        return {"cycle": self.cycle, "step": self.k, "mission_over": self.mission_over}

    def exchange_done(self) -> None:
        """This step's exchange is done: the plan's messages it sent join the executed trace (hand-overs do not)."""
        ex = self.courier.current if self.courier is not None else None
        for to, label, _phase in ex.outgoing if ex is not None else []:
            if (to, label) not in self.unplanned:
                self.sent.append({"cycle": self.cycle, "k": self.k, "to": to, "info": label})

    def walk_rejoins(self, fragment: MapFragment, end: int) -> None:
        """The walk's result rejoins the plan: what it found joins this robot's label, the robot its rejoin step."""
        with self.lock:
            assert self.store is not None and self.schedule is not None
            self.collected.append(fragment)
            self.store.replace(self.robot, self.own_fragment().model_dump(mode="json"), source=self.robot)
            self.schedule = self.schedule.with_walk(self.robot, end)  # a homeward cycle's robot rejoins at once
            self.k = self.schedule.rejoin(self.robot)
            self.driver.end_exploring()

    def body_failed(self, why: str) -> None:
        """The body failed: note why (the robot stops; its process exits saying so)."""
        self.body_failure = why
        self.event("body_failed", error=why)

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


    def watch(self) -> None:
        """Report where we are over the radio (the heartbeat); judge teammates by the plan (:mod:`executive.robot.vigil`)."""
        if not self.heartbeat.tick():
            return
        for decision in keep_watch(self.sight(), self.vigil):
            self.act(decision)

    def sight(self) -> Sight:
        """What vigil's rules read of this robot now (:class:`~executive.robot.vigil.Sight`): values, under the lock."""
        ex = self.courier.current if self.courier is not None else None
        home = self.home_location
        return Sight(
            robot=self.robot, is_base=self.is_base, settings=self.config, now=self.clock(), cycle=self.cycle,
            schedule=self.schedule, awaited={} if ex is None or ex.done else dict.fromkeys(ex.awaited(), ex.started_at),
            lost=frozenset(self.lost), regroup=self.regroup, mission_over=self.mission_over,
            mission_ended=self.mission_ended, numbered=self.courier is not None, longest_planning=self.longest_planning,
            base_planning_at=self.teammates.base_planning_at, roster=self.planning.roster(),
            at_home=lambda: home is not None and self.here() == home and not self.walking_home(),
        )

    def act(self, decision: Decision) -> None:
        """Do what vigil decided: log a suspicion, give teammates up or take one back, end the mission alone."""
        if isinstance(decision, Suspect):
            put_off = {"deferred": True} if decision.deferred else {}
            self.event("suspect", teammate=decision.teammate, cycle=self.cycle, k=self.k, silent=decision.silent, **put_off)
        elif isinstance(decision, Cleared):
            self.event("suspicion_cleared", teammate=decision.teammate, cycle=self.cycle, k=self.k, heard=decision.heard)
        elif isinstance(decision, Returned):
            self.lost.discard(decision.teammate)
            if decision.at is None:
                self.event("returned", teammate=decision.teammate, cycle=self.cycle)
            else:  # the base station takes it back where it waits
                self.planning.rejoin(decision, self.cycle)
        elif isinstance(decision, MissionOver):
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

    def reporting(self, work: Callable[[], Any]) -> Any:
        """``work()`` (the base station's planning) with position reports going out meanwhile (:meth:`Heartbeat.reporting`)."""
        return self.heartbeat.reporting(work)

    def lose(self, robots: set[str], reason: str) -> None:
        """Teammates given up for lost (none: a teammate gave up the cycle): give up the cycle, drive home, keep the data."""
        with self.lock:
            self.lost |= robots
            for r in sorted(robots):
                self.event("lost", teammate=r, cycle=self.cycle, reason=reason)
                log.warning("%s: robot %s is lost (%s)", self.robot, r, reason)
            self.planning.lose(robots, self.cycle, reason)
            if not self.regroup:
                if self.schedule is not None:  # a robot that only gave up waiting for a plan gave no cycle up
                    self.gave_up = self.cycle
                self.regroup = True
                self.regroup_since = time.monotonic()
                self.event("regroup", cycle=self.cycle, k=self.k, reason=reason)
            if self.schedule is None and not self.is_base:
                self.driver.walk_home()
            self.heartbeat.hurry()  # report at once: the base station plans from reports


    def own_fragment(self) -> MapFragment:
        """What this robot offers under its own label: everything it has explored so far."""
        return union_fragments(self.robot, self.collected)


