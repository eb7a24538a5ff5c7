"""The real radio of a robot process: :class:`ZenohTransport`, a :class:`~executive.transport.Transport` over Zenoh.

Robots never talk to each other directly. Every robot publishes what it sends
to the *radio medium* (:class:`sim.radio.Radio`, which lives inside the world
process), and the medium forwards each message to its receiver only if the
two robots were in radio range at the step the message was sent. All keys of
a mission live under ``cavex/<mission>/``:

====================================  ===========================  ===================================
key expression                        written by -> read by        payload
====================================  ===========================  ===================================
``cavex/<m>/tx/<sender>/<receiver>``  robot transports -> radio    ``cavex-msg/1`` bytes (BLOCK);
                                                                   ``<receiver>`` is ``~all`` for a
                                                                   broadcast
``cavex/<m>/rx/<robot>``              radio -> that robot          the bytes as sent, one put per
                                                                   receiver in range (broadcasts too)
``cavex/<m>/pos/<robot>``             world -> GUIs, a             JSON ``sim.positions.PositionReport``
                                      standalone radio
``cavex/<m>/world/move/<robot>``      queryable of the world       query ``{"to", "step"}``; the reply
                                                                   comes when the move is done
``cavex/<m>/world/sense/<robot>``     queryable of the world       reply: the neighbourhood (JSON)
``cavex/<m>/world/position/<robot>``  queryable of the world       reply: JSON ``PositionReport``
``cavex/<m>/world/info``              queryable of the world       reply: world, base, timing, robots
``cavex/<m>/events/<source>``         any process -> loggers       one JSON event (e.g. a radio
                                                                   decision, when asked to)
``cavex/<m>/alive/<robot>``           liveliness token of each     none: PUT when the token appears,
                                      transport -> world, robots   DELETE when the process is gone
====================================  ===========================  ===================================

The world places a robot at the base when its ``alive`` token appears.

Zenoh runs subscriber callbacks on its own threads. :class:`ZenohTransport`'s
receive callback runs on Zenoh's network thread itself (``indirect=False``:
no Python thread in between, one thread hand-over less per message) and only
copies the received bytes into a thread-safe queue, so it never holds that
thread up. The bytes are decoded (and counted in ``stats.decode_errors`` when
they do not decode) on the thread that calls :meth:`ZenohTransport.recv`, or
on the transport's own dispatcher thread once a callback is set with
:meth:`ZenohTransport.on_receive`.

A process that exits with an open Zenoh session whose subscribers have Python
callbacks hangs for ever, so always close: use the transport as a context
manager, ``try/finally: transport.close()``, and :func:`install_signal_handlers`
in a process's main thread so that SIGINT and SIGTERM close it too.
"""

from __future__ import annotations

import logging
import queue
import re
import signal
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cached_property
from types import FrameType

import zenoh

from cavex.errors import FieldError, InvalidInput, TransportError
from executive.messages import BROADCAST, Message
from executive.transport import Callback, Transport
from executive.zenoh_config import open_session, zenoh_config, zenoh_message
from planner.validation import ID_PATTERN

__all__ = [
    "PREFIX",
    "BROADCAST_CHUNK",
    "MissionKeys",
    "ZenohTransport",
    "install_signal_handlers",
]

log = logging.getLogger(__name__)

PREFIX = "cavex"
"""First chunk of every cavex key expression."""

BROADCAST_CHUNK = "~all"
"""The ``<receiver>`` chunk of a broadcast's tx key (``~`` cannot occur in a robot id)."""

_ID = re.compile(ID_PATTERN)

_STOP = object()
"""Put on the raw queue to stop the dispatcher thread."""


