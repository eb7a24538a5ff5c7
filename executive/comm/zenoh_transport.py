"""The real radio of a robot process: :class:`ZenohTransport`, a :class:`~executive.comm.transport.Transport` over Zenoh.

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

The subscriber on ``rx/<robot>`` and the liveliness token belong to the
robot's :class:`~executive.comm.presence.Presence`, which needs nothing but Zenoh:
a robot process declares it before loading anything else and hands it to its
transport (``presence=``); a transport made without one declares its own. The
receive callback runs on Zenoh's network thread itself and only queues the
bytes; they are decoded (and counted in ``stats.decode_errors`` when they do
not decode) on the thread that calls :meth:`ZenohTransport.recv`, or on the
transport's own dispatcher thread once a callback is set with
:meth:`ZenohTransport.on_receive`. The keys are built by
:class:`~executive.comm.keys.MissionKeys`.

A process that exits with an open Zenoh session whose subscribers have Python
callbacks hangs for ever, so always close: use the transport as a context
manager, ``try/finally: transport.close()``, and :func:`install_signal_handlers`
in a process's main thread so that SIGINT and SIGTERM close it too.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
import signal
import threading
import time
from collections.abc import Callable, Iterable
from types import FrameType
from typing import Any

import zenoh

from cavex.defaults import SWAP_TIMEOUT
from cavex.errors import TransportError
from executive.comm.keys import BROADCAST_CHUNK, PREFIX, MissionKeys, check_id
from executive.comm.messages import Message
from executive.comm.presence import Presence
from executive.comm.transport import Callback, Transport
from executive.comm.zenoh_config import open_session, zenoh_config, zenoh_message

__all__ = [
    "BROADCAST_CHUNK",
    "PREFIX",
    "MissionKeys",
    "ZenohTransport",
    "install_signal_handlers",
]

log = logging.getLogger(__name__)

_STOP = object()
"""Put on the raw queue to stop the dispatcher thread."""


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
        (see :func:`executive.comm.zenoh_config.zenoh_config`), or a router endpoint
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
    presence
        this robot's :class:`~executive.comm.presence.Presence` on the same session,
        declared earlier (what queued in its inbox meanwhile is received
        first); default: the transport declares one (``liveliness`` applies
        only then). The transport's :meth:`close` withdraws it either way.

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
        presence: Presence | None = None,
    ) -> None:
        check_id("robot", "robot_id", robot_id)
        super().__init__(robot_id, mission)
        self.keys = MissionKeys(mission)
        self.express = express
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._pub_lock = threading.Lock()
        self._dispatcher: threading.Thread | None = None
        self._close_lock = threading.Lock()
        self.presence: Presence | None = None
        self.session, opened = _session_from(session_or_config, robot_id)
        self._owns_session = opened if close_session is None else close_session
        if presence is not None:
            if (presence.robot, presence.keys.mission) != (robot_id, mission) or presence.session is not self.session:
                self.close()
                raise TransportError(
                    f"transport of {robot_id!r} in mission {mission!r} was given the presence of "
                    f"{presence.robot!r} in mission {presence.keys.mission!r}"
                    + ("" if presence.session is self.session else " on another session")
                )
            self.presence = presence
        else:
            try:
                self.presence = Presence(self.session, mission, robot_id, liveliness=liveliness)
            except BaseException:
                self.close()
                raise
        self._raw: queue.SimpleQueue[object] = self.presence.inbox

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

    # -------------------------------------------------------------- rounds
    holds_rounds = True

    def swap_round(self, step: int, peers: dict[str, int], swap: dict[str, Any]) -> list[dict[str, Any]]:
        """Post to the world's round of ``step`` (``cavex/<m>/world/swap/<robot>``), asking again while it is down."""
        heard: list[dict[str, Any]] = json.loads(self._round({"step": step, "peers": peers, "swap": swap}))
        return heard

    def leave_rounds(self, step: int) -> None:
        self._round({"step": step, "leave": True})

    def _round(self, body: dict[str, Any]) -> bytes:
        deadline = time.monotonic() + 2 * SWAP_TIMEOUT
        payload = json.dumps(body).encode()
        while True:
            try:
                for reply in self.session.get(self.keys.world("swap", self.robot), payload=payload,
                                              timeout=SWAP_TIMEOUT + 5):
                    if reply.ok is not None:
                        answer: bytes = reply.ok.payload.to_bytes()
                        return answer
                    raise TransportError(f"robot {self.robot!r}: the world refused a swap: "
                                         f"{reply.err.payload.to_string() if reply.err is not None else '?'}")
            except zenoh.ZError as exc:
                if time.monotonic() > deadline:
                    raise TransportError(f"robot {self.robot!r}: swap failed: {zenoh_message(exc)}") from None
            if time.monotonic() > deadline:
                raise TransportError(f"robot {self.robot!r}: no world answers the swaps of step {body['step']}")
            time.sleep(0.2)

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
        return self.presence.peers() if self.presence is not None else set()

    def wait_for_peers(self, robots: Iterable[str], timeout: float) -> bool:
        """Wait until every robot of ``robots`` is alive; ``False`` if ``timeout`` seconds passed first."""
        return self.presence is not None and self.presence.wait_for_peers(robots, timeout)

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Undeclare everything, close the session if this transport owns it, stop the dispatcher; idempotent."""
        with self._close_lock:
            presence = self.presence
            if self._closed and (presence is None or presence.closed) and not self._publishers:
                return
            self._closed = True
            if presence is not None:
                presence.close()
            with self._pub_lock:
                publishers, self._publishers = list(self._publishers.values()), {}
            for pub in publishers:
                with contextlib.suppress(zenoh.ZError):
                    pub.undeclare()
            if self._owns_session and not self.session.is_closed():
                self.session.close()
            if presence is not None:
                self._raw.put(_STOP)
        thread = self._dispatcher
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)

    def __enter__(self) -> ZenohTransport:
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
