"""A robot's heartbeat (:class:`Heartbeat`): when it reports where it is over the radio, and when it judges its teammates.

The runtime's host loop calls :meth:`Heartbeat.tick` every turn; four times a
second at most it is time to watch the teammates (vigil's rules), and every
``heartbeat_interval`` (less often while the robot waits quietly for a plan)
a position report goes out. During the base station's planning, which keeps
the host loop waiting, :meth:`Heartbeat.reporting` sends the reports from a
thread of its own. The heartbeat owns only its pace; what a report says is the
:class:`Reporter`'s (:class:`~executive.robot.runtime.RobotRuntime`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from executive.robot.state import RobotConfig

__all__ = ["Heartbeat", "Reporter"]


class Reporter(Protocol):
    """What the heartbeat asks of the robot: a report sent, whether it is quiet, whether it can number a report yet."""

    def report(self) -> None: ...

    def quiet(self) -> bool: ...

    def numbered(self) -> bool:
        """Whether the robot has a message numbering yet (none before its first cycle: no report goes out)."""
        ...


class Heartbeat:
    """The pace of a robot's position reports and of its watch over the teammates."""

    WATCH_EVERY = 0.25
    """Seconds between two looks at the teammates (vigil's rules)."""

    def __init__(self, robot: str, config: RobotConfig, reporter: Reporter) -> None:
        self.robot = robot
        self.config = config
        self.reporter = reporter
        self.next_watch = 0.0
        """When (monotonic) the next look at the teammates is due."""
        self.next_beat = 0.0
        """When (monotonic) the next position report is due."""

    def tick(self) -> bool:
        """Whether it is time to watch the teammates; a position report goes out first when one is due."""
        now = time.monotonic()
        if now < self.next_watch:
            return False
        self.next_watch = now + self.WATCH_EVERY
        if now >= self.next_beat and self.reporter.numbered():
            cfg = self.config
            quiet = min(cfg.quiet_heartbeat_interval, cfg.lost_after / 3)
            self.next_beat = now + (max(cfg.heartbeat_interval, quiet) if self.reporter.quiet() else cfg.heartbeat_interval)
            self.reporter.report()
        return True

    def hurry(self) -> None:
        """Watch and report at the next tick (a loss: the base station plans from the reports)."""
        self.next_watch = self.next_beat = 0.0

    def until_next(self) -> float:
        """Seconds until the next position report is due (0 if due now; infinite before the first cycle)."""
        if not self.reporter.numbered():  # nothing to number a report with yet: none is sent
            return float("inf")
        return max(0.0, max(self.next_beat, self.next_watch) - time.monotonic())  # it goes out in tick()

    def reporting(self, work: Callable[[], Any]) -> Any:
        """``work()`` (the base station's planning) with position reports going out meanwhile, every heartbeat.

        The host loop, which sends them otherwise, waits for ``work``. Planning
        a large cave takes many seconds, more on a loaded machine; the robots
        waiting for the plan in the base station's range hear it all along
        and keep waiting (:func:`executive.robot.vigil.plan_overdue`).
        """
        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(self.config.heartbeat_interval):
                self.reporter.report()

        beating = threading.Thread(target=beat, name=f"{self.robot}-reports", daemon=True)
        beating.start()
        try:
            return work()
        finally:
            stop.set()
            beating.join()
