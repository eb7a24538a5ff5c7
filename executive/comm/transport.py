"""How messages get from one robot to another: the :class:`Transport` interface and an in-memory network.

A transport belongs to one robot. It encodes what it sends, and decodes what
arrives (bytes that do not decode are counted in ``stats.decode_errors``, logged
with the reason and dropped). A received message is handed to the callback set
with :meth:`Transport.on_receive` if there is one, otherwise it waits in a queue
for :meth:`Transport.recv`.

:class:`InMemoryNetwork` connects many robots in one process for tests, with
optional faults drawn from a seeded RNG (random delay, loss, duplication) and a
``reach(sender, receiver)`` filter standing in for the radio's range.

Delivery is deterministic by default: :meth:`InMemoryNetwork.send` only queues a
message with its due time (send time plus the drawn delay, on the network's clock),
and nothing arrives until somebody calls :meth:`InMemoryNetwork.deliver_due`. A
test that owns a :class:`VirtualClock` thus decides exactly when time passes and
gets the same run for the same seed. :meth:`InMemoryNetwork.start` instead runs a
background thread that delivers each message when its due time comes on a real
clock, for tests of blocking code (robots in threads).
"""

from __future__ import annotations

import heapq
import itertools
import logging
import queue
import random
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

from cavex.errors import DecodeError, TransportError
from executive.comm.messages import BROADCAST, Message, decode, encode

__all__ = [
    "Clock",
    "Faults",
    "InMemoryNetwork",
    "InMemoryTransport",
    "NetworkStats",
    "Transport",
    "TransportStats",
    "VirtualClock",
]

log = logging.getLogger(__name__)

Clock = Callable[[], float]
"""Seconds on some monotonic scale (``time.monotonic`` or a :class:`VirtualClock`)."""

Callback = Callable[[Message], None]


class VirtualClock:
    """A clock that moves only when told to, so tests control time exactly.

    Parameters
    ----------
    start
        the time it shows at first, in seconds.
    """

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self._lock = threading.Lock()

    def __call__(self) -> float:
        return self._now

    @property
    def now(self) -> float:
        """The time it shows."""
        return self._now

    def advance(self, seconds: float) -> float:
        """Move forward by ``seconds`` (>= 0) and return the new time."""
        if seconds < 0:
            raise ValueError(f"a clock cannot go back ({seconds} s)")
        with self._lock:
            self._now += seconds
            return self._now


@dataclass
class TransportStats:
    """What one robot's transport has seen."""

    sent: int = 0
    received: int = 0
    decode_errors: int = 0
    not_for_me: int = 0
    other_mission: int = 0
    callback_errors: int = 0


