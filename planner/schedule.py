"""The one schedule by which a cycle plan is executed (the rules of :mod:`planner.cycle`).

A :class:`~planner.cycle_plan.CyclePlan` holds two whole-network plans and the
clocks that join them.  Who stands where at cycle step ``k``, who drives,
which messages go, who explores when and when an explorer rejoins follow
from the rules in the :mod:`planner.cycle` docstring; :class:`CycleSchedule`
is those rules, written once.  The robot runtime, the simulator, the base
station's delivery clock and the reconstruction of what was executed all
read a cycle through it, so they cannot disagree.

For every robot ``r`` (its cluster is the one it stands in at the end of the
pre plan, :meth:`~planner.cycle_plan.CyclePlan.cluster_of`):

* cycle steps ``0 .. pre_done(r)``: pre-plan step ``k``;
* an explorer's window ``start .. start + steps``: Algorithm 1's walk (the
  plans say it waits at its frontier);
* cycle steps ``rejoin(r) .. last``: post-plan step ``k - timing.post_start``;
* any other step: it waits where the pre plan left it (both plans say so).

A *homeward* cycle (``cycle.homeward``, :func:`planner.phases.homeward_plan`)
makes nobody wait for the clock: its post plan has each robot drive home and
each explorer hand its label to the static base station, with no message
between robots, so each robot runs its own part of the post plan as soon as
the rest of its cycle is done:

* an explorer rejoins when its walk is back at its frontier for good, cycle
  step ``start + w`` for a walk of ``w >= 1`` steps (``walks``; not known
  before the walk, when the schedule takes the whole budget, the latest it
  can be);
* every other robot rejoins the step after its cluster's ``pre_end`` (a
  step is in one phase only);
* robot ``r`` executes post-plan step ``t`` at cycle step ``rejoin(r) + t``,
  messages included, and the cycle lasts until the last robot is home.

Example
-------
>>> sched = CycleSchedule(cycle)                       # doctest: +SKIP
>>> sched.position("r1", 3), sched.move("r1", 3)       # doctest: +SKIP
('v7', 'v8')
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from cavex.errors import InvalidPlan, Violation
from planner.check import holdings
from planner.cycle_plan import Assignment, CyclePlan
from planner.durations import arc_steps
from planner.plan import Communication, Plan, settled_from

__all__ = ["Activity", "CycleSchedule", "StepMessages"]

Activity = Literal["pre", "exploration", "post", "wait"]
"""What a robot does at a cycle step."""


@dataclass(frozen=True)
class StepMessages:
    """The messages of one cycle step, retimed to it, with what the plans assume about them.

    ``positions`` is where every robot stands at the step; ``named`` the
    leaders the plans name there (location -> robot).
    """

    communications: list[Communication]
    positions: dict[str, str]
    named: dict[str, str]


class CycleSchedule:
    """One cycle plan as it is executed, cycle step by cycle step.

    Parameters
    ----------
    cycle
        The cycle plan.
    start
        The mission step of cycle step 0 (for :meth:`global_step`).
    final
        Whether this is the plan that ends the mission (the homing plan).
    walks
        In a homeward cycle: the explorers' walks known so far, as steps
        until each was back at its frontier for good (the others take their
        whole budget).

    Raises
    ------
    InvalidPlan
        (rule 0, the cycle's rules) if the plans contradict the rules: a robot that does not end the pre
        plan where the post plan starts it, or an explorer the plans do not keep
        at its frontier through its exploration window.
    """

    def __init__(self, cycle: CyclePlan, start: int = 0, final: bool = False,
                 walks: Mapping[str, int] | None = None) -> None:
        self.cycle = cycle
        self.start = start
        self.final = final
        self.timing = cycle.timing
        self.pre: Plan | None = cycle.pre.plan
        self.post: Plan | None = cycle.post.plan
        self.post_start = self.timing.post_start
        self.homeward = cycle.homeward and self.post is not None
        self.walks: dict[str, int] = dict(walks or {}) if self.homeward else {}
        self.last = self.timing.post_end if self.post is not None else self.timing.pre_end
        """The cycle's last step."""
        self._explorers = {a.robot: a for a in cycle.exploration}
        self._steps = {arc: d for phase in (cycle.pre, cycle.post) for arc, d in arc_steps(phase.problem.network).items()}
        """Arcs whose move takes more than one step (:mod:`planner.durations`)."""
        self._longest = max(self._steps.values(), default=1)
        self._pre_done: dict[str, int] = {}
        self._rejoin: dict[str, int] = {}
        horizon = self.pre.horizon if self.pre is not None else 0
        for robot in self.robots:
            c = cycle.cluster_of(robot)
            a = self._explorers.get(robot)
            self._pre_done[robot] = min(c.pre_end, horizon) if c is not None else horizon
            if a is not None and self.homeward:  # the step after its walk's last, after its last of the pre plan
                self._rejoin[robot] = a.start + max(1, min(self.walks.get(robot, a.steps), a.steps))
            elif a is not None:
                self._rejoin[robot] = a.start + a.steps
            elif self.homeward:
                self._rejoin[robot] = self._pre_done[robot] + 1
            else:
                self._rejoin[robot] = max(c.post_start, self.post_start) if c is not None else self.post_start
        self._offset = {r: (self._rejoin[r] if self.homeward else self.post_start) for r in self.robots}
        """Cycle step of each robot's post-plan step 0."""
        if self.homeward:
            self.last = max((self.done_at(r) for r in self.robots), default=self.last)
        self._validate()

    # ------------------------------------------------------------ the clock
    @property
    def robots(self) -> list[str]:
        """Every robot of the cycle's plans."""
        plan = self.pre if self.pre is not None else self.post
        return list(plan.trajectories) if plan is not None else []

    @property
    def end(self) -> int:
        """The mission step of the cycle's last step."""
        return self.start + self.last

    def end_for(self, robot: str) -> int:
        """The mission step at which the cycle ends for ``robot``.

        In a homeward cycle a robot is done once it is home (:meth:`done_at`);
        the base station's part is the whole cycle, until the last robot is
        home. Otherwise the cycle's last step, for everyone.
        """
        if not self.homeward or robot == self.cycle.base_robot:
            return self.end
        return self.start + self.done_at(robot)

    def global_step(self, k: int) -> int:
        """Mission step of cycle step ``k``."""
        return self.start + k

    def cycle_step(self, step: int) -> int:
        """Cycle step of mission step ``step``."""
        return step - self.start

    def post_offset(self, robot: str) -> int:
        """The cycle step of ``robot``'s post-plan step 0 (``timing.post_start`` but in a homeward cycle)."""
        return self._offset[robot]

    def post_step(self, k: int) -> int:
        """Post-plan step of cycle step ``k`` (negative before the post plan starts)."""
        return k - self.post_start

    # ------------------------------------------------------------ each robot
    def pre_done(self, robot: str) -> int:
        """The last cycle step at which ``robot`` follows the pre plan (its cluster's ``pre_end``)."""
        return self._pre_done[robot]

    def rejoin(self, robot: str) -> int:
        """The cycle step from which ``robot`` follows the post plan."""
        return self._rejoin[robot]

    def done_at(self, robot: str) -> int:
        """The cycle step from which ``robot`` has nothing left to do in the cycle (home, in a homeward cycle)."""
        if not self.homeward:
            return self.last
        assert self.post is not None
        messages = [self._offset[c.sender] + c.t for c in self.post.communications if robot in (c.sender, c.receiver)]
        return max([self._offset[robot] + settled_from(self.post.trajectories[robot]), *messages])

    def with_walk(self, robot: str, steps: int) -> CycleSchedule:
        """This schedule once explorer ``robot``'s walk is known to have taken ``steps`` (homeward cycles; else itself)."""
        if not self.homeward:
            return self
        return CycleSchedule(self.cycle, self.start, self.final, {**self.walks, robot: steps})

    def walks_from(self, arrived: Mapping[str, int]) -> dict[str, int]:
        """The explorers' walks, read off the mission steps at which their labels reached the base station.

        In a homeward cycle explorer ``e`` hands its label over at post-plan
        step ``t``, which it executes at cycle step ``a.start + max(1, w) + t``
        after a walk of ``w`` steps: the step of the label's arrival tells ``w``
        (a walk of 0 steps reads as 1, which rejoins alike). Labels not arrived
        (or cycles not homeward) give nothing.
        """
        if not self.homeward:
            return {}
        assert self.post is not None
        out = {}
        for c in self.post.communications:
            a = self._explorers.get(c.sender)
            step = arrived.get(c.info)
            if a is not None and c.info == c.sender and step is not None:
                out[c.sender] = min(a.steps, max(0, step - self.start - a.start - c.t))
        return out

    def group(self, robot: str) -> int:
        """How many explorers share ``robot``'s frontier in a homeward cycle, who split its forks among them.

        0 elsewhere: the paper's Algorithm 1, whose robots split at forks only
        by index (:class:`executive.robot.exploration.Explorer`).
        """
        a = self._explorers.get(robot)
        if not self.homeward or a is None:
            return 0
        return sum(1 for b in self._explorers.values() if b.frontier == a.frontier)

    def exploration(self, robot: str) -> Assignment | None:
        """The robot's exploration assignment (its window is ``start .. start + steps``), if any."""
        return self._explorers.get(robot)

    def stand(self, robot: str) -> str:
        """Where the pre plan leaves ``robot`` (where the post plan starts it)."""
        if self.pre is not None:
            return self.pre.trajectories[robot][self.pre.horizon]
        assert self.post is not None
        return self.post.trajectories[robot][0]

    def activity(self, robot: str, k: int) -> Activity:
        """What ``robot`` does at cycle step ``k`` (an explorer's window ends where it rejoins)."""
        a = self._explorers.get(robot)
        if self.pre is not None and k <= self._pre_done[robot]:
            return "pre"
        if self.post is not None and k >= self._rejoin[robot]:
            return "post"
        if a is not None and a.start <= k <= a.start + a.steps:
            return "exploration"
        return "wait"

    def position(self, robot: str, k: int) -> str:
        """Where ``robot`` stands at cycle step ``k`` by the plans (an explorer's frontier while it explores)."""
        doing = self.activity(robot, k)
        if doing == "pre":
            assert self.pre is not None
            return self.pre.trajectories[robot][min(k, self.pre.horizon)]
        if doing == "post":
            assert self.post is not None
            return self.post.trajectories[robot][min(k - self._offset[robot], self.post.horizon)]
        if doing == "exploration":
            return self._explorers[robot].frontier
        return self.stand(robot)

    def move(self, robot: str, k: int) -> str | None:
        """Where ``robot`` leaves for after cycle step ``k`` (None: it stays, or is inside a passage).

        A move of d steps that arrives at step s leaves after step s - d
        (:mod:`planner.durations`); every other move after the step before it.
        """
        if k >= self.last:
            return None
        here = self.position(robot, k)
        longest = self._longest
        for s in range(k + 1, min(self.last, k + longest) + 1):
            there = self.position(robot, s)
            if there != here:
                return there if s - self._steps.get((here, there), 1) == k else None
        return None

    def paths(self, walks: Mapping[str, Sequence[str]]) -> dict[str, list[str]]:
        """Every robot's positions at cycle steps ``0 .. last``, explorers along their walks.

        ``walks[r][i]`` is where explorer ``r`` is ``i`` steps into its window.

        Raises
        ------
        InvalidPlan
            if a walk does not end at its explorer's frontier.
        """
        out: dict[str, list[str]] = {}
        for robot in self.robots:
            a = self._explorers.get(robot)
            path = []
            for k in range(self.last + 1):
                if a is not None and self.activity(robot, k) == "exploration":
                    path.append(walks[robot][k - a.start])
                else:
                    path.append(self.position(robot, k))
            end = walks[robot][self._rejoin[robot] - a.start] if a is not None else None
            if a is not None and (walks[robot][-1] != a.frontier or end != a.frontier):
                raise _broken(
                    robot, f"cycle {self.cycle.cycle}: robot {robot!r} ends its exploration at {end!r}, "
                    f"not at its frontier {a.frontier!r}"
                )
            out[robot] = path
        return out

    # ------------------------------------------------------------ messages
    def phase_step(self, phase: Literal["pre", "post"], robot: str, t: int) -> int | None:
        """The cycle step at which ``robot`` executes step ``t`` of ``phase``'s plan.

        None where that plan step falls outside the robot's part of the plan:
        the plan has it waiting there, where its previous step left it.
        """
        if phase == "pre":
            return t if t <= self._pre_done[robot] else None
        k = self._offset[robot] + t
        return k if k >= self._rejoin[robot] else None

    def messages(self, k: int) -> StepMessages:
        """The messages of cycle step ``k`` from both plans, retimed to ``k``."""
        comms: list[Communication] = []
        named: dict[str, str] = {}
        for plan, t in ((self.pre, k), (self.post, k - self.post_start)):
            if plan is None:
                continue
            if plan is self.post and self.homeward:  # each sender's part runs on its own clock
                comms += [c.model_copy(update={"t": k}) for c in plan.communications if self._offset[c.sender] + c.t == k]
                continue
            if not 0 <= t <= plan.horizon:
                continue
            comms += [c.model_copy(update={"t": k}) for c in plan.communications if c.t == t]
            named.update((plan.leaders or {}).get(str(t), {}))
        positions = {r: self.position(r, k) for r in self.robots}
        return StepMessages(comms, positions, named)

    def next_exchange(self, robot: str, k: int) -> int | None:
        """The first cycle step from ``k`` on at which ``robot`` sends or receives a message (None: none is left)."""
        return next((j for j in range(k, self.last + 1)
                     if any(robot in (c.sender, c.receiver) for c in self.messages(j).communications)), None)

    def arrivals(self, robot: str) -> dict[str, int]:
        """Cycle step at which ``robot`` first holds each label, counted in post-exploration where it gets it there.

        What robots explore travels in post-exploration; a label that reaches
        ``robot`` only in pre-exploration counts from there.
        """
        out: dict[str, int] = {}
        if self.homeward:  # messages on their senders' clocks
            assert self.post is not None
            for c in sorted(self.post.communications, key=lambda c: self._offset[c.sender] + c.t):
                if c.receiver == robot:
                    out.setdefault(c.info, self._offset[c.sender] + c.t)
        for phase, offset in ((self.cycle.post, self.post_start), (self.cycle.pre, 0)):
            if phase.plan is None or (self.homeward and phase is self.cycle.post):
                continue
            for t, held in enumerate(holdings(phase.problem, phase.plan)):
                for label in held.get(robot, ()):
                    out.setdefault(label, offset + t)
        return out

    # ------------------------------------------------------------ checks
    def _validate(self) -> None:
        for robot in self.robots:
            if self.pre is not None and self.post is not None and self.post.trajectories[robot][0] != self.stand(robot):
                raise _broken(
                    robot, f"cycle {self.cycle.cycle}: robot {robot!r} ends the pre plan at {self.stand(robot)!r} "
                    f"but starts the post plan at {self.post.trajectories[robot][0]!r}"
                )
            a = self._explorers.get(robot)
            if a is None:
                continue
            back = self._rejoin[robot]
            ends = (self.position(robot, a.start), self.position(robot, min(self.last, back)))
            if ends != (a.frontier, a.frontier):
                raise _broken(
                    robot, f"cycle {self.cycle.cycle}: robot {robot!r} explores from {a.frontier!r} at cycle steps "
                    f"{a.start}..{back}, but the plans have it at {ends[0]!r} and {ends[1]!r}"
                )


def _broken(robot: str, message: str) -> InvalidPlan:
    """A cycle plan that breaks the cycle's rules (rule 0: how ``cavex plan-cycle`` numbers what check_cycle finds)."""
    return InvalidPlan([Violation(0, message, robots=(robot,))])