@dataclass(frozen=True)
class MissionKeys:
    """The key expressions of one mission (see the module docstring's table)."""

    mission: str

    def __post_init__(self) -> None:
        if not isinstance(self.mission, str) or not _ID.match(self.mission):
            raise InvalidInput("mission", [FieldError("mission", f"bad id {self.mission!r} (must match {ID_PATTERN})")])

    @cached_property
    def root(self) -> str:
        """``cavex/<mission>``."""
        return f"{PREFIX}/{self.mission}"

    @cached_property
    def _tx_head(self) -> str:
        return f"{self.root}/tx/"

    def tx(self, sender: str, receiver: str) -> str:
        """Where ``sender`` publishes a message for ``receiver`` (``"*"``: broadcast)."""
        return f"{self.root}/tx/{sender}/{BROADCAST_CHUNK if receiver == BROADCAST else receiver}"

    @property
    def tx_all(self) -> str:
        """What the radio medium subscribes to: every robot's outgoing messages."""
        return f"{self.root}/tx/**"

    def rx(self, robot: str) -> str:
        """Where the radio medium delivers messages to ``robot``."""
        return f"{self.root}/rx/{robot}"

    def pos(self, robot: str = "*") -> str:
        """Where the world publishes ``robot``'s position (``"*"``: every robot's)."""
        return f"{self.root}/pos/{robot}"

    def world(self, operation: str, robot: str | None = None) -> str:
        """A world queryable: ``move``, ``sense``, ``position`` (per robot, ``"*"`` to serve all) or ``info``."""
        return f"{self.root}/world/{operation}" + ("" if robot is None else f"/{robot}")

    def events(self, source: str = "*") -> str:
        """Where ``source`` (e.g. ``radio``) publishes its events."""
        return f"{self.root}/events/{source}"

    def alive(self, robot: str = "*") -> str:
        """``robot``'s liveliness token (``"*"``: every robot's)."""
        return f"{self.root}/alive/{robot}"

    def parse_tx(self, key: str) -> tuple[str, str] | None:
        """``(sender, receiver)`` of a tx key (receiver ``"*"`` for a broadcast); ``None`` if it is not one."""
        head = self._tx_head
        if not key.startswith(head):
            return None
        parts = key[len(head) :].split("/")
        if len(parts) != 2 or not all(parts):
            return None
        sender, receiver = parts
        return sender, BROADCAST if receiver == BROADCAST_CHUNK else receiver

    def last_chunk(self, key: str) -> str:
        """The last chunk of ``key`` (the robot of a ``pos``, ``alive`` or ``rx`` key)."""
        return key.rsplit("/", 1)[-1]


def _session_from(what: zenoh.Session | zenoh.Config | str, robot: str) -> tuple[zenoh.Session, bool]:
    """The session to use and whether it was opened here."""
    if isinstance(what, zenoh.Session):
        if what.is_closed():
            raise TransportError(f"transport of {robot!r}: the Zenoh session passed in is already closed")
        return what, False
    if isinstance(what, str):
        what = zenoh_config("client", connect=[what])
    if isinstance(what, zenoh.Config):
        return open_session(what, f"session of robot {robot!r}"), True
    raise TypeError(f"expected a zenoh.Session, zenoh.Config or endpoint string, got {type(what).__name__}")


