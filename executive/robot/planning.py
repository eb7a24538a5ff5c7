"""The base station's part of a robot (:class:`BasePlanning`): its knowledge at the start, planning each cycle,
absorbing what came back, regrouping after a loss.

:class:`BasePlanning` owns the base station (:class:`~executive.robot.base_station.BaseStation`, whose decisions
these are) and when it last planned and absorbed. It reads the robot's cycle, messages and teammates' reports
through :class:`Station`, the runtime's narrow view, and changes them only through :meth:`Station.start_at` and
:meth:`Station.retime`. It asks vigil's rules (:mod:`executive.robot.vigil`) whom the team still waits for, with
the station's :class:`~executive.robot.vigil.Roster`, and acts on what they decide at the base station: a robot
that returned is taken back (:meth:`BasePlanning.rejoin`), the robots that checked in are done
(:meth:`BasePlanning.finish`). Every robot has one; only the base station's holds a station
(:meth:`BasePlanning.initial_knowledge`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from executive.robot.vigil import Returned, Roster, checked_in, first_step, settled, waiting_since
from planner.problem import MASTER
from planner.schedule import CycleSchedule

if TYPE_CHECKING:
    from executive.comm.protocol import Courier
    from executive.comm.store import InformationStore
    from executive.robot.base_station import BaseStation
    from executive.robot.body import Body
    from executive.robot.state import RobotConfig
    from executive.robot.teammates import Teammates

__all__ = ["BasePlanning", "Station"]

log = logging.getLogger("cavex.robot")


class Station(Protocol):
    """What the base station's planning reads of the robot's cycle and messages, and the two things it changes.

    :class:`~executive.robot.runtime.RobotRuntime` is one.
    """

    robot: str
    cycle: int
    schedule: CycleSchedule | None
    lost: set[str]
    regroup: bool
    regroup_since: float | None

    @property
    def courier(self) -> Courier | None: ...

    def event(self, kind: str, **fields: Any) -> None: ...

    @property
    def store(self) -> InformationStore | None: ...

    @property
    def next_start(self) -> int: ...

    @property
    def body(self) -> Body: ...

    def global_step(self) -> int: ...

    def reporting(self, work: Callable[[], Any]) -> Any: ...

    def start_at(self, step: int) -> None:
        """The next cycle starts at global step ``step``."""
        ...

    def retime(self, schedule: CycleSchedule) -> None:
        """Follow ``schedule``, the current one with the walks the labels that arrived tell."""
        ...


class BasePlanning:
    """The base station's planning: start, each cycle's plan, absorbing the cycle, regrouping after a loss.

    Its state is its own: the station (None but at the base station) and when it last planned and absorbed.
    """

    def __init__(self, config: RobotConfig, core: Station, teammates: Teammates) -> None:
        self.config = config
        self.core = core
        self.teammates = teammates
        """What the robot heard of its teammates: their reports, vigil's grace (read only)."""
        self.station: BaseStation | None = None
        """The base station's knowledge and decisions (the base station only)."""
        self.absorbed_at = float("-inf")
        """When (monotonic) it absorbed the last cycle; later reports of robots waiting move them."""
        self.absorbed_start = 0
        """The first step of the last cycle absorbed."""
        self.planned_at = float("-inf")
        """When (monotonic) it made the last plan (:meth:`behind`)."""

    def checkpoint_part(self) -> dict[str, Any]:
        """The planning's part of the checkpoint: the station's knowledge and decisions."""
        return {"station": self.station.snapshot() if self.station is not None else None}

    def take_back(self, data: dict[str, Any]) -> None:
        """Take the station back from a checkpoint (it was made again by :meth:`initial_knowledge` first)."""
        if self.station is not None and data.get("station") is not None:
            self.station.restore(data["station"])

    def lose(self, robots: set[str], cycle: int, reason: str) -> None:
        """Teammates given up for lost: the station plans without them (nothing at a robot that does not plan)."""
        if self.station is not None:
            self.station.lose(robots, cycle, reason)

    def roster(self) -> Roster | None:
        """The station's team as vigil's rules read it (None but at the base station, once it knows its start)."""
        station = self.station
        if station is None:
            return None
        return Roster(tuple(station.team), frozenset(station.lost), lambda: frozenset(station.known()[0].ids))

    def rejoin(self, back: Returned, cycle: int) -> None:
        """A robot given up came back, waiting at ``back.at`` on the station's map: the next plans count on it again."""
        assert self.station is not None and back.at is not None
        self.station.rejoin(back.teammate, back.at)
        self.core.event("rejoined", teammate=back.teammate, at=back.at, step=back.step, cycle=cycle)
        log.warning("%s: robot %s is back at %s; the next plans count on it again", self.core.robot, back.teammate, back.at)

    def checked_in(self) -> set[str]:
        """The robots whose check-in of the current last plan reached the base station (vigil's :func:`checked_in`)."""
        courier = self.core.courier
        return checked_in(self.core.schedule, self.core.robot, courier.ledger.arrived if courier is not None else None)

    def finish(self) -> bool:
        """At the end of a last plan given up: whether nobody is left to plan home.

        The robots that checked in are done (their processes end); the base
        station plans the others home once more (:meth:`~executive.robot.base_station.BaseStation.finish`).
        """
        station = self.station
        assert station is not None
        done = self.checked_in()
        station.finish(done)
        if done:
            self.core.event("checked_in", robots=sorted(done), cycle=self.core.cycle)
        return not station.team

    def _settled(self) -> dict[str, str]:
        """The survivors of a regroup the base station need not wait for, each where it waits (vigil's :func:`settled`)."""
        roster = self.roster()
        assert roster is not None
        return settled(roster, self.teammates.reports, self.core.regroup_since)

    def _waiting_since(self, since: float) -> dict[str, str]:
        """The teammates that reported waiting for a plan at ``since`` or later, and where (vigil's :func:`waiting_since`)."""
        roster = self.roster()
        assert roster is not None
        return waiting_since(roster, self.teammates.reports, since)

    def left_out(self, schedule: CycleSchedule) -> bool:
        """Whether a teammate the station counts on is not in ``schedule`` (taken back after it was planned)."""
        return self.station is not None and any(r not in schedule.robots for r in self.station.team)

    def regroup_end(self) -> int:
        """The last global step of a regrouped cycle: ours, or the latest a survivor reported."""
        core = self.core
        assert core.schedule is not None
        reported = [r[1] for r in self.teammates.reports.values() if r[1] is not None]
        steps = [core.global_step(), core.schedule.end, *reported]
        return max(steps)

    def regrouped(self) -> bool:
        """Base station: whether every survivor waits for a plan where the base station knows (or the wait timed out).

        With no survivor left but robots given up, it waits for one of them to
        come back (up to ``regroup_timeout``): a robot silent while the world,
        its radio, was down is alive, and a cycle planned for nobody would end
        the mission with frontiers open.
        """
        core = self.core
        assert self.station is not None and core.regroup_since is not None
        since = core.regroup_since
        done = self.checked_in() | set(self._settled())  # finished the last plan at home; wait where the base knows
        missing = [r for r in self.station.team if r not in done]
        nobody = not self.station.team and bool(self.station.lost) and not self.station.finished
        if nobody and time.monotonic() - since <= self.config.regroup_timeout:
            return False
        if not missing:
            core.event("regrouped", cycle=core.cycle, team=list(self.station.team), waiting=self._settled())
            return True
        if time.monotonic() - since > self.config.regroup_timeout:
            core.event("regroup_timeout", missing=missing)
            why = f"did not come home within {self.config.regroup_timeout:g} s after a loss"
            self.station.lose(set(missing), core.cycle, why)
            return True
        return False

    def initial_knowledge(self, team: list[str]) -> None:
        """The base station's start: it knows only what it sees from where it stands."""
        from executive.robot.base_station import BaseStation

        cfg = self.config
        robot, body = self.core.robot, self.core.body
        self.station = BaseStation(
            robot,
            [r for r in team if r != robot],
            body.position(),
            name=cfg.mission,
            exploration_steps=cfg.exploration_steps,
            policy=cfg.policy,
            solver=cfg.solver,
            time_limit=cfg.time_limit,
            max_cycles=cfg.max_cycles,
            clusters=cfg.clusters,
        )
        self.station.sense(body.sense())

    def plan(self) -> dict[str, Any]:
        """COPS: the next cycle's plan, or the homing plan once the base station stops exploring."""
        core = self.core
        assert self.station is not None
        began = time.perf_counter()
        core.start_at(first_step(self.roster(), self.teammates.reports, core.next_start))
        self.station.wait_at({**self.behind(), **self._waiting_since(self.absorbed_at)})
        cyc = core.reporting(self.station.next_cycle)
        self.planned_at = time.monotonic()
        final = self.station.over
        mapped, frontiers = self.station.known()
        core.event("planned", cycle=core.cycle, final=final, seconds=round(time.perf_counter() - began, 3),
                   explorers=[a.robot for a in cyc.exploration], reason=self.station.reason or None,
                   known=len(mapped.ids), frontiers=len(frontiers))
        return {"plan": cyc.model_dump(mode="json", by_alias=True), "start": core.next_start, "final": final,
                "lost": sorted(self.station.lost), "deliver": sorted(self.station.returned)}

    def behind(self) -> dict[str, str]:
        """Base station: the robots that waited for a plan during the last cycle, at a step before it began, and where.

        They held no plan of that cycle (one parked out of the plans' reach);
        one may have driven home on its own (its plan overdue) and said so
        before the cycle ended: the next plan starts it there, not where the
        cycle's plans had it parked. A robot that waited at the cycle's first
        step may have taken its plan after: it is where the plans leave it.
        So may one whose last word came within a heartbeat and the grace of
        the plan: a report sent just before the plan reached it, still idle.
        """
        waiting = self._waiting_since(self.planned_at + self.config.heartbeat_interval + self.teammates.vigil.grace)
        return {r: at for r, at in waiting.items() if (self.teammates.reports[r][1] or 0) < self.absorbed_start}

    def walks_told(self) -> CycleSchedule:
        """Base station, homeward cycle: its schedule with the walks the labels that arrived tell (it is kept).

        An explorer's label arrives at the step its walk's length sets
        (:meth:`~planner.schedule.CycleSchedule.walks_from`); once every label
        is in, the schedule's last step is the cycle's end (the last robot
        home), and the base station need not wait for the latest one.
        """
        store, sch = self.core.store, self.core.schedule
        assert store is not None and sch is not None
        arrived = {label: h.step for label in store.labels() if label not in (MASTER, self.core.robot)
                   and (h := store.holding(label)).step is not None}
        walks = sch.walks_from(arrived)
        if walks != sch.walks:
            sch = CycleSchedule(sch.cycle, sch.start, sch.final, walks)
            self.core.retime(sch)
        return sch

    def absorb(self) -> None:
        """End of a cycle at the base station: merge the fragments received, note where robots are.

        After a regroup the survivors are home and the cycle lasted as long as
        it took them to get there.
        """
        core = self.core
        store, sch = core.store, core.schedule
        assert store is not None and sch is not None and self.station is not None
        received = {}
        for label in sorted(store.labels()):
            frag = store.fragment(label) if label not in (MASTER, core.robot) else None
            if frag is not None and label not in core.lost:
                received[label] = frag
        options: dict[str, Any] = {}
        if core.regroup:
            stay = self._settled()
            options = {"positions": {r: stay.get(r, self.station.home) for r in self.station.team},
                       "length": self.regroup_end() - sch.start}
        if sch.homeward and not core.regroup:
            options = {"walks": self.walks_told().walks}
        self.absorbed_at = time.monotonic()
        self.absorbed_start = sch.start
        for d in self.station.absorb(sch.cycle, received, **options):
            core.event("information", label=d.label, locations=len(received[d.label].locations), step=d.step)
