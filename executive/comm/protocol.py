"""Performing the communications of one plan step, robustly: :class:`StepExchange` and :class:`Courier`.

A plan step t lists communications ``(t, from, to, info)`` (spec section 2). Spec
section 4 orders them in three phases (PreIntCom, ExtCom, PostIntCom) around each
location's communication leader. A robot cannot simply run the phases one after
the other, because within one step a robot may first have to *receive* something
before it can send: a relay passes on a label it gets at t, and in an
information-consistent mission a robot lacking ``m`` may not send at all. Take a
leader L that sends ``m`` to robot b at its location (PostIntCom) and b that sends
its label to L, which L passes over an edge (PreIntCom, then ExtCom): strict phase
order deadlocks, since b waits for ``m`` and L for b. So the exchange is
dependency-driven: a robot sends a message as soon as it holds the label (and
``m``, if required); among the messages ready at one moment it sends PreIntCom
first, then ExtCom, then PostIntCom. For a valid plan this always completes: the
chain of each label at t is acyclic (rule 3) and ``m`` needs nothing but ``m``.

Robustness to delay, loss and duplication:

- every outgoing message is re-sent every ``resend_interval`` seconds until its
  receiver acknowledges it (the same message, same ``seq``);
- every received information message is acknowledged after it is stored, again
  each time a copy arrives (the first ack may have been lost); it is applied once
  (duplicates are recognised by ``(sender, seq)``, and a label already held is
  not changed);
- the exchange is ``done`` when every outgoing message is acknowledged and every
  expected incoming one has arrived. A robot must not leave step t before then
  (:meth:`Courier.begin` refuses to), and must keep handling messages after it
  (through the next exchange, or :meth:`Courier.on_message` between steps),
  because a sender whose ack was lost re-sends and needs a new ack.

Messages of other steps. A message of an earlier step is a re-send whose ack was
lost (or an unplanned one): it is acknowledged, and applied once like any other.
A message of a later step comes from a robot that finished step t before this one:
it is acknowledged and applied at once, not buffered, and its arrival is remembered
in the robot's :class:`Ledger`, so the exchange of that later step counts it as
arrived. Applying early is safe because information only accumulates and the plan,
not the store, decides what is sent: holding a label early can make a scheduled
message go out sooner, never add one. Acknowledging only once the information is
in the store (which checkpoints save) means an acked message is never lost with a
buffer; and the sender stops re-sending at once instead of spending radio time.

The phases and leaders of a step are :mod:`executive.comm.phases`; what a robot remembers of
received messages (its :class:`Ledger`), and how it stores and acknowledges one, :mod:`executive.comm.ledger`.
A robot's :class:`Courier` owns its message factory and ledger for the whole mission.

Steps on the wire. ``step`` in a message is the exchange's ``step`` (default: the
plan step t). When several cycle plans each count from t = 0, use a mission-wide
step counter instead, so that a step number never repeats within a mission.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from cavex.errors import ExecutiveError
from executive.comm.ledger import ExchangeStats, Ledger, accept, transmit
from executive.comm.messages import (
    BROADCAST,
    AckMessage,
    InfoMessage,
    Message,
    MessageFactory,
    PlanMessage,
)
from executive.comm.phases import PHASES, Phase, leaders, phase_of, plan_leaders, plan_positions
from executive.comm.store import InformationStore
from executive.comm.transport import Clock, Transport
from planner.plan import Communication, Plan
from planner.problem import MASTER

__all__ = [
    "Courier",
    "ExchangeStats",
    "Ledger",
    "StepExchange",
]

log = logging.getLogger(__name__)

_default_leaders = leaders  # StepExchange has a parameter of the same name

# -------------------------------------------------------------------------- exchange
@dataclass
class _Outgoing:
    """One message this robot must get acknowledged at this step."""

    receiver: str
    label: str
    phase: Phase
    msg: PlanMessage | InfoMessage | None = None
    sends: int = 0
    last_sent: float = 0.0
    acked: bool = False


@dataclass(frozen=True)
class _Incoming:
    """One message this robot must receive at this step."""

    sender: str
    label: str
    phase: Phase


class StepExchange:
    """The communications of one robot at one plan step; non-blocking.

    Drive it from the robot's event loop: call :meth:`on_message` with each message
    that arrives and :meth:`poll` regularly (at least every ``resend_interval``);
    it is :attr:`done` when every outgoing message is acknowledged and every
    expected one has arrived. :meth:`run_until_done` does this in a blocking loop.

    Parameters
    ----------
    robot
        this robot's id.
    t
        the plan step.
    communications
        the plan's communications of step ``t`` (others' too: only this robot's are used).
    store
        this robot's information; what it sends comes from here, what it receives goes here.
    transport
        this robot's transport.
    require_master
        whether a robot must hold ``m`` to send (information-consistent missions).
    clock
        seconds, for re-send timing (a :class:`~executive.comm.transport.VirtualClock` in tests).
    resend_interval
        seconds between sends of an unacknowledged message.
    mission
        mission id for the messages when no factory is given (default: the transport's).
    factory, ledger
        this robot's message factory (sequence numbers) and memory of received
        messages. Both must be shared by all exchanges of a robot: with fresh ones,
        a sequence number would repeat (and be dropped as a duplicate) and an early
        arrival be forgotten. Left out, the exchange makes its own pair, which is
        right for one step only; a robot's :class:`Courier` owns the pair of all its steps.
    positions, leaders
        robot -> location at ``t`` and location -> leader (default: :func:`leaders`),
        to order sends by phase; without positions every message counts as ``"ext"``.
    step
        the step number on the wire (default ``t``; see the module docstring).
    persist
        called after each newly stored message and before its acknowledgement (see :func:`~executive.comm.ledger.accept`).

    Raises
    ------
    ExecutiveError
        if a communication is not of step ``t`` or has the same sender and receiver,
        no mission id is known, or ``transport`` is another robot's.
    """

    def __init__(
        self,
        robot: str,
        t: int,
        communications: Iterable[Communication],
        store: InformationStore,
        transport: Transport,
        *,
        require_master: bool,
        clock: Clock = time.monotonic,
        resend_interval: float = 0.5,
        mission: str | None = None,
        factory: MessageFactory | None = None,
        ledger: Ledger | None = None,
        positions: Mapping[str, str] | None = None,
        leaders: Mapping[str, str] | None = None,
        step: int | None = None,
        persist: Callable[[], None] | None = None,
        any_step: bool = False,
    ) -> None:
        if resend_interval <= 0:
            raise ExecutiveError(f"resend_interval must be positive, got {resend_interval}")
        mission = factory.mission if factory is not None else (mission or transport.mission)
        if not mission:
            raise ExecutiveError(f"robot {robot!r}: no mission id for step {t} (give mission or factory)")
        if transport.robot != robot:
            raise ExecutiveError(f"robot {robot!r} cannot use the transport of {transport.robot!r}")
        self.robot = robot
        self.t = t
        self.step = t if step is None else step
        self.any_step = any_step
        self.store = store
        self.transport = transport
        self.require_master = require_master
        self.clock = clock
        self.resend_interval = resend_interval
        self.mission = mission
        self.factory = factory if factory is not None else MessageFactory(mission, robot, clock=clock)
        self.ledger = ledger if ledger is not None else Ledger()
        self.persist = persist
        self.stats = ExchangeStats()
        self.started_at = clock()
        self.finished_at: float | None = None
        self._lock = threading.RLock()

        comms = list(communications)
        if positions is not None and leaders is None:
            leaders = _default_leaders(positions)
        self._out: list[_Outgoing] = []
        self._in: list[_Incoming] = []
        seen_out: set[tuple[str, str]] = set()
        seen_in: set[tuple[str, str]] = set()
        for i, c in enumerate(comms):
            if c.t != t:
                raise ExecutiveError(f"communication {i} ({c.sender}->{c.receiver} {c.info}) is of step {c.t}, not {t}")
            if c.sender == c.receiver:
                raise ExecutiveError(f"communication {i} at step {t}: {c.sender!r} sends {c.info!r} to itself")
            if robot not in (c.sender, c.receiver):
                continue
            phase: Phase = phase_of(c, positions, leaders or {}) if positions is not None else "ext"
            if c.sender == robot and (c.receiver, c.info) not in seen_out:
                seen_out.add((c.receiver, c.info))
                self._out.append(_Outgoing(c.receiver, c.info, phase))
            elif c.receiver == robot and (c.sender, c.info) not in seen_in:
                seen_in.add((c.sender, c.info))
                self._in.append(_Incoming(c.sender, c.info, phase))
        order = {p: i for i, p in enumerate(PHASES)}
        self._out.sort(key=lambda o: order[o.phase])  # stable: plan order within a phase
        self._by_seq: dict[int, _Outgoing] = {}

    # --------------------------------------------------------------- building
    @classmethod
    def for_plan(
        cls, robot: str, plan: Plan, t: int, store: InformationStore, transport: Transport, **kwargs: object
    ) -> StepExchange:
        """The exchange of ``robot`` at step ``t`` of ``plan``, with the plan's positions and leaders."""
        return cls(
            robot,
            t,
            [c for c in plan.communications if c.t == t],
            store,
            transport,
            positions=plan_positions(plan, t),
            leaders=plan_leaders(plan, t),
            **kwargs,  # type: ignore[arg-type]
        )

    # ------------------------------------------------------------------ state
    def _can_send(self, label: str) -> bool:
        if self.require_master and not self.store.holds(MASTER):
            return False
        return self.store.holds(label)

    @property
    def done(self) -> bool:
        """Whether every outgoing message is acknowledged and every expected one has arrived."""
        with self._lock:
            return all(o.acked for o in self._out) and all(self._arrived(i) for i in self._in)

    def phase_done(self, phase: Phase) -> bool:
        """Whether this robot's part of ``phase`` is done (its messages of that phase acked and arrived)."""
        with self._lock:
            return all(o.acked for o in self._out if o.phase == phase) and all(
                self._arrived(i) for i in self._in if i.phase == phase
            )

    def _arrived(self, i: _Incoming) -> bool:
        if self.any_step:
            return self.ledger.arrived_any(i.sender, i.label)
        return self.ledger.arrived(self.step, i.sender, i.label)

    @property
    def outgoing(self) -> list[tuple[str, str, Phase]]:
        """``(receiver, label, phase)`` of each message this robot sends, in sending priority."""
        return [(o.receiver, o.label, o.phase) for o in self._out]

    @property
    def incoming(self) -> list[tuple[str, str, Phase]]:
        """``(sender, label, phase)`` of each message this robot expects."""
        return [(i.sender, i.label, i.phase) for i in self._in]

    def awaited(self) -> set[str]:
        """The robots this one waits for now: whose message has not arrived, who has not acknowledged one sent.

        A message not sent yet (its label has not arrived) waits for the label's
        sender, not for its receiver.
        """
        with self._lock:
            return {o.receiver for o in self._out if o.msg is not None and not o.acked} | {
                i.sender for i in self._in if not self._arrived(i)
            }

    def pending(self) -> list[str]:
        """What is still outstanding, one line each (for logs and timeout errors)."""
        out: list[str] = []
        with self._lock:
            for o in self._out:
                if o.acked:
                    continue
                what = f"send {o.label} to {o.receiver} ({o.phase})"
                if o.msg is None:
                    lacking = [x for x in ((MASTER,) if self.require_master else ()) + (o.label,) if not self.store.holds(x)]
                    out.append(f"{what}: waiting for {', '.join(dict.fromkeys(lacking))}")
                else:
                    out.append(f"{what}: sent {o.sends} time(s), not acknowledged")
            for i in self._in:
                if not self._arrived(i):
                    out.append(f"receive {i.label} from {i.sender} ({i.phase}): not arrived")
        return out

    # ---------------------------------------------------------------- driving
    def poll(self, now: float | None = None) -> None:
        """Send what has become sendable and re-send what is due; call regularly."""
        with self._lock:
            now = self.clock() if now is None else now
            self._send_ready(now)
            for o in self._out:
                if o.msg is not None and not o.acked and now - o.last_sent >= self.resend_interval:
                    o.sends += 1
                    o.last_sent = now
                    self.stats.resends += 1
                    transmit(self.transport, o.msg, self.stats)
            self._check_done(now)

    def _send_ready(self, now: float) -> None:
        for o in self._out:  # already in phase order
            if o.msg is not None or not self._can_send(o.label):
                continue
            payload = self.store.get(o.label)
            if o.label == MASTER:
                o.msg = self.factory.plan(o.receiver, payload, self.step)
            else:
                o.msg = self.factory.info(o.receiver, o.label, payload, self.step)
            self._by_seq[o.msg.seq] = o
            o.sends = 1
            o.last_sent = now
            self.stats.sent += 1
            transmit(self.transport, o.msg, self.stats)

    def _check_done(self, now: float) -> None:
        if self.finished_at is None and self.done:
            self.finished_at = now

    def on_message(self, msg: Message) -> None:
        """Handle one received message: match acks, store and acknowledge information.

        Position and heartbeat messages are not this layer's business and are ignored;
        messages of another mission or for another robot are ignored too.
        """
        with self._lock:
            if msg.mission != self.mission or msg.receiver not in (self.robot, BROADCAST):
                self.stats.ignored += 1
                return
            if isinstance(msg, AckMessage):
                self._on_ack(msg)
            elif isinstance(msg, (PlanMessage, InfoMessage)):
                if msg.step != self.step:
                    self.stats.other_step += 1
                if accept(msg, self.store, self.ledger, self.factory, self.transport, self.stats, self.persist):
                    self._send_ready(self.clock())
            else:
                self.stats.ignored += 1
            self._check_done(self.clock())

    def _on_ack(self, msg: AckMessage) -> None:
        o = self._by_seq.get(msg.acked.seq) if msg.acked.sender == self.robot else None
        if o is None or o.receiver != msg.sender or o.acked:
            self.stats.stale_acks += 1  # an earlier step's, or a second ack of a re-sent message
            return
        o.acked = True
        self.stats.acks_received += 1

    def run_until_done(self, timeout: float) -> bool:
        """Receive, poll and re-send until done or ``timeout`` seconds (real time) pass; ``True`` if done.

        Needs a transport that delivers on its own (a started in-memory network, a
        real radio). If a receive callback is registered, it must call :meth:`on_message`.
        """
        deadline = time.monotonic() + timeout
        wait = min(self.resend_interval / 4, 0.05)
        while True:
            self.poll()
            if self.done:
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            msg = self.transport.recv(timeout=min(remaining, wait))
            while msg is not None:
                self.on_message(msg)
                msg = self.transport.recv(0.0)

    def __repr__(self) -> str:
        state = "done" if self.done else f"{len(self.pending())} pending"
        return f"StepExchange({self.robot!r}, t={self.t}, {state})"


# --------------------------------------------------------------------------- courier
class Courier:
    """One robot's communication layer for a whole mission: one exchange per step, in order.

    It owns the robot's :class:`~executive.comm.messages.MessageFactory` (sequence
    numbers) and :class:`Ledger`, refuses to begin a step before the previous one
    is done, and keeps acknowledging and storing what arrives between steps.
    Register :meth:`on_message` as the transport's callback, or feed it from ``recv``.

    Parameters
    ----------
    robot, store, transport, require_master, clock, resend_interval
        as for :class:`StepExchange`.
    mission
        the mission id.
    first_seq
        the first sequence number (the saved one after a restart).
    ledger
        what it has received (the saved one after a restart; default: a new one).
    persist
        called after each newly stored message and before its acknowledgement
        (a checkpoint write; see :func:`~executive.comm.ledger.accept`).
    """

    def __init__(
        self,
        robot: str,
        store: InformationStore,
        transport: Transport,
        *,
        mission: str,
        require_master: bool,
        clock: Clock = time.monotonic,
        resend_interval: float = 0.5,
        first_seq: int = 0,
        ledger: Ledger | None = None,
        persist: Callable[[], None] | None = None,
    ) -> None:
        self.robot = robot
        self.store = store
        self.transport = transport
        self.mission = mission
        self.require_master = require_master
        self.clock = clock
        self.resend_interval = resend_interval
        self.factory = MessageFactory(mission, robot, clock=clock, first_seq=first_seq)
        self.ledger = ledger if ledger is not None else Ledger()
        self.persist = persist
        self.current: StepExchange | None = None
        self.history: list[StepExchange] = []
        self.idle_stats = ExchangeStats()
        self._lock = threading.RLock()

    def begin(
        self,
        t: int,
        communications: Iterable[Communication],
        *,
        positions: Mapping[str, str] | None = None,
        leaders: Mapping[str, str] | None = None,
        step: int | None = None,
        abandon: bool = False,
        any_step: bool = False,
    ) -> StepExchange:
        """Start the exchange of step ``t``; it becomes :attr:`current`.

        ``any_step``: an expected message counts as arrived whatever step it
        carries (its sender runs on its own clock: a homeward cycle's hand-over
        to the base station, :class:`planner.schedule.CycleSchedule`).

        Raises
        ------
        ExecutiveError
            if the current exchange is not done (a robot never leaves a step before
            its communications are done), unless ``abandon`` (for a mission that is
            being replanned or aborted).
        """
        with self._lock:
            ex = self.current
            if ex is not None and not ex.done and not abandon:
                raise ExecutiveError(
                    f"robot {self.robot!r} cannot begin step {t}: step {ex.t} is not done: " + "; ".join(ex.pending())
                )
            self.current = StepExchange(
                self.robot,
                t,
                communications,
                self.store,
                self.transport,
                require_master=self.require_master,
                clock=self.clock,
                resend_interval=self.resend_interval,
                factory=self.factory,
                ledger=self.ledger,
                positions=positions,
                leaders=leaders,
                step=step,
                persist=self.persist,
                any_step=any_step,
            )
            self.history.append(self.current)
            self.current.poll()
            return self.current

    def begin_plan(self, plan: Plan, t: int, *, step: int | None = None, abandon: bool = False) -> StepExchange:
        """Start the exchange of step ``t`` of ``plan`` (its communications, positions and leaders)."""
        return self.begin(
            t,
            [c for c in plan.communications if c.t == t],
            positions=plan_positions(plan, t),
            leaders=plan_leaders(plan, t),
            step=step,
            abandon=abandon,
        )

    def on_message(self, msg: Message) -> None:
        """Handle a received message: through the current exchange, or directly before the first one."""
        with self._lock:
            ex = self.current
            if ex is not None:
                ex.on_message(msg)
                return
            stats = self.idle_stats
            if msg.mission != self.mission or msg.receiver not in (self.robot, BROADCAST):
                stats.ignored += 1
            elif isinstance(msg, (PlanMessage, InfoMessage)):
                accept(msg, self.store, self.ledger, self.factory, self.transport, stats, self.persist)
            elif isinstance(msg, AckMessage):
                stats.stale_acks += 1
            else:
                stats.ignored += 1

    def poll(self, now: float | None = None) -> None:
        """Poll the current exchange (sends and re-sends)."""
        with self._lock:
            if self.current is not None:
                self.current.poll(now)

    @property
    def done(self) -> bool:
        """Whether the current step's communications are done (``True`` before the first step)."""
        with self._lock:
            return self.current is None or self.current.done

    def stats(self) -> ExchangeStats:
        """Totals over every exchange so far and the messages handled before the first."""
        with self._lock:
            total = self.idle_stats
            for ex in self.history:
                total = total + ex.stats
            return total
