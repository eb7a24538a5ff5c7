"""The suspicion rule over a robot's teammates, as a state machine on one clock: suspect, cleared, lost, put off.

:class:`Vigil` keeps when each teammate was last heard and whom the plan expects now, and judges them
(:class:`Verdict`). What the rule decides are values (:data:`Decision`): a teammate :class:`Suspect`,
:class:`Cleared`, given up (:class:`Loss`), :class:`Returned`, or the mission over (:class:`MissionOver`); the
runtime acts on them. The rule itself, and what it reads, is :mod:`executive.robot.vigil` (which re-exports
these names).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

__all__ = ["Cleared", "Decision", "Loss", "MissionOver", "Returned", "Suspect", "Verdict", "Vigil"]


@dataclass(frozen=True)
class Loss:
    """A decision of vigil's: give the cycle up, and these teammates for lost (none: only the cycle), for ``reason``.

    :func:`~executive.robot.vigil.keep_watch` and :func:`~executive.robot.vigil.hear` return them; the
    runtime acts on each (:meth:`~executive.robot.runtime.RobotRuntime.lose`), in order. A later judgement of
    the same look sees the robot as the loss leaves it (:meth:`~executive.robot.vigil.Sight.after`).
    """

    robots: frozenset[str]
    reason: str


@dataclass(frozen=True)
class MissionOver:
    """A decision of vigil's: this robot ends its mission on its own, for ``reason``.

    See :func:`~executive.robot.vigil.home_after_last_plan`.

    The runtime acts on it (:meth:`~executive.robot.runtime.RobotRuntime.end_alone`): no plan will
    come, and nobody is left to hand anything to.
    """

    reason: str


@dataclass(frozen=True)
class Suspect:
    """A decision of vigil's: ``teammate`` is suspect, silent ``silent`` seconds while the plan expects it.

    ``deferred``: it would be lost now, but a partner may hold it up, so its loss is put off (:meth:`Vigil.defer`).
    The runtime logs it.
    """

    teammate: str
    silent: float
    deferred: bool = False


@dataclass(frozen=True)
class Cleared:
    """A decision of vigil's: ``teammate`` is no longer suspect (``heard``: it was heard; else no longer expected)."""

    teammate: str
    heard: bool


@dataclass(frozen=True)
class Returned:
    """A decision of vigil's: ``teammate``, given up, was heard again, and is counted on again.

    At the base station, ``at`` is where it waits for a plan (at ``step``), on the base station's map: it takes
    it back there (:meth:`~executive.robot.planning.BasePlanning.rejoin`). Elsewhere ``at`` is None.
    """

    teammate: str
    at: str | None = None
    step: int | None = None


Decision = Suspect | Cleared | Loss | Returned | MissionOver
"""What one look at the team decides (:func:`~executive.robot.vigil.keep_watch`), in the order to act on it."""


@dataclass
class Verdict:
    """What one look at the team found: teammates newly suspect, cleared of suspicion, lost."""

    suspected: list[str] = field(default_factory=list)
    cleared: list[str] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)


class Vigil:
    """One robot's watch over its teammates (the rule of the module docstring); times on one monotonic clock.

    Parameters
    ----------
    robot
        this robot's id.
    team
        every robot of the mission; each counts as heard at ``now`` (the start).
    grace
        seconds of silence, while contact is expected, after which a teammate is suspect.
    lost_after
        seconds a suspicion lasts before the teammate is lost.
    now
        the clock's time at the start.
    """

    def __init__(self, robot: str, team: Iterable[str], *, grace: float, lost_after: float, now: float) -> None:
        self.robot = robot
        self.grace = grace
        self.lost_after = lost_after
        self.heard_at: dict[str, float] = {r: now for r in team if r != robot}
        """When each teammate was last heard over the radio."""
        self.expected: dict[str, float] = {}
        """Teammates the plan expects contact with now, each since when."""
        self.suspects: dict[str, float] = {}
        """Suspect teammates, each since when."""
        self.plan_since: float | None = None
        """When this robot began to wait for the next cycle's plan (None: it holds one)."""
        self.deferred: set[str] = set()
        self.cycle: int | None = None
        """The cycle whose plan :attr:`deferred` is about."""
        """Teammates whose loss was put off once this cycle (:meth:`defer`)."""

    def heard(self, robot: str, now: float) -> None:
        """A sign of life of ``robot``: a message of its that the radio forwarded."""
        if robot != self.robot:
            self.heard_at[robot] = max(now, self.heard_at.get(robot, now))

    def silence(self, robot: str, now: float) -> float:
        """Seconds since ``robot`` was last heard (infinite if never)."""
        at = self.heard_at.get(robot)
        return float("inf") if at is None else now - at

    def expect(self, partners: Mapping[str, float]) -> None:
        """The teammates the plan expects contact with now, each since when (replaces the last call's)."""
        self.expected = {r: since for r, since in partners.items() if r != self.robot}

    def quiet_since(self, robot: str) -> float:
        """Since when an expected teammate has been silent: the later of the expectation's start and its last sign."""
        since = self.expected[robot]
        return max(since, self.heard_at.get(robot, since))

    def defer(self, robot: str, now: float, hold: float) -> bool:
        """Put off the loss of ``robot`` once: it may be held up by a teammate that is silent too.

        It is then lost ``hold`` seconds from now (:func:`hold_up`: the time it
        needs to give that one up and come into range), or ``lost_after``
        after nobody holds it up any more (:meth:`release`), whichever comes
        first. False if it was put off already (since the last :meth:`new_cycle`).
        """
        if robot in self.deferred:
            return False
        self.deferred.add(robot)
        self.suspects[robot] = now + hold - self.lost_after
        return True

    def release(self, robot: str, now: float) -> None:
        """A teammate whose loss was put off is no longer held up: lost ``lost_after`` from now at the latest."""
        if robot in self.suspects:
            self.suspects[robot] = min(self.suspects[robot], now)

    def new_cycle(self) -> None:
        """A new cycle plan: every teammate may be put off once again."""
        self.deferred.clear()

    def judge(self, now: float) -> Verdict:
        """Look at every expected teammate: who is suspect now, who is no longer, who is lost."""
        out = Verdict()
        for robot in list(self.suspects):
            if robot not in self.expected or now - self.quiet_since(robot) < self.grace:
                del self.suspects[robot]
                out.cleared.append(robot)
        for robot in sorted(self.expected):
            quiet = self.quiet_since(robot)
            if now - quiet < self.grace:
                continue
            if robot not in self.suspects:
                self.suspects[robot] = quiet + self.grace
                out.suspected.append(robot)
            if now - self.suspects[robot] >= self.lost_after:
                del self.suspects[robot]
                out.lost.append(robot)
        return out
