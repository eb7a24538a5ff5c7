"""A robot's heartbeat (:class:`Heartbeat`): its position reports over the radio, and when it judges its teammates.

The runtime's host loop calls :meth:`Heartbeat.tick` every turn; four times a
second at most it is time to watch the teammates (vigil's rules), and every
``heartbeat_interval`` (less often while the robot waits quietly for a plan)
a position report goes out. During the base station's planning, which keeps
the host loop waiting, :meth:`Heartbeat.reporting` sends the reports from a
thread of its own. The heartbeat owns its pace and makes each report from
what the :class:`Reporter` (:class:`~executive.robot.runtime.RobotRuntime`)
says of the robot: where it is, at which step, whether it waits for a plan,
what it gave up. It numbers them with the robot's couriers' numbering.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from cavex.errors import CavexError

if TYPE_CHECKING:
    from executive.comm.protocol import Courier
    from executive.comm.transport import Transport
    from executive.robot.couriers import Couriers
    from executive.robot.state import RobotConfig
    from planner.schedule import CycleSchedule

__all__ = ["Heartbeat", "Reporter"]

log = logging.getLogger("cavex.robot")


class Reporter(Protocol):
    """What the heartbeat reads of the robot: what a report says, and whether anything is under way."""

    lock: threading.RLock
    schedule: CycleSchedule | None
    regroup: bool
    lost: set[str]
    gave_up: int | None

    @property
    def courier(self) -> Courier | None: ...

    def here(self) -> str: ...

    def global_step(self) -> int: ...

    def walking_home(self) -> bool: ...


class Heartbeat:
    """The pace of a robot's position reports and of its watch over the teammates."""

    WATCH_EVERY = 0.25
    """Seconds between two looks at the teammates (vigil's rules)."""

    def __init__(self, config: RobotConfig, reporter: Reporter, couriers: Couriers, transport: Transport) -> None:
        self.robot = config.robot
        self.config = config
        self.reporter = reporter
        self.couriers = couriers
        self.transport = transport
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
        if now >= self.next_beat and self.couriers.factory is not None:
            cfg = self.config
            quiet = min(cfg.quiet_heartbeat_interval, cfg.lost_after / 3)
            self.next_beat = now + (max(cfg.heartbeat_interval, quiet) if self.quiet() else cfg.heartbeat_interval)
            self.report()
        return True

    def report(self) -> None:
        """Broadcast one position report: where the robot is, whether it waits for a plan, what it gave up."""
        factory, rt = self.couriers.factory, self.reporter
        if factory is None:
            return
        try:
            idle = rt.schedule is None and not rt.walking_home()
            self.transport.send(factory.position(rt.here(), rt.global_step(), idle=idle, lost=sorted(rt.lost),
                                                 gave_up=rt.gave_up))
        except CavexError as exc:  # no radio for a moment; the next report will do
            log.debug("%s: position report not sent: %s", self.robot, exc)

    def quiet(self) -> bool:
        """Whether nothing is under way that needs the host loop before the next heartbeat.

        True while the robot waits for a plan with every message acknowledged:
        no plan being carried out, no regroup, no walk home. Then the loop
        naps until the next heartbeat (a message that matters wakes it at once).
        """
        rt = self.reporter
        with rt.lock:
            return (
                rt.schedule is None
                and not rt.regroup
                and (rt.courier is None or rt.courier.done)
                and not rt.walking_home()
            )

    def hurry(self) -> None:
        """Watch and report at the next tick (a loss: the base station plans from the reports)."""
        self.next_watch = self.next_beat = 0.0

    def until_next(self) -> float:
        """Seconds until the next position report is due (0 if due now; infinite before the first cycle)."""
        if self.couriers.factory is None:  # nothing to number a report with yet: none is sent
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
                self.report()

        beating = threading.Thread(target=beat, name=f"{self.robot}-reports", daemon=True)
        beating.start()
        try:
            return work()
        finally:
            stop.set()
            beating.join()
