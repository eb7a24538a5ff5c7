"""The field: one cycle's explorers walking in lockstep, swapping maps with the teammates in radio range.

In a homeward cycle with swaps (:mod:`executive.robot.exploration`, *Swaps*)
the explorers' walks are no longer independent: what one decides at a step
depends on what it heard at that step. :func:`explore_together` runs them
the way the robots do, on the cycle's clock. At every cycle step, each
explorer that stands at a decision (its walk has begun at its
``Assignment.start``, it is not inside a long passage, it has not settled)

1. senses where it stands, if it must;
2. sends its :class:`~executive.robot.swaps.Swap` to every other such
   explorer its radio reaches (:func:`sim.radio.in_range` at their
   positions at that step), directly or relayed by such explorers, and
   takes in theirs;
3. decides its next move.

Explorers that have settled, or not begun, are silent: only walking
robots swap. Without swaps each walk is the plain Algorithm 1 of
:func:`~executive.robot.exploration.explore`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from executive.robot.exploration import Exploration, Explorer, Sensing, explore
from planner.cycle_plan import Assignment
from planner.network import Network
from sim.radio import in_range

__all__ = ["explore_together"]


def explore_together(
    sensing: Sensing,
    radio: Network,
    assignments: Sequence[Assignment],
    known: Network,
    frontiers: Sequence[str],
    groups: Mapping[str, int],
    swaps: bool = True,
    courier_after: int | None = None,
) -> list[Exploration]:
    """Every explorer's walk of one cycle, in the order of ``assignments`` (module docstring).

    Parameters
    ----------
    sensing
        what robots see.
    radio
        the world's network, whose communication arcs decide who hears whom.
    assignments
        the cycle's explorers: robot, frontier, index, start step and budget.
    known, frontiers
        the map the cycle plan carries and its frontiers.
    groups
        each explorer's group size (:meth:`planner.schedule.CycleSchedule.group`).
    swaps
        False: independent walks, as :func:`~executive.robot.exploration.explore`.
    courier_after
        the cycle's :attr:`~planner.cycle_plan.CyclePlan.courier_after` (under swaps).
    """
    if not swaps:
        return [explore(sensing, a.robot, a.frontier, a.index, a.steps, known=known, frontiers=frontiers,
                        group=groups.get(a.robot, 0)) for a in assignments]
    walkers = {
        a.robot: Explorer(a.robot, a.frontier, a.index, a.steps, known, frontiers, groups.get(a.robot, 0),
                          swaps=True, start=a.start, courier_after=courier_after)
        for a in assignments
    }
    start = {a.robot: a.start for a in assignments}
    walking = dict(walkers)
    k = min(start.values(), default=0)
    while walking:
        deciding = [r for r, w in walking.items() if start[r] + w.t == k]
        for r in deciding:
            w = walkers[r]
            if w.needs_sighting:
                w.see(sensing.sense(w.position))
        deciding = [r for r in deciding if not walkers[r].done and not walkers[r].settled]
        told = {r: walkers[r].swap() for r in deciding}
        at = {r: walkers[r].position for r in deciding}
        for r in deciding:
            walkers[r].hear(told[q] for q in _reaching(radio, at, r))
        for r in deciding:
            walkers[r].step()
        for r in [r for r, w in walking.items() if w.done or w.settled]:
            del walking[r]
        k += 1
    for w in walkers.values():  # a settled walk waits at its frontier to the budget's end, as explore() returns it
        while not w.done:
            w.step()
    return [walkers[a.robot].result() for a in assignments]


def _reaching(radio: Network, at: Mapping[str, str], receiver: str) -> list[str]:
    """The robots whose swap reaches ``receiver`` this step, directly or relayed by others in range."""
    got, todo = {receiver}, [receiver]
    while todo:
        q = todo.pop()
        for r in at:
            if r not in got and in_range(radio, at[r], at[q]):
                got.add(r)
                todo.append(r)
    return sorted(got - {receiver})