class Transport(ABC):
    """One robot's end of the radio.

    Subclasses implement :meth:`_send_bytes` and call :meth:`_receive_bytes` with
    whatever arrives; this base decodes, filters and dispatches it.

    Parameters
    ----------
    robot
        the id of the robot this transport belongs to; messages addressed to
        another robot (not broadcast) are dropped, as are its own broadcasts.
    mission
        if given, messages of any other mission are dropped.
    """

    def __init__(self, robot: str, mission: str | None = None) -> None:
        self.robot = robot
        self.mission = mission
        self.stats = TransportStats()
        self._inbox: queue.Queue[Message] = queue.Queue()
        self._callback: Callback | None = None
        self.observer: Callback | None = None
        """Sees every accepted message before it is handed on (a robot process logs what it received with it)."""
        self._closed = False
        self._lock = threading.Lock()

    # ------------------------------------------------------------- sending
    def send(self, msg: Message) -> None:
        """Encode ``msg`` and put it on the air; delivery is not guaranteed.

        Raises
        ------
        TransportError
            if the transport is closed, ``msg`` is not this robot's, or it cannot be encoded.
        """
        if self._closed:
            raise TransportError(f"transport of {self.robot!r} is closed; cannot send {msg.kind} #{msg.seq}")
        if msg.sender != self.robot:
            raise TransportError(f"transport of {self.robot!r} cannot send a message from {msg.sender!r}")
        data = encode(msg)
        self._send_bytes(msg.receiver, data)
        with self._lock:
            self.stats.sent += 1

    @abstractmethod
    def _send_bytes(self, receiver: str, data: bytes) -> None:
        """Put encoded bytes on the air for ``receiver`` (a robot id or ``"*"``)."""

    # -------------------------------------------------------------- rounds
    holds_rounds = False
    """Whether :meth:`swap_round` reaches the radio's rounds of in-field swaps (:mod:`sim.rounds`)."""

    def swap_round(self, step: int, peers: dict[str, int], swap: dict[str, Any]) -> list[dict[str, Any]]:
        """Post this robot's swap for ``step`` to the radio's round; returns the swaps heard there.

        Only a transport that :attr:`holds_rounds` can; an explorer on any
        other walks without swaps.
        """
        raise TransportError(f"transport of {self.robot!r} holds no rounds of swaps")

    def leave_rounds(self, step: int) -> None:
        """This robot's walk has ended: no round waits for it from ``step`` on."""
        raise TransportError(f"transport of {self.robot!r} holds no rounds of swaps")

    # ----------------------------------------------------------- receiving
    def on_receive(self, callback: Callback | None) -> None:
        """Hand every later message to ``callback`` instead of the queue (``None``: back to the queue).

        The callback runs on the thread that delivers (for the in-memory network:
        the caller of ``deliver_due`` or its delivery thread); keep it short. An
        exception it raises is logged and counted in ``stats.callback_errors``.
        Messages already queued stay queued.
        """
        self._callback = callback

    def recv(self, timeout: float | None = 0.0) -> Message | None:
        """The next queued message, waiting at most ``timeout`` seconds (``None``: forever); ``None`` if none."""
        try:
            if timeout is not None and timeout <= 0:
                return self._inbox.get_nowait()
            return self._inbox.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self) -> list[Message]:
        """Every message queued now, oldest first, without waiting."""
        out: list[Message] = []
        while (msg := self.recv(0.0)) is not None:
            out.append(msg)
        return out

    def _receive_bytes(self, data: bytes) -> None:
        """Decode bytes that arrived and dispatch the message (or count and drop them)."""
        if self._closed:
            return
        try:
            msg = decode(data)
        except DecodeError as exc:
            with self._lock:
                self.stats.decode_errors += 1
            log.warning("%s dropped %d undecodable bytes: %s", self.robot, len(data), exc)
            return
        if msg.receiver not in (self.robot, BROADCAST) or msg.sender == self.robot:
            with self._lock:
                self.stats.not_for_me += 1
            return
        if self.mission is not None and msg.mission != self.mission:
            with self._lock:
                self.stats.other_mission += 1
            log.info("%s dropped a message of mission %r (this is %r)", self.robot, msg.mission, self.mission)
            return
        with self._lock:
            self.stats.received += 1
        self._deliver(msg)

    def _deliver(self, msg: Message) -> None:
        """Hand an accepted message to the callback, or queue it for :meth:`recv` when there is none.

        An exception of the callback is logged and counted in ``stats.callback_errors``.
        """
        observer = self.observer
        if observer is not None:
            try:
                observer(msg)
            except Exception:  # an observer only watches: it must not stop the delivery
                log.exception("%s: receive observer failed on %s #%d from %s", self.robot, msg.kind, msg.seq, msg.sender)
        callback = self._callback
        if callback is None:
            self._inbox.put(msg)
            return
        try:
            callback(msg)
        except Exception:  # a bad handler must not take the radio down with it
            with self._lock:
                self.stats.callback_errors += 1
            log.exception("%s: receive callback failed on %s #%d from %s", self.robot, msg.kind, msg.seq, msg.sender)

    # ------------------------------------------------------------ lifetime
    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def close(self) -> None:
        """Stop sending and receiving; idempotent."""
        self._closed = True

    def __enter__(self) -> Transport:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


@dataclass(frozen=True)
class Faults:
    """What the in-memory radio does to each message copy.

    Parameters
    ----------
    delay_min, delay_max
        each copy arrives after a uniform random delay in this range (seconds).
    loss
        probability that a copy is lost.
    duplicate
        probability that a message is carried twice; each of the two copies then
        has its own delay and may be lost on its own.
    """

    delay_min: float = 0.0
    delay_max: float = 0.0
    loss: float = 0.0
    duplicate: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.delay_min <= self.delay_max:
            raise ValueError(f"need 0 <= delay_min <= delay_max, got {self.delay_min} and {self.delay_max}")
        for name in ("loss", "duplicate"):
            p = getattr(self, name)
            if not 0 <= p <= 1:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p}")


@dataclass
class NetworkStats:
    """What happened to the copies the in-memory network carried."""

    sent: int = 0
    delivered: int = 0
    lost: int = 0
    duplicated: int = 0
    unreachable: int = 0
    undeliverable: int = 0
    injected: int = 0


@dataclass(order=True)
class _InFlight:
    due: float
    order: int
    receiver: str = field(compare=False)
    data: bytes = field(compare=False)


