"""The simulated radio medium: forwards a message only between robots in range at the step it was sent.

Every robot transport publishes on ``cavex/<m>/tx/<sender>/<receiver>``; the
:class:`Radio` subscribes to ``cavex/<m>/tx/**``, decodes each message and, for
each receiver (every other known robot for a broadcast), decides:

1. ``undecodable``: the bytes are not a ``cavex-msg/1`` message, or its
   envelope contradicts its key (sender, receiver, mission): dropped.
2. ``unknown_robot``: the sender or the receiver has no recorded position.
3. ``out_of_range``: at the message's ``step`` the two robots are neither at
   the same location nor joined by a communication arc of the world from the
   sender's location to the receiver's (a ``oneway`` edge carries only u -> v).
   Under the world's ``tunnel`` radio (:mod:`sim.radio_model`) instead: the
   model gives the pair no link at all (visibility cost above
   ``comms_cost_max``, or farther than ``max_range``).
4. ``outage``: a scheduled outage of the sender, the receiver or their link covers it.
5. Under ``tunnel`` only: ``capacity``, the sender sent (or the receiver
   received) more than ``capacity`` bits within the last window
   (``capacity_window`` seconds of radio time: one simulated second); and
   ``fading``, the model's drop draw for this message's size in bytes at a
   received power with a drawn shadowing. Both draws of a copy come from a
   generator seeded with the radio's ``seed``, the sender, the receiver, the
   message's kind and sequence number and how many times this radio has seen
   that message, so the same messages meet the same fate whatever order
   threads bring them in.
6. ``loss``: the seeded RNG drew a loss for this copy (after duplication).
7. ``in_range``: forwarded on ``cavex/<m>/rx/<receiver>`` (after the drawn delay).

Positions come from a :class:`~sim.positions.PositionHistory` (step ->
location per robot). When the radio runs inside the world process (the normal
case, :class:`sim.world_service.WorldService`) it reads the world's own history
under the world's lock, so there is one authority for positions. A standalone
radio follows the world's ``cavex/<m>/pos/*`` reports instead.

**The step rule.** A message is judged at the positions of the step it carries
(``step``), for both ends: a message stamped with the step before a move is
judged at the old location even when it reaches the radio after the move. The
world records a move when it starts, so the step-indexed history never
depends on how long moves take. If the receiver has no record for that step
yet, it is judged at its most recent recorded step not after it (see
:mod:`sim.positions`). A message without a ``step`` is judged at the latest
positions.

Each decision is written as one JSON line (``log_path``) with its reason, and
counted in :attr:`Radio.stats`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import random
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import zenoh

from cavex.errors import DecodeError
from executive.comm.keys import MissionKeys
from executive.comm.messages import BROADCAST, decode
from executive.comm.zenoh_config import zenoh_message
from planner.network import Network
from sim.positions import PositionHistory, PositionReport
from sim.radio_faults import LinkFaults, LinkRule, Outage, RadioFaults, load_faults
from sim.radio_model import Link, TunnelRadio, link_drop, pair_links
from sim.timers import Timers

__all__ = [
    "REASONS",
    "Decision",
    "LinkFaults",
    "LinkRule",
    "Outage",
    "Radio",
    "RadioFaults",
    "RadioStats",
    "in_range",
    "load_faults",
]

log = logging.getLogger(__name__)

REASONS = ("in_range", "out_of_range", "loss", "outage", "unknown_robot", "undecodable", "fading", "capacity")
"""Every reason a decision can give; only ``in_range`` forwards."""

def in_range(network: Network, sender_at: str, receiver_at: str) -> bool:
    """Whether a robot at ``sender_at`` reaches one at ``receiver_at``: same place or a communication arc."""
    return sender_at == receiver_at or network.communication.has_edge(sender_at, receiver_at)


_COMPACT = json.JSONEncoder(separators=(",", ":"))
"""``json.dumps(..., separators=(",", ":"))``, built once (``json.dumps`` with options builds one per call)."""


@dataclass
class Decision:
    """What the radio did with one copy of one message (one line of its log)."""

    t: float
    decision: Literal["forward", "drop"]
    reason: str
    sender: str | None
    receiver: str | None
    seq: int | None = None
    kind: str | None = None
    step: int | None = None
    sender_at: str | None = None
    receiver_at: str | None = None
    delay: float = 0.0
    copy: int = 1
    detail: str = ""
    time: float | None = None
    """Epoch seconds of the judgement: the clock every cavex log shares (``t`` counts from the radio's start)."""
    label: str | None = None
    """The information label the message carries (``m`` for a plan), for whoever replays the log."""

    def to_json(self) -> str:
        """The decision as one compact JSON line (without the newline)."""
        return _COMPACT.encode({k: v for k, v in vars(self).items() if v is not None and v != ""})


@dataclass
class RadioStats:
    """Counters of the radio medium (``received`` counts a message once all its decisions are logged)."""

    received: int = 0
    forwarded: int = 0
    dropped: int = 0
    duplicated: int = 0
    delayed: int = 0
    reasons: Counter[str] = field(default_factory=Counter)
    publish_errors: int = 0
    dropped_at_close: int = 0

    def snapshot(self) -> dict[str, object]:
        """A plain-data copy (for printing or JSON)."""
        out = asdict(self)
        out["reasons"] = dict(self.reasons)
        return out


class Radio:
    """The radio medium of one mission, on a Zenoh session (usually the world process's).

    Parameters
    ----------
    session
        an open Zenoh session (a client of the hub); the radio never closes it.
    mission
        the mission id (key prefix).
    network
        the world's network: its communication arcs decide who reaches whom.
    positions
        the step-indexed positions to judge against; pass the world's history
        to read the one authority directly. Default: a new history that
        follows the world's ``pos`` reports.
    faults
        fault injection (default: a perfect radio).
    log_path
        a JSON-lines file to append every decision to (default: no file).
    follow_positions
        subscribe to ``cavex/<m>/pos/*`` and record the reports (default: only
        when no ``positions`` are given).
    publish_events
        also publish each decision on ``cavex/<m>/events/radio`` (for monitors: dropped
        rather than waited for when the network is congested).
    clock
        seconds on a monotonic scale, for delays and outage windows.
    keep
        how many recent decisions :attr:`recent` keeps in memory.
    tunnel
        the world's ``tunnel`` radio model; None (the default) judges range
        by the network's communication arcs (the ``range`` model).
    base
        the world's base location (its joints cost 1 under ``tunnel``).
    seed
        seeds the ``tunnel`` model's draws (the scenario's seed).
    capacity_window
        seconds of radio time over which ``capacity`` is counted (one
        simulated second: the world's time scale); 0 counts nothing.
    express
        put each forwarded copy on the wire at once instead of letting Zenoh
        batch it. Off by default: on loopback an idle link sends a batch at
        once anyway (same latency, about 126 µs per hop either way), while an
        express put costs 20-50 µs of CPU against about 2 µs, which matters
        when a whole team sends in the same instant.
    """

    def __init__(
        self,
        session: zenoh.Session,
        mission: str,
        network: Network,
        *,
        positions: PositionHistory | None = None,
        faults: RadioFaults | None = None,
        log_path: str | Path | None = None,
        follow_positions: bool | None = None,
        publish_events: bool = False,
        clock: Callable[[], float] = time.monotonic,
        keep: int = 10_000,
        express: bool = False,
        tunnel: TunnelRadio | None = None,
        base: str | None = None,
        seed: int = 0,
        capacity_window: float = 1.0,
    ) -> None:
        self.session = session
        self.mission = mission
        self.keys = MissionKeys(mission)
        self.network = network
        self.positions = positions if positions is not None else PositionHistory()
        self.faults = faults if faults is not None else RadioFaults()
        self.publish_events = publish_events
        self.express = express
        self.clock = clock
        self.stats = RadioStats()
        self.recent: deque[Decision] = deque(maxlen=keep)
        self._rng = random.Random(self.faults.seed)
        self.tunnel = tunnel
        self.seed = seed
        self.capacity_window = capacity_window
        self._links: dict[frozenset[str], Link] = (
            {frozenset(pair): lk for pair, lk in pair_links(network, tunnel, base).items()} if tunnel is not None else {}
        )
        self._attempts: Counter[tuple[str, str, str, int]] = Counter()
        self._sent: dict[str, deque[tuple[float, int]]] = {}
        self._received: dict[str, deque[tuple[float, int]]] = {}
        self._link_cache: dict[tuple[str, str], LinkFaults] = {}
        self._rx_pubs: dict[str, zenoh.Publisher] = {}
        self._lock = threading.Lock()
        self._log_lock = threading.Lock()
        self._timers = Timers(f"radio-delays-{mission}", clock)
        self._closed = False
        self._log: IO[str] | None = None
        if log_path is not None:
            path = Path(log_path)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._log = path.open("a", encoding="utf-8", buffering=1)
        self._t0 = clock()
        self._pos_sub: zenoh.Subscriber[None] | None = None  # callback subscribers
        self._tx_sub: zenoh.Subscriber[None] | None = None
        try:
            if follow_positions if follow_positions is not None else positions is None:
                self._pos_sub = session.declare_subscriber(self.keys.pos("*"), self._on_position)
            # On Zenoh's own network thread (not a Python thread of its own): one thread hand-over less
            # per message; the judging is short and never waits for anything but the locks.
            self._tx_sub = session.declare_subscriber(
                self.keys.tx_all, zenoh.handlers.Callback(self._on_tx, indirect=False)
            )
        except BaseException:
            self.close()
            raise

    # --------------------------------------------------------- Zenoh threads
    def _on_position(self, sample: zenoh.Sample) -> None:
        try:
            report = PositionReport.model_validate_json(sample.payload.to_bytes())
            self.positions.apply(report)
        except ValueError as exc:  # a malformed or stale report: positions only move forward
            log.warning("radio ignored a position report on %s: %s", sample.key_expr, exc)

    def _on_tx(self, sample: zenoh.Sample) -> None:
        if self._closed or sample.kind != zenoh.SampleKind.PUT:
            return
        try:
            self.handle(str(sample.key_expr), sample.payload.to_bytes())
        except Exception:  # never let one message take the medium down
            log.exception("radio failed on a message on %s", sample.key_expr)

    # -------------------------------------------------------------- judging
    def handle(self, key: str, data: bytes) -> list[Decision]:
        """Judge one message published on ``key`` and forward or drop each copy; returns the decisions."""
        now = self.clock()
        seconds = now - self._t0
        wall = round(time.time(), 4)
        decisions: list[Decision] = []
        parsed = self.keys.parse_tx(key)
        key_sender, key_receiver = parsed if parsed is not None else (None, None)
        try:
            if parsed is None:
                raise DecodeError(f"key {key!r} is not a tx key of mission {self.mission!r}")
            msg = decode(data)
            if msg.sender != key_sender or msg.receiver != key_receiver or msg.mission != self.mission:
                problems = [
                    f"{name} {got!r} but the key says {want!r}"
                    for name, got, want in (
                        ("sender", msg.sender, key_sender),
                        ("receiver", msg.receiver, key_receiver),
                        ("mission", msg.mission, self.mission),
                    )
                    if got != want
                ]
                raise DecodeError("message envelope disagrees with its key: " + "; ".join(problems))
        except DecodeError as exc:
            decisions.append(Decision(seconds, "drop", "undecodable", key_sender, key_receiver, detail=str(exc), time=wall))
            self._finish(decisions, [])
            return decisions

        forwards: list[tuple[float, str]] = []
        label = getattr(msg, "label", None)

        def note(verdict: Literal["forward", "drop"], reason: str, receiver: str, **extra: Any) -> None:
            decisions.append(
                Decision(seconds, verdict, reason, msg.sender, receiver, msg.seq, msg.kind, msg.step, **extra,
                         time=wall, label=label)
            )

        with self.positions.lock:
            sender_at = self.positions.at(msg.sender, msg.step)
            targets = [r for r in self.positions.robots() if r != msg.sender] if msg.receiver == BROADCAST else [msg.receiver]
            located = [(r, self.positions.at(r, msg.step)) for r in targets]
        if sender_at is None:
            note("drop", "unknown_robot", msg.receiver, detail=f"sender {msg.sender!r} has no position")
            located = []
        over_capacity = self.tunnel is not None and located and not self._within_capacity(self._sent, msg.sender, now, len(data))
        for receiver, receiver_at in located:
            where = {"sender_at": sender_at, "receiver_at": receiver_at}
            if receiver_at is None:
                note("drop", "unknown_robot", receiver, **where, detail=f"receiver {receiver!r} has no position")
            elif not self._reaches(sender_at, receiver_at):  # type: ignore[arg-type]
                note("drop", "out_of_range", receiver, **where)
            elif (outage := self._outage(msg.sender, receiver, seconds, msg.step)) is not None:
                what = f"robot {outage.robot}" if outage.robot else "link " + "-".join(outage.link or ())
                note("drop", "outage", receiver, **where, detail=f"{what} out {outage.window()}")
            elif over_capacity:
                note("drop", "capacity", receiver, **where, detail=f"sender {msg.sender} over {self.tunnel.capacity:g} bit/s")  # type: ignore[union-attr]
            elif (fade := self._fading(msg.sender, receiver, msg.kind, msg.seq, sender_at, receiver_at, len(data))):  # type: ignore[arg-type]
                note("drop", "fading", receiver, **where, detail=fade)
            elif self.tunnel is not None and not self._within_capacity(self._received, receiver, now, len(data)):
                note("drop", "capacity", receiver, **where, detail=f"receiver {receiver} over {self.tunnel.capacity:g} bit/s")
            else:
                self._copies(msg.sender, receiver, where, note, forwards)
        self._finish(decisions, forwards, data)
        return decisions

    def _reaches(self, sender_at: str, receiver_at: str) -> bool:
        """Whether the radio model links the two locations at all."""
        if self.tunnel is None:
            return in_range(self.network, sender_at, receiver_at)
        return sender_at == receiver_at or frozenset((sender_at, receiver_at)) in self._links

    def _fading(self, sender: str, receiver: str, kind: str, seq: int, sender_at: str, receiver_at: str, nbytes: int) -> str:
        """Under ``tunnel``: why the model's draw loses this copy (``""``: it arrives)."""
        if self.tunnel is None or sender_at == receiver_at:
            return ""
        lk = self._links[frozenset((sender_at, receiver_at))]
        with self._lock:
            key = (sender, receiver, kind, seq)
            self._attempts[key] += 1
            attempt = self._attempts[key]
        draw = random.Random(f"{self.seed}/{sender}/{receiver}/{kind}/{seq}/{attempt}")
        shadow = draw.gauss(0.0, math.sqrt(self.tunnel.sigma)) if self.tunnel.sigma > 0 else 0.0
        p = link_drop(self.tunnel, lk, nbytes, shadow)
        if draw.random() < p:
            return f"drop probability {p:.3g} for {nbytes} bytes at shadowing {shadow:+.2f} dB (attempt {attempt})"
        return ""

    def _within_capacity(self, book: dict[str, deque[tuple[float, int]]], robot: str, now: float, nbytes: int) -> bool:
        """Count ``nbytes`` for ``robot`` in its window unless that would pass the capacity (then False)."""
        assert self.tunnel is not None
        if self.capacity_window <= 0:
            return True
        with self._lock:
            window = book.setdefault(robot, deque())
            while window and window[0][0] < now - self.capacity_window:
                window.popleft()
            used = sum(n for _, n in window)
            if (used + nbytes) * 8 > self.tunnel.capacity:  # bits per simulated second, the window being one
                return False
            window.append((now, nbytes))
            return True

    def out(self, sender: str, receiver: str, step: int | None) -> bool:
        """Whether a scheduled outage cuts ``sender`` off from ``receiver`` now, at mission step ``step``."""
        return self._outage(sender, receiver, self.clock() - self._t0, step) is not None

    def _outage(self, sender: str, receiver: str, seconds: float, step: int | None) -> Outage | None:
        return self.faults.outage(sender, receiver, seconds, step) if self.faults.outages else None

    def _link(self, sender: str, receiver: str) -> LinkFaults:
        link = self._link_cache.get((sender, receiver))
        if link is None:
            link = self._link_cache[(sender, receiver)] = self.faults.for_link(sender, receiver)
        return link

    def _copies(
        self,
        sender: str,
        receiver: str,
        where: dict[str, Any],
        note: Callable[..., None],
        forwards: list[tuple[float, str]],
    ) -> None:
        """Draw duplication, loss and delay for the copies of one in-range message (in this order)."""
        f = self._link(sender, receiver)
        if f.perfect:
            note("forward", "in_range", receiver, **where)
            forwards.append((0.0, receiver))
            return
        with self._lock:
            copies = 2 if f.duplicate and self._rng.random() < f.duplicate else 1
            if copies == 2:
                self.stats.duplicated += 1
            for copy in range(1, copies + 1):
                if f.loss and self._rng.random() < f.loss:
                    note("drop", "loss", receiver, **where, copy=copy)
                    continue
                delay = f.delay + (self._rng.uniform(0.0, f.jitter) if f.jitter else 0.0)
                if f.reorder and self._rng.random() < f.reorder:
                    delay += f.reorder_delay
                note("forward", "in_range", receiver, **where, delay=round(delay, 6), copy=copy)
                forwards.append((delay, receiver))

    def _finish(self, decisions: list[Decision], forwards: list[tuple[float, str]], data: bytes = b"") -> None:
        """Count the decisions, put (or schedule) the forwarded copies, then log the decisions.

        The copies go out before the log lines are written and the events
        published: a message waits for its verdict, not for the radio's
        bookkeeping (the log keeps the order of the decisions).
        """
        with self._lock:
            for d in decisions:
                self.stats.reasons[d.reason] += 1
                if d.decision == "forward":
                    self.stats.forwarded += 1
                else:
                    self.stats.dropped += 1
                self.recent.append(d)
        for delay, receiver in forwards:
            if delay <= 0:
                self._put(receiver, data)
            else:
                self._schedule(delay, receiver, data)
        if self._log is not None:
            lines = "".join(d.to_json() + "\n" for d in decisions)
            with self._log_lock:
                if self._log is not None:
                    self._log.write(lines)
        if self.publish_events:
            for d in decisions:
                self._publish_event(d.to_json().encode("utf-8"))
        with self._lock:
            self.stats.received += 1

    # ------------------------------------------------------------ delivery
    def _rx_publisher(self, receiver: str) -> zenoh.Publisher:
        """The publisher of ``cavex/<m>/rx/<receiver>``, declared on first use (its route is resolved once)."""
        pub = self._rx_pubs.get(receiver)
        if pub is None:
            with self._lock:
                pub = self._rx_pubs.get(receiver)
                if pub is None:
                    pub = self.session.declare_publisher(
                        self.keys.rx(receiver), congestion_control=zenoh.CongestionControl.BLOCK, express=self.express
                    )
                    self._rx_pubs[receiver] = pub
        return pub

    def _put(self, receiver: str, data: bytes) -> None:
        """Deliver one copy to ``receiver``; a failure is counted and logged, never raised."""
        try:
            self._rx_publisher(receiver).put(data)
        except zenoh.ZError as exc:
            with self._lock:
                self.stats.publish_errors += 1
            if not self._closed:
                log.warning("radio could not put on %s: %s", self.keys.rx(receiver), zenoh_message(exc))

    def _publish_event(self, data: bytes) -> None:
        try:
            self.session.put(
                self.keys.events("radio"), data, congestion_control=zenoh.CongestionControl.DROP, express=self.express
            )
        except zenoh.ZError as exc:
            with self._lock:
                self.stats.publish_errors += 1
            if not self._closed:
                log.warning("radio could not publish an event: %s", zenoh_message(exc))

    def _schedule(self, delay: float, receiver: str, data: bytes) -> None:
        if self._timers.call_later(delay, lambda: self._put(receiver, data)):
            with self._lock:
                self.stats.delayed += 1

    @property
    def in_flight(self) -> int:
        """Delayed copies not yet put."""
        return len(self._timers)

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop listening, drop the delayed copies, close the log; idempotent. The session stays open."""
        if self._closed:
            return
        self._closed = True
        for sub in (self._tx_sub, self._pos_sub):
            if sub is not None:
                with contextlib.suppress(zenoh.ZError):
                    sub.undeclare()
        self._tx_sub = self._pos_sub = None
        dropped = self._timers.close()
        with self._lock:
            self.stats.dropped_at_close += dropped
            publishers, self._rx_pubs = list(self._rx_pubs.values()), {}
        for pub in publishers:
            with contextlib.suppress(zenoh.ZError):
                pub.undeclare()
        with self._log_lock:
            if self._log is not None:
                self._log.close()
                self._log = None

    def __enter__(self) -> Radio:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
