"""A robot's side of the world process: :class:`WorldClient` (move, sense, position) and :func:`wait_for_world`.

The world process (:mod:`sim.world_service`) serves queryables under
``cavex/<m>/world/``; this module asks them. It is kept apart from the
service so that a robot loads neither the radio medium nor the world's own
bookkeeping (about 3.5 MiB of a robot process's memory).
"""

from __future__ import annotations

import json
import time
from typing import Any

import zenoh

from cavex.errors import TransportError, WorldRefused
from executive.comm.keys import MissionKeys
from executive.comm.zenoh_config import zenoh_message
from sim.positions import PositionReport

__all__ = ["WorldClient", "WorldRefused", "wait_for_world"]


class WorldClient:
    """A robot's motion and sensing interface to the world process.

    Parameters
    ----------
    session
        an open Zenoh session (the robot's; the client never closes it).
    mission
        the mission id.
    robot
        this robot's id.
    timeout
        seconds to wait for an answer, on top of a move's own duration.
    """

    def __init__(self, session: zenoh.Session, mission: str, robot: str, *, timeout: float = 5.0) -> None:
        self.session = session
        self.mission = mission
        self.robot = robot
        self.keys = MissionKeys(mission)
        self.timeout = timeout
        self._info: dict[str, Any] | None = None

    def _get(self, operation: str, key: str, payload: bytes | None = None, timeout: float | None = None) -> list[bytes]:
        wait = self.timeout if timeout is None else timeout
        out: list[bytes] = []
        try:
            replies = self.session.get(key, payload=payload, timeout=wait)
            for reply in replies:
                if reply.ok is not None:
                    out.append(reply.ok.payload.to_bytes())
                else:
                    reason = reply.err.payload.to_string() if reply.err is not None else "unknown error"
                    raise WorldRefused(self.robot, operation, reason)
        except zenoh.ZError as exc:
            raise TransportError(f"robot {self.robot!r}: {operation} request failed: {zenoh_message(exc)}") from None
        if not out:
            raise TransportError(
                f"robot {self.robot!r}: no answer to {operation} on {key} within {wait:g} s "
                f"(is `cavex world` running for mission {self.mission!r}?)"
            )
        return out

    def info(self) -> dict[str, Any]:
        """The world's name, base and timing (asked once, then remembered)."""
        if self._info is None:
            self._info = json.loads(self._get("info", self.keys.world("info"))[0])
        return self._info

    def move(self, to: str, step: int) -> None:
        """Move along a mobility edge to ``to``, starting at plan step ``step``; returns when arrived.

        Raises
        ------
        WorldRefused
            if the world refuses (no such edge, already moving, a stale step).
        TransportError
            if the world does not answer in time.
        """
        info = self.info()
        timeout = float(info.get("longest_move_seconds", info["move_seconds"])) + self.timeout
        payload = json.dumps({"to": to, "step": step}).encode()
        self._get("move", self.keys.world("move", self.robot), payload, timeout=timeout)

    def sense(self) -> dict[str, Any]:
        """The neighbourhood this robot sees where it stands (see :meth:`WorldService.sense`).

        Keys: ``robot``, ``step``, ``location``, ``locations``, ``mobility_edges``, ``communication_edges``.
        """
        seen: dict[str, Any] = json.loads(self._get("sense", self.keys.world("sense", self.robot))[0])
        return seen

    def position(self) -> PositionReport:
        """Where this robot is (``moving_to`` is set during a move)."""
        return PositionReport.model_validate_json(self._get("position", self.keys.world("position", self.robot))[0])


def wait_for_world(session: zenoh.Session, mission: str, timeout: float = 5.0) -> dict[str, Any]:
    """Wait until the world of ``mission`` answers ``info``; returns its info.

    Raises
    ------
    TransportError
        if no world answers within ``timeout`` seconds.
    """
    keys = MissionKeys(mission)
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        for reply in session.get(keys.world("info"), timeout=max(min(left, 0.5), 0.05)):
            if reply.ok is not None:
                info: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
                return info
        if time.monotonic() >= deadline:
            raise TransportError(f"no world answers for mission {mission!r} within {timeout:g} s")
        time.sleep(0.02)
