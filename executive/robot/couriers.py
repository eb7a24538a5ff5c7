"""A robot's couriers (:class:`Couriers`): one per cycle, one message numbering for the whole mission.

Each cycle has a fresh :class:`~executive.comm.protocol.Courier` over the
cycle's store. The couriers of the last two cycles are kept: their messages
may still need a re-send, and teammates may re-send theirs, which are
acknowledged again by the courier of the cycle they belong to. Every courier
numbers with the same :class:`~executive.comm.messages.MessageFactory`, so a
robot's sequence numbers grow over the whole mission (and jump after a
restart, :data:`RESTART_SEQ_GAP`). :class:`Couriers` owns them, the numbering and
the count of re-sends, and route each message a teammate sent to the courier of
its cycle (:meth:`Couriers.route`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cavex.errors import TransportError
from executive.comm.messages import InfoMessage, Message, MessageFactory, PlanMessage
from executive.comm.protocol import Courier

if TYPE_CHECKING:
    from executive.comm.ledger import Ledger
    from executive.comm.store import InformationStore
    from executive.comm.transport import Transport
    from executive.robot.state import RobotConfig

__all__ = ["RESTART_SEQ_GAP", "Couriers", "awaited_plan"]

log = logging.getLogger("cavex.robot")

RESTART_SEQ_GAP = 100_000
"""Sequence numbers skipped after a restart: messages sent after the last checkpoint keep theirs."""


def awaited_plan(msg: Message, cycle: int) -> bool:
    """Whether ``msg`` is the plan of ``cycle``, which a robot without a plan waits for, whatever its step.

    A robot that drove home on its own while the base station planned has
    moved its step on; the plan, planned from where it waited, starts
    earlier. It is taken (not acknowledged as a finished cycle's re-send and
    dropped, which left the robot waiting for ever), and found not to start
    where the robot stands (:func:`executive.robot.operations.off_plan`).
    """
    if not isinstance(msg, PlanMessage):
        return False
    inner = msg.plan.get("plan")
    return isinstance(inner, dict) and inner.get("cycle") == cycle


class Couriers:
    """The couriers of a robot's cycles: the current one, the last two before it, and their one numbering."""

    KEPT = 2
    """Couriers of finished cycles kept (a teammate's late re-send is acknowledged by its cycle's)."""

    def __init__(self, config: RobotConfig, transport: Transport, clock: Callable[[], float],
                 persist: Callable[[], None]) -> None:
        self.config = config
        self.robot = config.robot
        self.transport = transport
        self.clock = clock
        self.persist = persist
        """Called by a courier after each change that must survive a crash (the checkpoint)."""
        self.current: Courier | None = None
        """The courier of the cycle this robot is in (None before its first cycle)."""
        self.old: list[tuple[int, int, Courier]] = []
        """``(start, end, courier)`` of the finished cycles kept."""
        self.seq = 0
        """The first sequence number of the next courier made without a numbering yet (after a restart)."""
        self.factory: MessageFactory | None = None
        """The numbering every courier uses (from the first courier on)."""
        self.resent_before = 0
        """Re-sends of couriers no longer kept (and of earlier lives of this process)."""
        self.last_message_at = time.monotonic()
        """When (monotonic) something a teammate needs acknowledged last arrived (:meth:`heard`)."""

    def resends(self) -> int:
        """Messages this robot sent again (no acknowledgement in time), over the whole mission."""
        couriers = {id(c): c for c in [*(c for _s, _e, c in self.old), self.current] if c is not None}
        return self.resent_before + sum(c.stats().resends for c in couriers.values())

    def open(self, store: InformationStore, finished: tuple[int, int] | None) -> Courier:
        """A fresh courier over ``store`` for a new cycle; the current one is kept for ``finished`` (its start, end)."""
        if self.current is not None and finished is not None:
            self.seq = self.current.factory.next_seq
            self.old.append((*finished, self.current))
            for _s, _e, dropped in self.old[:-self.KEPT]:
                self.resent_before += dropped.stats().resends
            self.old = self.old[-self.KEPT:]
        self.current = self._courier(store)
        # one numbering for the whole mission: couriers of earlier cycles still re-send and re-ack
        if self.factory is None:
            self.factory = self.current.factory
        self.current.factory = self.factory
        return self.current

    def _courier(self, store: InformationStore, ledger: Ledger | None = None) -> Courier:
        cfg = self.config
        return Courier(self.robot, store, self.transport, mission=cfg.mission, require_master=True, clock=self.clock,
                       resend_interval=cfg.resend_interval, first_seq=self.seq, ledger=ledger, persist=self.persist)

    def of_step(self, step: int) -> Courier | None:
        """The kept courier of the finished cycle that covers global step ``step``, if any."""
        return next((c for start, end, c in self.old if start <= step <= end), None)

    def route(self, msg: Message, span: tuple[int, int] | None, *, next_start: int, regroup: bool, cycle: int) -> int | None:
        """Hand a teammate's message (not a position report) to the courier of the cycle its step belongs to.

        ``span`` is the first and last global step of this robot's current plan
        (None: it waits for the plan of ``cycle``, which starts at
        ``next_start``). A message of a finished cycle goes to that cycle's
        courier, or is acknowledged again; one of a later cycle is not taken (its
        sender re-sends). Returns the message's step when the current courier
        took it while the robot waits for a plan (it may bring the plan), else None.
        """
        self.heard(msg)  # (something a teammate needs acknowledged)
        step = msg.step if msg.step is not None else next_start
        earlier = self.of_step(step)
        if earlier is not None:
            earlier.on_message(msg)
            return None
        cur = self.current
        if span is not None and cur is not None and (span[0] <= step <= span[1] or (regroup and step > span[1])):
            cur.on_message(msg)  # this cycle, also once its last step is behind us (and after, given up:
            return None          # a teammate hands over from home what it holds, at its own step)
        if cur is None or (step < next_start and not (span is None and awaited_plan(msg, cycle))):
            self.ack_finished(msg)
            return None
        if span is not None and step > span[1]:
            return None  # a later cycle: not acknowledged, its sender re-sends
        cur.on_message(msg)
        return step if span is None else None

    def heard(self, msg: Message) -> None:
        """``msg`` arrived: note when, if a teammate needs it acknowledged (the host lingers for those)."""
        if isinstance(msg, (PlanMessage, InfoMessage)):
            self.last_message_at = time.monotonic()

    def ack_finished(self, msg: Message) -> None:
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

    def checkpoint_part(self) -> dict[str, Any]:
        """The couriers' part of the checkpoint: the next sequence number, the current ledger, the re-sends."""
        return {
            "seq": self.factory.next_seq if self.factory is not None else self.seq,
            "ledger": self.current.ledger.snapshot() if self.current is not None else None,
            "resent": self.resends(),
        }

    def take_back(self, data: dict[str, Any]) -> None:
        """Take the numbering back from a checkpoint, past :data:`RESTART_SEQ_GAP` (the courier: :meth:`resume`)."""
        self.seq = int(data["seq"]) + RESTART_SEQ_GAP
        self.resent_before = int(data.get("resent", 0))

    def resume(self, store: InformationStore, ledger: dict[str, Any] | None) -> Courier:
        """After a restart: the current cycle's courier again, over its restored ``store`` and ``ledger``."""
        from executive.comm.ledger import Ledger

        self.current = self._courier(store, Ledger.from_snapshot(ledger or {}))
        self.factory = self.current.factory
        return self.current
