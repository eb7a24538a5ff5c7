"""The mission policies: how the base station prices frontiers, sets each cycle's exploration budget, and runs it.

Two policies plan cycles (both through :class:`executive.robot.base_station.BaseStation`,
so ``cavex run`` and ``cavex sim`` decide alike):

* ``paper``: the paper's cycle. Every explorer's budget is the mission's
  ``exploration_steps`` in every cycle; the post-exploration plan is a
  MILP, and the team runs both plans on one clock, so every robot waits
  for the rejoin step fixed before the explorers left.
* ``cavex`` (the default): *homeward* cycles, in which no robot waits for
  the clock (:func:`homeward`, :func:`planner.phases.homeward_plan`). An
  explorer's walk ends when it is back at its frontier for good, not when
  its budget does; it then drives home at once and hands its data to the
  base station as soon as it is in range; every other robot drives home as
  soon as its part of the pre plan is done. The explorers swap maps in the
  field: at every step the ones whose radios reach each other share out the
  open locations, and each carries home what it heard
  (:mod:`executive.robot.exploration`, *Swaps*). An explorer left with
  nothing open for it follows its teammates, where new locations open, only
  for the first :func:`courier_after` steps of its walk (longer in a
  small group, :func:`courier_after_in_group`); after that it is a
  *courier*: it carries home what it knows, so the data of robots still
  exploring comes home early. The next cycle starts when the last robot is
  home. The budget is only the longest a walk may take:
  it grows with the farthest frontier's depth (:func:`exploration_budget`),
  so each cycle explores about as far again as the frontier already is.

Both policies price frontiers alike (:func:`frontier_reward`): a frontier is
always worth the trip from the base, however deep the cave; a frontier's
reward decays with each further robot there (:func:`frontier_decay`), more
slowly under ``cavex``, whose robots start every cycle at home.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal, get_args

from planner.network import Network

__all__ = [
    "CAVEX_DECAY",
    "COURIER_GROUP",
    "COURIER_STEPS",
    "DEPTH_SHARE",
    "DEPTH_STEPS",
    "FRONTIER_MARGIN",
    "FRONTIER_REWARD",
    "PAPER_DECAY",
    "POLICIES",
    "Policy",
    "courier_after",
    "courier_after_in_group",
    "exploration_budget",
    "frontier_decay",
    "frontier_reward",
    "homeward",
]

Policy = Literal["cavex", "paper"]
"""The planned policies' names."""

POLICIES: tuple[str, ...] = get_args(Policy)
"""``cavex`` (the default) and ``paper``."""

FRONTIER_REWARD = 100.0
"""A frontier's reward for its first robot while every frontier is closer to the base than that."""

FRONTIER_MARGIN = 20.0
"""How much a frontier's reward exceeds the cost of reaching the farthest one from the base."""

PAPER_DECAY = 0.4
"""The paper's decay of a frontier's reward per robot already there (the k-th earns ``reward * decay**(k-1)``)."""

CAVEX_DECAY = 0.6
"""``cavex``'s decay: its robots start each cycle at home and share a frontier's forks, so more go to each.

Picked with :data:`DEPTH_STEPS` and :data:`COURIER_STEPS` by the tuning protocol's objective on its worlds
(``bench/policy.py``)."""

DEPTH_SHARE = 0.75
"""``cavex``: the budget's part that grows with depth, as a share of the farthest frontier's moves from the base."""

DEPTH_STEPS = 12
"""``cavex``: the budget's part that does not grow with depth, in multiples of ``exploration_steps``.

A homeward walk ends when it is done, so the budget only bounds the longest one; with the default
``exploration_steps`` of 10 this part is 120 steps. The bound is also when the base station starts to miss an
explorer gone silent (the schedule's rejoin step), and the fault handling is built and tested for this one.
Picked with :data:`CAVEX_DECAY` and :data:`COURIER_STEPS` by the tuning protocol's objective (the mean data step)
on its worlds, never the comparison's, among bounds up to 12 (``bench/policy.py``, which also shows the longer
ones: on its worlds 24 and 48 score 3-5 % better, at a latency 10 % higher, but they delay the missing of a
silent explorer, which the fault handling is tested for at 12; on large caves 48 and no bound explore in one long
cycle while robots wait at home)."""

