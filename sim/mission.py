"""Simulated exploration missions in discrete time, and their result (``cavex-mission/1``).

A mission runs in one process, against the ground truth of a
:class:`~sim.world.World`, without sleeping: one loop iteration is one mission
cycle of the base station.

Set-up. Every robot starts at the base location; the base station (robot
``base``) is the only master and the only static robot; every other robot
(``r1`` .. ``rN``) may explore; there are no collision constraints. At first
the base station knows only what it senses from where it stands.

The base station decides exactly as it does in ``cavex run``: through an
:class:`executive.robot.base_station.BaseStation` (its map and frontiers, the
planning state, when to send everyone home, the mission clock). One cycle:

1. the base station plans the cycle (:meth:`BaseStation.next_cycle`);
2. the pre-exploration plan runs: robots move as its trajectories say and its
   messages are delivered (who holds what: :func:`planner.check.holdings`);
3. each assigned robot explores beyond its frontier with Algorithm 1
   (:func:`executive.robot.exploration.explore`, on the pre problem's map and
   frontiers, which is what a robot carries) and is back at the frontier when
   its budget ends; the others wait;
4. the post-exploration plan runs; every robot label the base station holds
   at its end brings everything that robot has explored so far, which the
   base station merges (:meth:`BaseStation.absorb`).

In a homeward cycle (the ``cavex`` policy) steps 3 and 4 overlap: each robot
runs its part of the post plan (drive home, hand its label over) as soon as
its own walk, or its part of the pre plan, is done, by the schedule the
robots run (:class:`planner.schedule.CycleSchedule` with the walks), and the
cycle ends when the last robot is home. Its explorers swap maps as they
explore (:mod:`sim.field`, *Swaps* in :mod:`executive.robot.exploration`).

When the base station stops exploring (no frontier left, ``max_cycles``, or
no progress) its last plan brings every robot home (:mod:`planner.homing`).

Time. The mission clock counts mobility steps from the start of the first
plan. A timed cycle lasts ``timing.post_end`` steps of its
:class:`~planner.cycle_plan.CyclePlan` (a homeward one the schedule's ``last``,
at most that): without clusters that is pre + exploration
+ post one after the other (exploration lasts the budget when anybody
explores, 0 otherwise); with clusters each robot follows its cluster's clock
(:class:`planner.schedule.CycleSchedule`), so phases of different clusters overlap. Cycles
follow each other without gaps; steps count moves, not planning.
``data_seconds`` and ``mission_seconds`` put the planning back on the clock:
a cycle starts once it is planned, so each plan's solve time comes before it
(:func:`executive.robot.base_station.mission_seconds`), as on the real stack.
``steps`` of the result is the step at which the last fragment with news
reached the base station; ``home_step`` the step at which the homecoming
after it has the last robot home. ``transitions`` counts every move of the executed trace,
homecoming included.

Plans. ``plans[i]`` describes cycle ``i + 1``: ``horizon`` is the sum of the
pre- and post-exploration horizons (the exploration budget is not planned);
``ext_com`` / ``int_com`` count the messages of both plans between robots at
different locations (across communication edges) / at one location. The
homing plan is not a cycle: it is not in ``plans`` (its time is in
``planning_seconds_total``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any, Literal

from cavex import defaults
from cavex.errors import ExecutiveError, FieldError, InvalidInput, InvalidPlan, Violation
from executive.comm.store import MapFragment, union_fragments
from executive.robot.base_station import BaseStation, mission_seconds, plan_moves
from executive.robot.exploration import Exploration, explore
from executive.robot.policy import POLICIES, Policy
from planner.check import holdings
from planner.cycle import check_cycle, plan_cycle
from planner.cycle_plan import CyclePlan
from planner.network import Network
from planner.plan import Plan
from planner.problem import MASTER, Problem
from planner.schedule import CycleSchedule
from sim.field import explore_together
from sim.record import BASE_ROBOT, CycleRecord, MissionProgress, MissionTrace, robot_ids
from sim.result import LostData, MissionResult, PlanSummary, plan_summaries
from sim.scenario import Scenario
from sim.sensing import WorldSensing
from sim.sightings import note_arrivals, note_sightings
from sim.world import World

__all__ = [
    "BASE_ROBOT",
    "CycleRecord",
    "LostData",
    "Mission",
    "MissionProgress",
    "MissionResult",
    "MissionTrace",
    "PlanSummary",
    "plan_summaries",
    "robot_ids",
    "run_mission",
]


# --------------------------------------------------------------- the mission
class Mission:
    """One simulated mission; :meth:`run` plays it and returns its :class:`MissionResult`.

    Parameters
    ----------
    world
        The ground truth.
    robots
        Number of mobile robots (``r1`` .. ``rN``), at least 1.
    seed
        Reported in the result: it names which generated cave was explored.
        The simulation draws no random numbers; it is as repeatable as the
        plans (solver calls cut short by ``time_limit`` depend on the machine's
        load, and the planner may break ties between equally good plans
        differently from one process to the next).
    solver, time_limit, clusters
        Passed on to :func:`planner.cycle.plan_cycle` (``time_limit`` bounds
        each solver call).
    max_cycles
        Give up after this many cycles.
    exploration_steps
        Each explorer's budget per cycle, out and back (Algorithm 1).
    record
        Write a JSON-lines event log here (``None``: no log).
    progress
        Called with a :class:`MissionProgress` after every cycle.
    planner
        The cycle planner, called like :func:`planner.cycle.plan_cycle`
        (``state, solver=, time_limit=, clusters=``): to compare planners.
    policy
        ``cavex`` (the default) or ``paper``: how each cycle's exploration
        budget is set (:mod:`executive.robot.policy`).
    """

    def __init__(
        self,
        world: World,
        robots: int,
        seed: int | None = None,
        solver: str = "highs",
        time_limit: float | None = defaults.TIME_LIMIT,
        max_cycles: int = defaults.MAX_CYCLES,
        exploration_steps: int = defaults.EXPLORATION_STEPS,
        clusters: Literal["auto", "off"] | int = "auto",
        record: str | Path | None = None,
        progress: Callable[[MissionProgress], None] | None = None,
        planner: Callable[..., CyclePlan] = plan_cycle,
        policy: Policy = "cavex",
    ) -> None:
        errors = []
        if robots < 1:
            errors.append(("robots", f"a mission needs at least 1 robot (got {robots})"))
        if max_cycles < 1:
            errors.append(("max_cycles", f"must be >= 1 (got {max_cycles})"))
        if policy not in POLICIES:
            errors.append(("policy", f"expected one of {', '.join(POLICIES)}, got {policy!r}"))
        if exploration_steps < 0:
            errors.append(("exploration_steps", f"must be >= 0 (got {exploration_steps})"))
        if errors:
            raise InvalidInput("mission", [FieldError(p, m) for p, m in errors])
        self.world = world
        self.team = robot_ids(robots)
        self.seed = seed
        self.record = Path(record) if record is not None else None
        self.progress = progress
        self.sensing = WorldSensing(world)
        self.name = world.name or "world"
        self.station = BaseStation(
            BASE_ROBOT,
            self.team,
            world.base,
            name=self.name,
            exploration_steps=exploration_steps,
            solver=solver,
            time_limit=time_limit,
            max_cycles=max_cycles,
            clusters=clusters,
            planner=planner,
            policy=policy,
        )
        self.pos: dict[str, str] = {r: world.base for r in [BASE_ROBOT, *self.team]}
        self.trace = MissionTrace(world=world, robots=[BASE_ROBOT, *self.team], positions={r: [world.base] for r in self.pos})
        self.collected: dict[str, list[MapFragment]] = {r: [] for r in self.team}
        """Every fragment each robot explored: it offers all of them, in one label, until the base has them."""
        self._log: IO[str] | None = None
        self.schedule: CycleSchedule | None = None
        """The last cycle as it was executed (a homeward cycle's walks in it)."""

    @classmethod
    def from_scenario(cls, scenario: Scenario, world: World, **options: Any) -> Mission:
        """The mission ``cavex run`` would run for ``scenario`` (its faults aside: no radio here)."""
        return cls(
            world,
            scenario.robots,
            seed=scenario.seed,
            solver=scenario.planner.solver,
            time_limit=scenario.planner.time_limit,
            max_cycles=scenario.limits.max_cycles,
            exploration_steps=scenario.exploration_steps,
            clusters=scenario.planner.clusters,
            policy=scenario.policy,
            **options,
        )

    # ------------------------------------------------------------- helpers
    def exchange_step(self, cycle: int, robot: str, after_walk: bool = True) -> int | None:
        """The mission step, as ``cavex run`` counts it, of ``robot``'s first exchange in ``cycle``.

        ``after_walk``: its first once it rejoined the post plan (after it
        explored); else its first of the cycle. None: no such exchange, or no
        such cycle. ``cavex run`` starts each cycle one step after the last
        one ended, the simulator at the step it ended.
        """
        if not 1 <= cycle <= len(self.trace.cycles):
            return None
        record, cyc = self.trace.cycles[cycle - 1], self.station.cycles[cycle - 1]
        sch = CycleSchedule(cyc, walks=record.walks)
        if robot not in sch.robots:
            return None
        meet = sch.next_exchange(robot, sch.rejoin(robot) if after_walk else 0)
        return None if meet is None else record.start + (record.cycle - 1) + meet

    @property
    def reason(self) -> str:
        """Why the base station stopped exploring (for the summary and the event log)."""
        return self.station.reason

    @property
    def t(self) -> int:
        """The current mission step."""
        return self.trace.length

    def _event(self, event: str, at: int | None = None, **data: Any) -> None:
        """One line of the event log: mission step (default: now), event name, details."""
        if self._log is not None:
            line = {"t": self.t if at is None else at, "event": event, **data}
            self._log.write(json.dumps(line, separators=(",", ":")) + "\n")

    def _snapshot(self, net: Network) -> None:
        self.trace.known.append((self.t, frozenset(net.ids), frozenset(net.mobility.edges)))

    def _advance(self, moves: dict[str, list[str]], steps: int) -> None:
        """Append ``steps`` steps to the trace: robots in ``moves`` follow their paths, the others wait."""
        for r, path in self.trace.positions.items():
            p = moves.get(r)
            if p is None:
                path.extend([self.pos[r]] * steps)
            else:
                if p[0] != self.pos[r]:
                    raise ExecutiveError(f"robot {r!r} is at {self.pos[r]!r}, but its next path starts at {p[0]!r}")
                path.extend(p[1 : steps + 1])
                self.pos[r] = p[steps]

    def _play(self, problem: Problem, plan: Plan | None) -> list[dict[str, frozenset[str]]]:
        """Execute one phase's plan; returns who holds what after each of its steps."""
        if plan is None:
            return []
        t0 = self.t
        self._advance(plan.trajectories, plan.horizon)
        for c in plan.communications:
            self.trace.messages.append((t0 + c.t, c.sender, c.receiver, c.info))
        return holdings(problem, plan)

    def _report(self, cycle: int, known: int, frontiers: int, note: str = "") -> None:
        if self.progress is not None:
            total = len(self.world.network.ids)
            self.progress(MissionProgress(cycle=cycle, known=known, total=total, frontiers=frontiers, step=self.t, note=note))

    # --------------------------------------------------------------- cycles
    def _cycle(self, cyc: CyclePlan) -> list[Exploration]:
        """Execute one planned cycle; explorers carry the pre problem's map and frontiers, as robots do."""
        broken = check_cycle(cyc)
        if broken:
            raise InvalidPlan([Violation(0, f"cycle {cyc.cycle}: {line}") for line in broken])
        start = self.t
        timing = cyc.timing
        problem = cyc.pre.problem
        self._event(
            "plan",
            cycle=cyc.cycle,
            known=len(self.station.known()[0].ids),
            planned_on=len(problem.network.ids),
            frontiers=len(problem.frontiers),
            pre=timing.pre_end,
            exploration=timing.exploration_end - timing.exploration_start,
            post=timing.post_end - timing.post_start,
            explorers=[a.model_dump() for a in cyc.exploration],
            planning_seconds=cyc.planning_seconds,
        )
        frontier_ids = [f.location for f in problem.frontiers]
        planned = CycleSchedule(cyc)
        walks = explore_together(self.sensing, self.world.network, cyc.exploration, problem.network, frontier_ids,
                                 {a.robot: planned.group(a.robot) for a in cyc.exploration}, swaps=planned.homeward,
                                 courier_after=cyc.courier_after)
        schedule = CycleSchedule(cyc, walks={w.robot: w.end for w in walks})  # a homeward cycle's robots do not wait
        self.schedule = schedule
        paths = schedule.paths({w.robot: w.path for w in walks})
        for a, w in zip(cyc.exploration, walks, strict=True):
            note_sightings(self.trace.sightings, w, start + a.start)
            self.trace.exploring.update((w.robot, start + a.start + s) for s in range(_walk_steps(w.path, a.steps)))
        self._await(start, problem, cyc.pre.plan if cyc.pre.plan is not None else None, schedule.last)
        self.trace.plan_waits.append((start, cyc.planning_seconds))
        for k in range(schedule.last + 1):  # the schedule's messages, each at its cycle step
            for c in schedule.messages(k).communications:
                self.trace.messages.append((start + k, c.sender, c.receiver, c.info))
        self._advance(paths, schedule.last)
        ends = [schedule.rejoin(a.robot) for a in cyc.exploration]
        post_start = min(ends, default=timing.post_start) if schedule.homeward else timing.post_start
        self.trace.phases += [
            (cyc.cycle, "pre", start, start + timing.pre_end),
            (cyc.cycle, "exploration", start + timing.exploration_start,
             start + (max(ends, default=timing.exploration_end) if schedule.homeward else timing.exploration_end)),
            (cyc.cycle, "post", start + post_start, start + schedule.last),
        ]
        for w in walks:
            self.collected[w.robot].append(w.fragment)
            self._event(
                "explore",
                at=start + cyc.explorer(w.robot).start,  # type: ignore[union-attr]
                robot=w.robot,
                frontier=w.frontier,
                index=w.index,
                steps=w.steps,
                moves=w.moves,
                sensed=len(w.fragment.explored),
                seen=len(w.fragment.locations),
            )
        return walks

    def _received(self, cyc: CyclePlan) -> dict[str, MapFragment]:
        """The labels the base station holds at the end of the cycle, each with all its robot has collected."""
        phase = cyc.post if cyc.post.plan is not None else cyc.pre
        held = holdings(phase.problem, phase.plan)[-1][BASE_ROBOT] if phase.plan is not None else frozenset()
        return {r: union_fragments(r, self.collected[r]) for r in self.team if r in held and self.collected[r]}

    def run(self) -> MissionResult:
        """Play the mission to its end and return its result."""
        began = time.perf_counter()
        if self.record is not None:
            self.record.parent.mkdir(parents=True, exist_ok=True)
            self._log = self.record.open("w", encoding="utf-8")
        try:
            return self._run(began)
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None

    def _run(self, began: float) -> MissionResult:
        total = len(self.world.network.ids)
        station = self.station
        self._event("start", world=self.name, robots=len(self.team), seed=self.seed, locations=total)
        first = explore(self.sensing, BASE_ROBOT, self.world.base, 0, 0)
        station.sense(first.fragment)
        note_sightings(self.trace.sightings, first, 0)
        note_arrivals(self.trace.arrivals, first.fragment, 0)
        net, frontiers = station.known()
        self._snapshot(net)
        self._report(0, len(net.ids), len(frontiers), "base station sensed its surroundings")
        while True:
            cyc = station.next_cycle()
            if station.over:
                break
            before = (frozenset(net.ids), frozenset(net.mobility.edges))
            walks = self._cycle(cyc)
            received = self._received(cyc)
            assert self.schedule is not None
            for d in station.absorb(cyc, received, walks=self.schedule.walks):
                self._event("deliver", at=d.step, label=d.label)
                note_arrivals(self.trace.arrivals, received[d.label], d.step)
            net, frontiers = station.known()
            if (frozenset(net.ids), frozenset(net.mobility.edges)) != before:
                self._snapshot(net)
            self._summarise(cyc, walks, len(net.ids), len(frontiers))
            self._report(cyc.cycle, len(net.ids), len(frontiers))
        cycles = len(station.cycles)
        self._event("stop", reason=station.reason, cycles=cycles, known=len(net.ids), frontiers=len(frontiers))
        self._go_home(station.homing)  # type: ignore[arg-type]
        return self._result(net, frontiers, time.perf_counter() - began)

    def _summarise(self, cyc: CyclePlan, walks: list[Exploration], known: int, frontiers: int) -> None:
        summary = plan_summaries([cyc])[0]
        timing = cyc.timing
        self.trace.cycles.append(
            CycleRecord(
                cycle=cyc.cycle,
                start=self.trace.phases[-3][2],
                length=self.schedule.last if self.schedule is not None else timing.post_end,
                pre=timing.pre_end,
                exploration=timing.exploration_end - timing.exploration_start,
                post=timing.post_end - timing.post_start,
                explorers=len(cyc.exploration),
                plan_moves=plan_moves(cyc),
                exploration_moves=sum(w.moves for w in walks),
                ext_com=summary.ext_com,
                int_com=summary.int_com,
                planning_seconds=cyc.planning_seconds,
                known_after=known,
                frontiers_after=frontiers,
                walks=dict(self.schedule.walks) if self.schedule is not None else {},
            )
        )

    def _await(self, start: int, problem: Problem, plan: Plan | None, length: int) -> None:
        """Note the steps from ``start`` at which each robot does not hold the plan ``m`` yet (all ``length`` without a plan)."""
        held = holdings(problem, plan) if plan is not None else []
        for r in self.team:
            got = next((t for t, h in enumerate(held) if MASTER in h.get(r, ())), length)
            self.trace.awaiting.update((r, start + t) for t in range(got))

    def _go_home(self, homing: CyclePlan) -> None:
        """Play the homing plan: every robot drives back to the base (information-consistently)."""
        began = self.t
        self._await(began, homing.pre.problem, homing.pre.plan, homing.pre.plan.horizon if homing.pre.plan else 0)
        self.trace.plan_waits.append((began, homing.planning_seconds))
        self._play(homing.pre.problem, homing.pre.plan)
        self.station.absorb(homing, {})
        self.trace.phases.append((homing.cycle, "home", began, self.t))
        self._event("home", steps=self.t - began, stranded=self.station.stranded)

    def _result(self, net: Network, frontiers: list[str], wall: float) -> MissionResult:
        total = len(self.world.network.ids)
        lost = [
            LostData(label=r, reason=f"what robot {r!r} explored never reached the base station")
            for r in self.team
            if self.collected[r] and self.station.news(union_fragments(r, self.collected[r]))
        ]
        known = len(net.ids)
        result = MissionResult(
            world=self.name,
            robots=len(self.team),
            seed=self.seed,
            locations_total=total,
            locations_known_at_base=known,
            complete=known == total and not frontiers,
            robots_home=all(self.pos[r] == self.world.base for r in self.team),
            steps=self.station.steps,
            home_step=self.station.home_step,
            data_seconds=mission_seconds(self.station.steps, self.world.step_seconds, self.station.data_planning_seconds),
            mission_seconds=mission_seconds(self.station.home_step, self.world.step_seconds, self.station.planning_seconds),
            cycles=len(self.station.cycles),
            transitions={r: self.trace.moves(r) for r in self.team},
            plans=plan_summaries(self.station.cycles),
            planning_seconds_total=round(self.station.planning_seconds, 4),
            wall_seconds=round(wall, 4),
            lost_data=lost,
            events=str(self.record) if self.record is not None else None,
        )
        if self._log is not None:
            from sim.activity import activity_events, clock_event

            for e in [*activity_events(self.trace.activity()),
                      clock_event(self.t, self.world.step_seconds, self.trace.plan_waits)]:
                self._event(e.pop("event"), at=e.pop("t"), **e)
        self._event("end", **{k: v for k, v in result.model_dump(mode="json").items() if k not in ("plans", "transitions")})
        return result


def _walk_steps(path: Sequence[str], budget: int) -> int:
    """Steps of an exploration walk until it is back at its frontier for good (at least the first sensing)."""
    frontier = path[0]
    last = max((i for i, p in enumerate(path) if p != frontier), default=0)
    return min(budget, max(1, last + 1)) if budget > 0 else 0


def run_mission(
    world: World,
    robots: int,
    seed: int | None = None,
    solver: str = "highs",
    time_limit: float | None = defaults.TIME_LIMIT,
    max_cycles: int = defaults.MAX_CYCLES,
    exploration_steps: int = defaults.EXPLORATION_STEPS,
    progress: Callable[[MissionProgress], None] | None = None,
    record: str | Path | None = None,
    clusters: Literal["auto", "off"] | int = "auto",
    policy: Policy = "cavex",
) -> MissionResult:
    """Simulate an exploration mission and return its result (see the module docstring).

    ``record`` is the path of the JSON-lines event log to write (``None``: none).
    Use :class:`Mission` directly to keep the executed trace.
    """
    return Mission(
        world,
        robots,
        seed=seed,
        solver=solver,
        time_limit=time_limit,
        max_cycles=max_cycles,
        exploration_steps=exploration_steps,
        clusters=clusters,
        record=record,
        progress=progress,
        policy=policy,
    ).run()