class ZenohTransport(Transport):
    """One robot's end of the simulated radio, over Zenoh.

    Parameters
    ----------
    robot_id
        this robot's id; it receives on ``cavex/<mission>/rx/<robot_id>``.
    mission
        the mission id: the key prefix, and messages of other missions are dropped.
    session_or_config
        an open ``zenoh.Session`` to share, a ``zenoh.Config`` to open one from
        (see :func:`executive.zenoh_config.zenoh_config`), or a router endpoint
        such as ``"tcp/127.0.0.1:7447"`` to connect to as a client.
    liveliness
        declare the token ``cavex/<mission>/alive/<robot_id>`` and follow the
        other robots' tokens (:meth:`peers`, :meth:`wait_for_peers`).
    close_session
        whether :meth:`close` also closes the session; default: only a session
        this transport opened itself (whoever opens a session closes it).
    express
        send each message at once instead of letting Zenoh batch it. Off by
        default: an idle link sends a batch at once anyway, and an express put
        costs 10 times the CPU (see :class:`sim.radio.Radio`).

    Raises
    ------
    InvalidInput
        for a robot or mission id that cannot be part of a key.
    TransportError
        if the session cannot be opened (no router at the endpoint) or the
        declarations fail.
    """

    def __init__(
        self,
        robot_id: str,
        mission: str,
        session_or_config: zenoh.Session | zenoh.Config | str,
        *,
        liveliness: bool = True,
        close_session: bool | None = None,
        express: bool = False,
    ) -> None:
        if not isinstance(robot_id, str) or not _ID.match(robot_id):
            raise InvalidInput("robot", [FieldError("robot_id", f"bad id {robot_id!r} (must match {ID_PATTERN})")])
        super().__init__(robot_id, mission)
        self.keys = MissionKeys(mission)
        self.express = express
        # Every piece of state the Zenoh callbacks touch exists before anything is declared:
        # a callback may fire before its declare_* call returns.
        self._raw: queue.SimpleQueue[object] = queue.SimpleQueue()
        self._peers: set[str] = set()
        self._peers_cond = threading.Condition()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._pub_lock = threading.Lock()
        self._dispatcher: threading.Thread | None = None
        self._close_lock = threading.Lock()
        self._token: zenoh.LivelinessToken | None = None
        self._alive_sub: zenoh.Subscriber | None = None
        self._sub: zenoh.Subscriber | None = None
        self.session, opened = _session_from(session_or_config, robot_id)
        self._owns_session = opened if close_session is None else close_session
        try:
            self._sub = self.session.declare_subscriber(
                self.keys.rx(robot_id), zenoh.handlers.Callback(self._on_sample, indirect=False)
            )  # see the module docstring: the callback only queues the bytes
            if liveliness:
                live = self.session.liveliness()
                self._alive_sub = live.declare_subscriber(self.keys.alive("*"), self._on_alive, history=True)
                self._token = live.declare_token(self.keys.alive(robot_id))
        except zenoh.ZError as exc:
            self.close()
            raise TransportError(f"transport of {robot_id!r}: cannot declare on Zenoh: {zenoh_message(exc)}") from None
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------ Zenoh threads
    def _on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh's network thread: only copy the bytes; decoding happens on the receiving side."""
        if self._closed or sample.kind != zenoh.SampleKind.PUT:
            return
        self._raw.put(sample.payload.to_bytes())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        robot = self.keys.last_chunk(str(sample.key_expr))
        with self._peers_cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._peers.add(robot)
            else:
                self._peers.discard(robot)
            self._peers_cond.notify_all()

    # ------------------------------------------------------------- sending
    def _publisher(self, receiver: str) -> zenoh.Publisher:
        pub = self._publishers.get(receiver)  # declared once per receiver: no lock once it is there
        if pub is not None:
            return pub
        with self._pub_lock:
            pub = self._publishers.get(receiver)
            if pub is None:
                pub = self.session.declare_publisher(
                    self.keys.tx(self.robot, receiver),
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    express=self.express,
                )
                self._publishers[receiver] = pub
            return pub

    def _send_bytes(self, receiver: str, data: bytes) -> None:
        try:
            self._publisher(receiver).put(data)
        except zenoh.ZError as exc:
            raise TransportError(
                f"transport of {self.robot!r} cannot publish to {receiver!r}: {zenoh_message(exc)}"
            ) from None

    def send_raw(self, receiver: str, data: bytes) -> None:
        """Publish bytes as they are (no encoding, no checks): for tests of the radio's decoding."""
        self._send_bytes(receiver, bytes(data))

    # ----------------------------------------------------------- receiving
    def recv(self, timeout: float | None = 0.0) -> Message | None:
        """The next message, decoding queued bytes on this thread; waits at most ``timeout`` s (``None``: forever).

        Bytes that do not decode are counted in ``stats.decode_errors``, logged
        and skipped. While a callback is set, messages go to the callback instead.
        """
        deadline = None if timeout is None else time.monotonic() + max(timeout, 0.0)
        while True:
            msg = super().recv(0.0)
            if msg is not None:
                return msg
            try:
                if deadline is None:
                    data = self._raw.get()
                else:
                    left = deadline - time.monotonic()
                    data = self._raw.get(timeout=left) if left > 0 else self._raw.get_nowait()
            except queue.Empty:
                return None
            if data is _STOP:
                self._raw.put(_STOP)  # leave it for the dispatcher
                return None
            self._receive_bytes(data)  # type: ignore[arg-type]

    def on_receive(self, callback: Callback | None) -> None:
        """Hand every later message to ``callback``, on this transport's dispatcher thread.

        The callback runs on one thread (``cavex-rx-<robot>``), in arrival order;
        an exception it raises is logged and counted in ``stats.callback_errors``.
        """
        super().on_receive(callback)
        if callback is not None and self._dispatcher is None and not self._closed:
            self._dispatcher = threading.Thread(target=self._dispatch, name=f"cavex-rx-{self.robot}", daemon=True)
            self._dispatcher.start()

    def _dispatch(self) -> None:
        while True:
            data = self._raw.get()
            if data is _STOP:
                return
            self._receive_bytes(data)  # type: ignore[arg-type]

    @property
    def pending(self) -> int:
        """Received byte strings not yet decoded (roughly: the queue size)."""
        return self._raw.qsize()

    # ------------------------------------------------------------ liveliness
    def peers(self) -> set[str]:
        """Ids of the robots whose liveliness token is seen now, this robot excluded."""
        with self._peers_cond:
            return self._peers - {self.robot}

    def wait_for_peers(self, robots: Iterable[str], timeout: float) -> bool:
        """Wait until every robot of ``robots`` is alive; ``False`` if ``timeout`` seconds passed first."""
        wanted = set(robots) - {self.robot}
        deadline = time.monotonic() + timeout
        with self._peers_cond:
            while not wanted <= self._peers:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._peers_cond.wait(left)
            return True

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Undeclare everything, close the session if this transport owns it, stop the dispatcher; idempotent."""
        with self._close_lock:
            if self._closed and self._sub is None and self._token is None and not self._publishers:
                return
            self._closed = True
            entities = (("token", self._token), ("alive subscriber", self._alive_sub), ("subscriber", self._sub))
            for name, entity in entities:
                if entity is None:
                    continue
                try:
                    entity.undeclare()
                except zenoh.ZError as exc:  # a closed session: nothing left to undeclare
                    log.debug("%s: undeclaring the %s: %s", self.robot, name, zenoh_message(exc))
            self._token = self._alive_sub = self._sub = None
            with self._pub_lock:
                publishers, self._publishers = list(self._publishers.values()), {}
            for pub in publishers:
                try:
                    pub.undeclare()
                except zenoh.ZError:
                    pass
            if self._owns_session and not self.session.is_closed():
                self.session.close()
            self._raw.put(_STOP)
        thread = self._dispatcher
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)

    def __enter__(self) -> "ZenohTransport":
        return self


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def install_signal_handlers(close_fn: Callable[[], None], *, exit_code: int | None = None) -> Callable[[], None]:
    """Make SIGINT and SIGTERM call ``close_fn`` (once) in this process's main thread.

    Parameters
    ----------
    close_fn
        what shuts the process down cleanly, e.g. ``transport.close`` or a
        ``threading.Event.set`` that the main loop waits on. It must be safe to
        call from a signal handler (it runs in the main thread, between two
        bytecodes of whatever the main thread was doing).
    exit_code
        if given, raise ``SystemExit(exit_code)`` after ``close_fn`` returns, so
        the main thread unwinds (its ``finally`` blocks and ``with`` exits run).

    A second signal while ``close_fn`` is still running, or after it, restores
    Python's default handling and re-raises as ``KeyboardInterrupt``, so a
    stuck shutdown can still be interrupted.

    Returns
    -------
    Callable[[], None]
        restores the handlers that were installed before.

    Raises
    ------
    TransportError
        when called from a thread other than the main thread (Python only
        delivers signals to the main thread).
    """
    if threading.current_thread() is not threading.main_thread():
        raise TransportError("install_signal_handlers must be called from the main thread")
    previous = {sig: signal.getsignal(sig) for sig in _SIGNALS}
    fired = threading.Event()

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)

    def handler(signum: int, frame: FrameType | None) -> None:
        if fired.is_set():
            restore()
            raise KeyboardInterrupt(f"signal {signal.Signals(signum).name} during shutdown")
        fired.set()
        log.info("%s: shutting down", signal.Signals(signum).name)
        close_fn()
        if exit_code is not None:
            raise SystemExit(exit_code)

    for sig in _SIGNALS:
        signal.signal(sig, handler)
    return restore