COURIER_STEPS = 4
"""``cavex``: after how long a walk an explorer with nothing open for it turns courier, in multiples of ``exploration_steps``.

Before that it follows its teammates (new locations open where they work); after it, it carries home what it
knows and heard, and a follower of a group of more than two leaves what it finds behind a teammate
(:mod:`executive.robot.exploration`, *Swaps*). With the default ``exploration_steps`` of 10: 40 steps. This is the
deadline in a group of :data:`COURIER_GROUP` or more robots sent to one frontier; a smaller group's is longer
(:func:`courier_after_in_group`). Picked with :data:`CAVEX_DECAY` and :data:`DEPTH_STEPS` by the tuning protocol's
objective on its worlds (``bench/policy.py``): 3 until 2026-12-25, when followers began to take other branches than
the teammate they follow."""

COURIER_GROUP = 5
"""``cavex``: the smallest group whose followers turn courier at :data:`COURIER_STEPS`; a smaller one's wait longer.

A group shares its frontier's work, so the fewer robots it has, the longer each one's share takes, and a follower's
help is worth more: the deadline of a group of ``g`` is ``COURIER_GROUP / g`` times as long (a pair: 2.5 times),
so that it falls when the group has spent the same robot-steps. Chosen among 4-8 by the tuning protocol's rule
(mean data step, within 1 % a tie that the lower latency breaks) over its worlds and 60 caves that neither it nor
the comparison uses (docs/experiments.md)."""


def courier_after_in_group(after: int | None, group: int) -> int | None:
    """When an explorer of a group of ``group`` turns courier, given the cycle's ``after`` (:func:`courier_after`).

    ``after * COURIER_GROUP / group`` (rounded down) for a group smaller than :data:`COURIER_GROUP`;
    ``after`` itself for a larger one, without a group (``group = 0``), or without couriers (``None``).
    """
    if after is None or not 0 < group < COURIER_GROUP:
        return after
    return after * COURIER_GROUP // group


def _farthest(network: Network, home: str, frontiers: Iterable[str], weight: str | None) -> float:
    """The distance (moves, or mobility cost with ``weight="cost"``) from the base to the farthest frontier.

    Moves count their steps where some take more than one (:mod:`planner.durations`).
    """
    import networkx as nx  # not at import time: robots that never plan do not load it

    if weight is None and network.timed:
        weight = "steps"
    if weight is None:
        dist: dict[str, float] = dict(nx.single_source_shortest_path_length(network.mobility, home))
    else:
        dist = nx.single_source_dijkstra_path_length(network.mobility, home, weight=weight)
    return float(max((dist[f] for f in frontiers if f in dist), default=0.0))


def frontier_reward(network: Network, home: str, frontiers: Iterable[str]) -> float:
    """What the next cycle's plans earn for the first robot at a frontier: enough that every frontier pays.

    A plan's objective is the frontiers' rewards minus the moves it makes
    (:mod:`planner.problem`); a frontier farther from the base than its reward
    is not worth the trip from where ``m`` starts, so no plan would send a
    robot there and the mission would stall with frontiers open. The reward
    is :data:`FRONTIER_REWARD`, or the way from the base to the farthest
    frontier plus :data:`FRONTIER_MARGIN` when that is more: its mobility cost,
    which the plans' objective counts, or its moves, which the clustered
    planner's allotment counts, whichever is larger.
    """
    way = max(_farthest(network, home, frontiers, "cost"), _farthest(network, home, frontiers, None))
    return max(FRONTIER_REWARD, way + FRONTIER_MARGIN)


def frontier_decay(policy: Policy) -> float:
    """How a frontier's reward falls with each further robot there: :data:`PAPER_DECAY` or :data:`CAVEX_DECAY`."""
    return PAPER_DECAY if policy == "paper" else CAVEX_DECAY


def exploration_budget(policy: Policy, steps: int, network: Network, home: str, frontiers: Iterable[str]) -> int:
    """Each explorer's budget in the next cycle (out and back), under ``policy``.

    ``paper``: ``steps``. ``cavex``: :data:`DEPTH_SHARE` of the moves from
    the base to the farthest frontier plus ``DEPTH_STEPS * steps`` (``0`` for
    ``steps = 0``: no exploration): the longest a homeward walk may take.
    """
    if policy == "paper" or steps == 0:
        return steps
    return max(steps, int(DEPTH_SHARE * _farthest(network, home, frontiers, None)) + DEPTH_STEPS * steps)


def courier_after(policy: Policy, steps: int) -> int | None:
    """After how many steps of its walk an explorer with nothing open for it carries its data home, under ``policy``.

    ``cavex``: ``COURIER_STEPS * steps``; ``paper`` (whose explorers do not
    swap) and ``steps = 0``: ``None``, never.
    """
    return COURIER_STEPS * steps if policy == "cavex" and steps > 0 else None


def homeward(policy: Policy) -> bool:
    """Whether ``policy`` plans its cycles homeward (:func:`planner.phases.homeward_plan`): ``cavex`` does."""
    return policy == "cavex"