class InMemoryNetwork:
    """Many robots' radios in one process, with seeded faults.

    Parameters
    ----------
    faults
        delay, loss and duplication of each copy (default: none of them).
    seed
        seed of the RNG that draws the faults; same seed and same sends, same run.
    reach
        ``reach(sender, receiver)``: whether a copy can get through at all
        (checked when it is sent); default: always.
    clock
        the time used for due times (default ``time.monotonic``); pass a
        :class:`VirtualClock` for deterministic tests.

    Messages arrive only through :meth:`deliver_due` (or the thread of
    :meth:`start`); see the module docstring.
    """

    def __init__(
        self,
        faults: Faults | None = None,
        *,
        seed: int = 0,
        reach: Callable[[str, str], bool] | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.faults = faults or Faults()
        self.reach = reach
        self.clock = clock
        self.stats = NetworkStats()
        self._rng = random.Random(seed)
        self._order = itertools.count()
        self._heap: list[_InFlight] = []
        self._robots: dict[str, InMemoryTransport] = {}
        self._cond = threading.Condition(threading.RLock())
        self._thread: threading.Thread | None = None
        self._stopping = False

    # ------------------------------------------------------------ members
    def attach(self, robot: str, mission: str | None = None,
               kind: Callable[[InMemoryNetwork, str, str | None], InMemoryTransport] | None = None) -> InMemoryTransport:
        """A new transport for ``robot`` on this network (made by ``kind``, default :class:`InMemoryTransport`).

        Raises
        ------
        TransportError
            if ``robot`` already has an open transport here.
        """
        with self._cond:
            old = self._robots.get(robot)
            if old is not None and not old.closed:
                raise TransportError(f"robot {robot!r} is already attached to this network")
            transport = (kind or InMemoryTransport)(self, robot, mission)
            self._robots[robot] = transport
            return transport

    @property
    def robots(self) -> list[str]:
        """Ids of the robots with an open transport."""
        with self._cond:
            return sorted(r for r, t in self._robots.items() if not t.closed)

    # ----------------------------------------------------------- carrying
    def _carry(self, sender: str, receiver: str, data: bytes) -> None:
        """Queue the copies of one message, drawing delay, loss and duplication."""
        with self._cond:
            now = self.clock()
            if receiver == BROADCAST:
                targets = [r for r, t in self._robots.items() if r != sender and not t.closed]
            else:
                targets = [receiver]
            self.stats.sent += 1
            f = self.faults
            for target in targets:
                if self.reach is not None and not self.reach(sender, target):
                    self.stats.unreachable += 1
                    continue
                copies = 1
                if f.duplicate and self._rng.random() < f.duplicate:
                    copies = 2
                    self.stats.duplicated += 1
                for _ in range(copies):
                    if f.loss and self._rng.random() < f.loss:
                        self.stats.lost += 1
                        continue
                    delay = self._rng.uniform(f.delay_min, f.delay_max) if f.delay_max > 0 else 0.0
                    heapq.heappush(self._heap, _InFlight(now + delay, next(self._order), target, data))
            self._cond.notify_all()

    def inject(self, receiver: str, data: bytes, delay: float = 0.0) -> None:
        """Queue raw bytes for ``receiver`` (no faults, no reach check): for testing decoding."""
        with self._cond:
            self.stats.injected += 1
            heapq.heappush(self._heap, _InFlight(self.clock() + delay, next(self._order), receiver, bytes(data)))
            self._cond.notify_all()

    @property
    def in_flight(self) -> int:
        """How many copies are queued and not yet delivered."""
        with self._cond:
            return len(self._heap)

    def next_due(self) -> float | None:
        """When the earliest queued copy is due (``None`` if nothing is queued)."""
        with self._cond:
            return self._heap[0].due if self._heap else None

    def deliver_due(self, now: float | None = None) -> int:
        """Deliver every copy due at ``now`` (default: the network's clock), earliest first.

        Receivers' callbacks run on the calling thread, outside the network's lock,
        so they may send. Copies sent by those callbacks are delivered in this call
        only if their own due time has already come. Returns how many were delivered.
        """
        if now is None:
            now = self.clock()
        delivered = 0
        while True:
            with self._cond:
                if not self._heap or self._heap[0].due > now:
                    return delivered
                item = heapq.heappop(self._heap)
                transport = self._robots.get(item.receiver)
                if transport is None or transport.closed:
                    self.stats.undeliverable += 1
                    continue
                self.stats.delivered += 1
            transport._receive_bytes(item.data)
            delivered += 1

    def flush(self) -> int:
        """Deliver every queued copy now, whatever its due time (and those that sends trigger)."""
        total = 0
        while True:
            due = self.next_due()
            if due is None:
                return total
            total += self.deliver_due(due)

    # ----------------------------------------------------------- threading
    def start(self) -> InMemoryNetwork:
        """Deliver on a background thread from now on, each copy at its due time on the clock."""
        with self._cond:
            if self._thread is not None:
                return self
            self._stopping = False
            self._thread = threading.Thread(target=self._run, name="in-memory-network", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        while True:
            with self._cond:
                if self._stopping:
                    return
                due = self._heap[0].due if self._heap else None
                wait = None if due is None else due - self.clock()
                if wait is None or wait > 0:
                    self._cond.wait(timeout=None if wait is None else min(wait, 0.05))
                    continue
            self.deliver_due()

    def close(self) -> None:
        """Stop the delivery thread (if any) and close every transport; queued copies are dropped."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
            thread, self._thread = self._thread, None
            transports = list(self._robots.values())
            self._heap.clear()
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        for t in transports:
            t.close()

    def __enter__(self) -> InMemoryNetwork:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class InMemoryTransport(Transport):
    """One robot's transport on an :class:`InMemoryNetwork` (made by :meth:`InMemoryNetwork.attach`)."""

    def __init__(self, network: InMemoryNetwork, robot: str, mission: str | None = None) -> None:
        super().__init__(robot, mission)
        self.network = network

    def _send_bytes(self, receiver: str, data: bytes) -> None:
        self.network._carry(self.robot, receiver, data)
