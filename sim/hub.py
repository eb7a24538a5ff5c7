"""The hub: a plain Zenoh router every cavex process connects to as a client (no zenohd needed).

A Python session opened in ``router`` mode routes between its clients by
itself; nothing else has to be installed. The hub listens on one loopback
port only, with multicast scouting off (see :mod:`executive.zenoh_config`).
"""

from __future__ import annotations

import zenoh

from cavex.errors import TransportError
from executive.zenoh_config import free_port, local_endpoint, open_session, zenoh_config

__all__ = ["start_router"]

_ATTEMPTS = 5
"""How many free ports to try when another process takes the chosen one first."""


def start_router(port: int | None = None) -> tuple[zenoh.Session, str]:
    """Open a router session on ``tcp/127.0.0.1:<port>``; returns it and its endpoint.

    Parameters
    ----------
    port
        the port to listen on; default: a free one (retried if another process
        takes it between the choice and the bind).

    The caller closes the session (``with`` or ``try/finally``).

    Raises
    ------
    TransportError
        if the port is in use (or no free port could be bound).
    """
    attempts = 1 if port is not None else _ATTEMPTS
    last: TransportError | None = None
    for _ in range(attempts):
        chosen = port if port is not None else free_port()
        endpoint = local_endpoint(chosen)
        try:
            return open_session(zenoh_config("router", listen=[endpoint]), f"router on {endpoint}"), endpoint
        except TransportError as exc:
            last = exc
    assert last is not None
    raise last
