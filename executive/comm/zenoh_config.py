"""The one Zenoh configuration every cavex process uses (robots, world, hub, tools).

Zenoh's defaults are unsafe on a shared machine: multicast scouting is on (UDP
to 224.0.0.224 on every interface) and a router listens on every interface.
:func:`zenoh_config` therefore builds a config with multicast scouting off,
explicit endpoints only (use ``tcp/127.0.0.1:<port>``, not ``localhost``,
which may resolve to ``::1``), a 2 s link lease so that a hung process is
noticed within about 2 s, and a fast reconnect (50 ms, backing off to 200 ms)
so that clients find a restarted router in about half a second.

The intended shape (see ``shared/notes/zenoh-1.10.md``): one plain router
(:func:`sim.hub.start_router`, ``cavex hub``) and every other process a
``client`` of it.
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

import zenoh

from cavex.errors import FieldError, InvalidInput, TransportError

__all__ = [
    "LEASE_MS",
    "RETRY",
    "Mode",
    "free_port",
    "init_zenoh_logging",
    "local_endpoint",
    "open_session",
    "open_when_up",
    "zenoh_config",
    "zenoh_message",
]

log = logging.getLogger(__name__)

Mode = Literal["router", "client", "peer"]
"""Zenoh session modes cavex uses."""

LEASE_MS = 2000
"""``transport/link/tx/lease``: a peer that stops answering is dropped after this long."""

RETRY = {"period_init_ms": 50, "period_max_ms": 200}
"""``connect/retry``: first retry after 50 ms, then backing off to 200 ms."""

_MODES = ("router", "client", "peer")
_log_lock = threading.Lock()
_log_done = False


def init_zenoh_logging() -> None:
    """Turn on Zenoh's own log at level ``error`` (``RUST_LOG`` overrides), once per process.

    Zenoh logs to stdout; keep it at ``error`` so that it never mixes into a
    command's output unless something is really wrong.
    """
    global _log_done  # noqa: PLW0603 - once per process, under the lock
    with _log_lock:
        if not _log_done:
            zenoh.init_log_from_env_or("error")
            _log_done = True


def zenoh_message(exc: BaseException) -> str:
    """The readable part of a Zenoh error (its ``msg: "..."``), without Rust source locations."""
    text = str(exc)
    found = re.search(r'msg: "((?:[^"\\]|\\.)*)"', text)
    if found:
        text = found.group(1)
    return re.sub(r" at /\S+\.rs:\d+\.?", "", text).strip()


def _insert(conf: zenoh.Config, key: str, value: object, source: str) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise InvalidInput(source, [FieldError(key, zenoh_message(exc))]) from None


def zenoh_config(
    mode: Mode,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """Build the Zenoh config of one cavex process.

    Parameters
    ----------
    mode
        ``"router"`` (the hub), ``"client"`` (everything else) or ``"peer"``.
    listen
        endpoints to listen on, e.g. ``["tcp/127.0.0.1:7447"]``; clients listen on none.
    connect
        endpoints to connect to, e.g. the hub's.
    config_file
        a JSON5 Zenoh config to start from instead of cavex's defaults; ``mode``
        and any non-empty ``listen`` / ``connect`` are applied on top of it. The
        file is otherwise taken as it is (a warning is logged if it leaves
        multicast scouting on).

    Without a file the config has multicast scouting off (gossip on), exactly
    the given endpoints, ``transport/link/tx/lease`` = :data:`LEASE_MS`,
    ``connect/retry`` = :data:`RETRY` and shared memory off (it would map two
    16 MiB pools into each process); a router also has ``scouting/delay`` 0,
    so that it opens at once instead of waiting 500 ms for scouted peers.

    Raises
    ------
    InvalidInput
        for an unknown mode, a malformed endpoint or an unreadable config file.
    """
    init_zenoh_logging()
    source = str(config_file) if config_file is not None else "zenoh config"
    if mode not in _MODES:
        raise InvalidInput(source, [FieldError("mode", f"unknown mode {mode!r}; use one of {', '.join(_MODES)}")])
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise InvalidInput(source, "config file not found")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise InvalidInput(source, zenoh_message(exc)) from None
        _insert(conf, "mode", mode, source)
        if listen:
            _insert(conf, "listen/endpoints", list(listen), source)
        if connect:
            _insert(conf, "connect/endpoints", list(connect), source)
        if conf.get_json("scouting/multicast/enabled") == "true":
            log.warning("%s leaves multicast scouting on: this process will send UDP multicast", source)
        return conf
    conf = zenoh.Config()
    _insert(conf, "mode", mode, source)
    _insert(conf, "listen/endpoints", list(listen), source)
    _insert(conf, "connect/endpoints", list(connect), source)
    _insert(conf, "scouting/multicast/enabled", False, source)
    _insert(conf, "scouting/gossip/enabled", True, source)
    _insert(conf, "transport/link/tx/lease", LEASE_MS, source)
    _insert(conf, "connect/retry", RETRY, source)
    # Zenoh's shared memory maps two 16 MiB pools into every process that talks to a local peer: half a
    # robot's memory, for messages of a few KiB that a copy moves faster than the SHM handshake.
    _insert(conf, "transport/shared_memory/enabled", False, source)
    if mode == "router":
        # open() would wait the scouting delay (500 ms) for scouted peers; with multicast
        # off a router has none to wait for, so it opens at once.
        _insert(conf, "scouting/delay", 0, source)
    return conf


def open_session(conf: zenoh.Config, what: str = "session") -> zenoh.Session:
    """``zenoh.open(conf)``, with a Zenoh failure turned into a :class:`TransportError` naming ``what``.

    A client raises at once when no router answers at its ``connect`` endpoints;
    a router raises at once when its listen port is taken.
    """
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        try:
            connect = conf.get_json("connect/endpoints")
            listen = conf.get_json("listen/endpoints")
        except zenoh.ZError:  # pragma: no cover - keys always exist
            connect = listen = "?"
        raise TransportError(
            f"cannot open the Zenoh {what} (connect {connect}, listen {listen}): {zenoh_message(exc)}"
        ) from None


def open_when_up(
    make_config: Callable[[], zenoh.Config], what: str, patience: float, alive: Callable[[], bool] | None = None
) -> zenoh.Session:
    """:func:`open_session` tried again every 50 ms for up to ``patience`` seconds, until a router answers.

    A client's ``open`` fails at once while nobody listens at its endpoints:
    a router just started (``cavex world --listen``) or started again after a
    crash may take seconds on a loaded machine. ``make_config`` builds the
    configuration afresh for each try; ``alive()`` false gives up early (the
    router's process has ended).

    Raises
    ------
    TransportError
        naming ``what``, when no router answered in time.
    """
    deadline = time.monotonic() + patience
    while True:
        try:
            return open_session(make_config(), what)
        except TransportError as exc:
            if time.monotonic() > deadline:
                raise TransportError(f"{exc} (tried for {patience:g} s)") from None
            if alive is not None and not alive():
                raise TransportError(f"{exc} (its router's process ended)") from None
        time.sleep(0.05)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that nobody listens on right now (another process may still take it)."""
    import socket  # here: a robot process never needs it, and before its token every import counts

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def local_endpoint(port: int) -> str:
    """The loopback TCP endpoint ``tcp/127.0.0.1:<port>``."""
    return f"tcp/127.0.0.1:{port}"
