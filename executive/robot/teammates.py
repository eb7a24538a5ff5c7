"""What a robot heard of its teammates (:class:`Teammates`): the newest message of each, their position reports, vigil's memory.

Every message the radio forwards passes :meth:`Teammates.heard` first. Only a
fresh one (numbered above every earlier one of its sender) is news: a copy, a
late re-send or a rogue's replay of an old report says nothing of where a
teammate waits, and is no sign of life. The runtime then asks vigil's rules
(:func:`executive.robot.vigil.hear`) what the news means, with the
:class:`~executive.robot.suspicion.Vigil` kept here, and acts on their
decisions. Whom the robot gave up is the runtime's (its cycle's, checkpointed).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from executive.comm.messages import Message, PositionMessage
from executive.robot.suspicion import Vigil

if TYPE_CHECKING:
    from executive.robot.state import RobotConfig
    from executive.robot.vigil import Report

__all__ = ["Teammates"]


class Teammates:
    """One robot's news of its teammates; its state is its own, written only by :meth:`heard` (and vigil's rules)."""

    def __init__(self, config: RobotConfig, clock: Callable[[], float]) -> None:
        self.base = config.base_robot
        self.clock = clock
        self.vigil = Vigil(config.robot, config.team, grace=config.grace_steps * config.step_seconds + config.grace_seconds,
                           lost_after=config.lost_after, now=clock())
        """Vigil's memory: when each teammate was last heard, whom the plan expects, who is suspect."""
        self.newest_seq: dict[str, int] = {}
        """The newest sequence number heard from each teammate (one numbering per robot for the whole mission)."""
        self.reports: dict[str, Report] = {}
        """Teammates' last position reports: location, step, idle (waiting for a plan), when received (monotonic)."""
        self.base_planning_at: float | None = None
        """When (on the runtime's clock) the base station last reported that it plans (waits for a plan)."""

    def heard(self, msg: Message) -> bool:
        """Note ``msg`` if it is news (newer than any of its sender's before): a position report is kept. Whether it was."""
        if msg.seq <= self.newest_seq.get(msg.sender, -1):
            return False
        self.newest_seq[msg.sender] = msg.seq
        if isinstance(msg, PositionMessage):
            self.reports[msg.sender] = (msg.location, msg.step, msg.idle, time.monotonic())
            if msg.sender == self.base and msg.idle:
                self.base_planning_at = self.clock()
        return True
