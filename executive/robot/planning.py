"""The base station's part of a robot: its knowledge at the start, planning each cycle, absorbing what came back.

Part of :class:`~executive.robot.runtime.RobotRuntime` (split by concern; the state is
:class:`~executive.robot.state.RobotState`); the decisions are :class:`~executive.robot.base_station.BaseStation`'s.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from executive.robot.state import RobotState
from executive.robot.vigil import checked_in, first_step, settled, waiting_since
from planner.problem import MASTER
from planner.schedule import CycleSchedule

__all__ = ["BasePlanning"]

log = logging.getLogger("cavex.robot")


class BasePlanning(RobotState):
    """The base station's planning: start, each cycle's plan, absorbing the cycle, regrouping after a loss."""

    def regroup_end(self) -> int:
        """The last global step of a regrouped cycle: ours, or the latest a survivor reported."""
        assert self.schedule is not None
        steps = [self.global_step(), self.schedule.end] + [r[1] for r in self.reports.values() if r[1] is not None]
        return max(steps)

    def regrouped(self) -> bool:
        """Base station: whether every survivor waits for a plan where the base station knows (or the wait timed out).

        With no survivor left but robots given up, it waits for one of them to
        come back (up to ``regroup_timeout``): a robot silent while the world,
        its radio, was down is alive, and a cycle planned for nobody would end
        the mission with frontiers open.
        """
        assert self.station is not None and self.regroup_since is not None
        since = self.regroup_since
        done = checked_in(self) | set(settled(self))  # finished the last plan at home; wait where the base knows
        missing = [r for r in self.station.team if r not in done]
        nobody = not self.station.team and bool(self.station.lost) and not self.station.finished
        if nobody and time.monotonic() - since <= self.config.regroup_timeout:
            return False
        if not missing:
            self.event("regrouped", cycle=self.cycle, team=list(self.station.team), waiting=settled(self))
            return True
        if time.monotonic() - since > self.config.regroup_timeout:
            self.event("regroup_timeout", missing=missing)
            why = f"did not come home within {self.config.regroup_timeout:g} s after a loss"
            self.station.lose(set(missing), self.cycle, why)
            return True
        return False

    def initial_knowledge(self, team: list[str]) -> None:
        """The base station's start: it knows only what it sees from where it stands."""
        from executive.robot.base_station import BaseStation

        cfg = self.config
        self.station = BaseStation(
            self.robot,
            [r for r in team if r != self.robot],
            self.body.position(),
            name=cfg.mission,
            exploration_steps=cfg.exploration_steps,
            policy=cfg.policy,
            solver=cfg.solver,
            time_limit=cfg.time_limit,
            max_cycles=cfg.max_cycles,
            clusters=cfg.clusters,
        )
        self.station.sense(self.body.sense())

    def plan(self) -> dict[str, Any]:
        """COPS: the next cycle's plan, or the homing plan once the base station stops exploring."""
        assert self.station is not None
        began = time.perf_counter()
        self.next_start = first_step(self, self.next_start)
        self.station.wait_at({**self.behind(), **waiting_since(self, self.absorbed_at)})
        cyc = self.reporting(self.station.next_cycle)
        self.planned_at = time.monotonic()
        final = self.station.over
        mapped, frontiers = self.station.known()
        self.event("planned", cycle=self.cycle, final=final, seconds=round(time.perf_counter() - began, 3),
                   explorers=[a.robot for a in cyc.exploration], reason=self.station.reason or None,
                   known=len(mapped.ids), frontiers=len(frontiers))
        return {"plan": cyc.model_dump(mode="json", by_alias=True), "start": self.next_start, "final": final,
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
        waiting = waiting_since(self, self.planned_at + self.config.heartbeat_interval + self.vigil.grace)
        return {r: at for r, at in waiting.items() if (self.reports[r][1] or 0) < self.absorbed_start}

    def walks_told(self) -> CycleSchedule:
        """Base station, homeward cycle: its schedule with the walks the labels that arrived tell (it is kept).

        An explorer's label arrives at the step its walk's length sets
        (:meth:`~planner.schedule.CycleSchedule.walks_from`); once every label
        is in, the schedule's last step is the cycle's end (the last robot
        home), and the base station need not wait for the latest one.
        """
        assert self.store is not None and self.schedule is not None
        sch = self.schedule
        arrived = {label: h.step for label in self.store.labels() if label not in (MASTER, self.robot)
                   and (h := self.store.holding(label)).step is not None}
        walks = sch.walks_from(arrived)
        if walks != sch.walks:
            self.schedule = sch = CycleSchedule(sch.cycle, sch.start, sch.final, walks)
        return sch

    def absorb(self) -> None:
        """End of a cycle at the base station: merge the fragments received, note where robots are.

        After a regroup the survivors are home and the cycle lasted as long as
        it took them to get there.
        """
        assert self.store is not None and self.schedule is not None and self.station is not None
        received = {}
        for label in sorted(self.store.labels()):
            frag = self.store.fragment(label) if label not in (MASTER, self.robot) else None
            if frag is not None and label not in self.lost:
                received[label] = frag
        options: dict[str, Any] = {}
        if self.regroup:
            stay = settled(self)
            options = {"positions": {r: stay.get(r, self.station.home) for r in self.station.team},
                       "length": self.regroup_end() - self.schedule.start}
        if self.schedule.homeward and not self.regroup:
            options = {"walks": self.walks_told().walks}
        self.absorbed_at = time.monotonic()
        self.absorbed_start = self.schedule.start
        for d in self.station.absorb(self.schedule.cycle, received, **options):
            self.event("information", label=d.label, locations=len(received[d.label].locations), step=d.step)
