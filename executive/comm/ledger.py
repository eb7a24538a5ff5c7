"""What one robot remembers of the messages it received, and how it receives one: stored once, then acknowledged.

:class:`Ledger` is the memory (``(sender, seq)`` applied, what arrived for which step) that every
exchange of a robot shares; :func:`accept` applies an information message once and acknowledges it
(after ``persist``, a checkpoint write); :class:`ExchangeStats` counts what happened.
See :mod:`executive.comm.protocol` for the exchange these serve.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields

from cavex.errors import CavexError, InvalidInput, TransportError
from executive.comm.messages import InfoMessage, Message, MessageFactory, PlanMessage
from executive.comm.store import InformationStore
from executive.comm.transport import Transport

__all__ = ["ExchangeStats", "Ledger", "accept", "transmit"]

log = logging.getLogger("executive.comm.protocol")  # the exchange's log, as before the split

@dataclass
class ExchangeStats:
    """Counts of what an exchange did; add two with ``+``."""

    sent: int = 0
    resends: int = 0
    acks_sent: int = 0
    acks_received: int = 0
    received: int = 0
    duplicates: int = 0
    already_held: int = 0
    other_step: int = 0
    stale_acks: int = 0
    rejected: int = 0
    ignored: int = 0
    send_errors: int = 0

    def __add__(self, other: ExchangeStats) -> ExchangeStats:
        return ExchangeStats(**{f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)})


class Ledger:
    """What one robot remembers of received messages across steps.

    ``seen``: the ``(sender, seq)`` of every information message applied, to apply
    each once; ``arrivals``: ``(step, sender, label)`` of each, so an exchange knows
    what came early. Share one ledger between all exchanges of a robot.
    """

    def __init__(self) -> None:
        self.seen: set[tuple[str, int]] = set()
        self.arrivals: set[tuple[int | None, str, str]] = set()
        self._lock = threading.Lock()
        self.on_first: Callable[[str, int], None] | None = None
        """Called with ``(sender, seq)`` whenever a message is accepted (stored, and saved, the first time): for event logs."""

    def first_time(self, sender: str, seq: int) -> bool:
        """Whether ``(sender, seq)`` is new; it is seen from now on."""
        with self._lock:
            if (sender, seq) in self.seen:
                return False
            self.seen.add((sender, seq))
        return True

    def accepted(self, sender: str, seq: int) -> None:
        """``(sender, seq)`` was applied and saved: it is accepted (:attr:`on_first`).

        Not before the checkpoint holds it: a process killed in between applies
        the re-send again after its restart, which is then its first acceptance
        (bench/chaos.py seed 13: r1 killed after it logged #17 from the base
        station, before it saved it, accepted #17 again).
        """
        if self.on_first is not None:
            self.on_first(sender, seq)

    def record(self, step: int | None, sender: str, label: str) -> None:
        """Remember that ``label`` came from ``sender`` for ``step``."""
        with self._lock:
            self.arrivals.add((step, sender, label))

    def arrived(self, step: int | None, sender: str, label: str) -> bool:
        """Whether ``label`` came from ``sender`` for ``step``."""
        with self._lock:
            return (step, sender, label) in self.arrivals

    def arrived_any(self, sender: str, label: str) -> bool:
        """Whether ``label`` came from ``sender``, for any step."""
        with self._lock:
            return any(s == sender and x == label for _t, s, x in self.arrivals)

    def forget(self, step: int | None, sender: str, seq: int, label: str) -> None:
        """Undo :meth:`first_time` and :meth:`record` of one message (its information could not be saved)."""
        with self._lock:
            self.seen.discard((sender, seq))
            self.arrivals.discard((step, sender, label))

    def snapshot(self) -> dict[str, list[list[object]]]:
        """The ledger as JSON data, for checkpoints."""
        with self._lock:
            return {
                "seen": [list(x) for x in sorted(self.seen)],
                "arrivals": [list(x) for x in sorted(self.arrivals, key=lambda a: (a[0] is not None, a[0] or 0, a[1], a[2]))],
            }

    @classmethod
    def from_snapshot(cls, data: Mapping[str, Iterable[Iterable[object]]]) -> Ledger:
        """A ledger from :meth:`snapshot` output."""
        ledger = cls()
        ledger.seen = {(str(a), int(b)) for a, b in data.get("seen", [])}  # type: ignore[call-overload]
        ledger.arrivals = {(None if t is None else int(t), str(s), str(x)) for t, s, x in data.get("arrivals", [])}  # type: ignore[call-overload]
        return ledger


def transmit(transport: Transport, msg: Message, stats: ExchangeStats) -> bool:
    """Send ``msg``; a failure is logged and counted (the re-send timer retries)."""
    try:
        transport.send(msg)
        return True
    except TransportError as exc:
        stats.send_errors += 1
        log.error("%s could not send %s #%d to %s: %s", msg.sender, msg.kind, msg.seq, msg.receiver, exc)
        return False


def accept(
    msg: PlanMessage | InfoMessage,
    store: InformationStore,
    ledger: Ledger,
    factory: MessageFactory,
    transport: Transport,
    stats: ExchangeStats,
    persist: Callable[[], None] | None = None,
) -> bool:
    """Store the information of ``msg`` once and acknowledge it; ``True`` if a new label is now held.

    ``persist`` (a checkpoint write) runs after the information is stored and
    before the acknowledgement goes out: an acknowledged message is never lost
    in a crash. When it fails, nothing is acknowledged and the message counts as
    not received, so the sender's re-send is applied again.
    """
    new = False
    if not ledger.first_time(msg.sender, msg.seq):
        stats.duplicates += 1
    else:
        try:
            new = store.add(msg.label, msg.payload, source=msg.sender, step=msg.step)
        except InvalidInput as exc:  # re-sending would not mend it: ack, log, and leave it unheld
            stats.rejected += 1
            log.error("%s rejected %s from %s (#%d): %s", store.owner, msg.label, msg.sender, msg.seq, exc)
        else:
            ledger.record(msg.step, msg.sender, msg.label)
            stats.received += 1
            if not new:
                stats.already_held += 1
            if persist is not None:
                try:
                    persist()
                except CavexError as exc:
                    ledger.forget(msg.step, msg.sender, msg.seq, msg.label)
                    log.error(
                        "%s could not save %s from %s (#%d), not acknowledged: %s",
                        store.owner,
                        msg.label,
                        msg.sender,
                        msg.seq,
                        exc,
                    )
                    return False
            ledger.accepted(msg.sender, msg.seq)
    if transmit(transport, factory.ack(msg), stats):
        stats.acks_sent += 1
    return new
