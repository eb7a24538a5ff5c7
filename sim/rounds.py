"""Swap rounds: the radio's side of the explorers' in-field swaps, on the real stack.

Under swaps (*Swaps* in :mod:`executive.robot.exploration`) what an explorer
decides at a step depends on what it heard at that step, so each robot
process must hear exactly what the simulator's lockstep field
(:mod:`sim.field`) would have it hear, however fast the processes run. The
world process, which keeps every robot's step-indexed position and hosts the
radio, holds one *round* per step:

* an explorer at a decision at step ``k`` posts its swap for ``k``
  (:meth:`SwapRounds.post`) with its *peers*: the cycle's other explorers
  and the step each one's walk begins (all in the cycle plan it carries);
* the world answers once every peer is known not to be at a decision at
  ``k`` (its walk begins later, it has left the field, the world's history
  has it inside a move across ``k``) or has posted for ``k``;
* the answer is the swaps of the peers that posted for ``k`` and whose
  radio reaches the poster at ``k``, directly or relayed by other such
  peers (:func:`sim.radio.in_range` at the positions of step ``k``), as in
  the simulator;
* an explorer whose walk has ended says so (:meth:`SwapRounds.leave`).

A peer whose process is down (its liveliness token went) is not waited for
until it is up again, and one that stays silent for ``timeout`` seconds is
taken to have left, until it posts again; the answer then goes out without it. So
a crash can change what survivors hear, as it would in the field, but a
fault-free run hears what the simulator hears. Of the radio's faults, a
round keeps to its scheduled outages (a silent robot is silent here too);
the drawn ones (loss, delays, duplicates, fading) do not apply to swaps.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from cavex.defaults import SWAP_TIMEOUT
from planner.network import Network
from sim.positions import PositionHistory
from sim.radio import in_range
from sim.timers import Timers

__all__ = ["SwapRounds", "parse_post"]


@dataclass
class _Wait:
    robot: str
    step: int
    peers: dict[str, int]
    answer: Callable[[list[dict[str, Any]]], None]
    since: float = field(default_factory=time.monotonic)


class SwapRounds:
    """The rounds of one mission's swaps (module docstring); thread-safe.

    Parameters
    ----------
    history
        the world's positions, step by step.
    network
        the world's network: its communication arcs decide who hears whom.
    lock
        the world's lock (the history's).
    timeout
        :data:`~cavex.defaults.SWAP_TIMEOUT` unless given.
    out
        whether a scheduled outage cuts a sender off from a receiver at a step
        (:meth:`sim.radio.Radio.out`); default: none.
    """

    def __init__(self, history: PositionHistory, network: Network, lock: threading.RLock,
                 timeout: float = SWAP_TIMEOUT, out: Callable[[str, str, int], bool] | None = None) -> None:
        self.history = history
        self.out = out
        self.network = network
        self.lock = lock
        self.timeout = timeout
        self.posts: dict[int, dict[str, dict[str, Any]]] = {}
        """step -> robot -> the swap it posted for that step."""
        self.left: dict[str, int] = {}
        """robot -> the step from which it is out of the field (its walk ended, or it fell silent)."""
        self.gone: set[str] = set()
        """Robots whose process is down (their liveliness token went): no round waits for them until they are back."""
        self._waits: list[_Wait] = []
        self._watching = False

    def post(self, robot: str, step: int, peers: Mapping[str, int], swap: dict[str, Any],
             answer: Callable[[list[dict[str, Any]]], None]) -> None:
        """``robot`` posts its swap for ``step``; ``answer`` gets the swaps it hears, once the round is ready."""
        with self.lock:
            self.posts.setdefault(step, {})[robot] = swap
            self.gone.discard(robot)
            if self.left.get(robot, step + 1) <= step:
                del self.left[robot]  # a robot taken for gone is back
            self._waits.append(_Wait(robot, step, {p: s for p, s in peers.items() if p != robot}, answer))
        self.check()

    def leave(self, robot: str, step: int) -> None:
        """``robot``'s walk has ended: from ``step`` on no round waits for it."""
        with self.lock:
            self.left[robot] = min(step, self.left.get(robot, step))
        self.check()

    def down(self, robot: str) -> None:
        """``robot``'s process is down: rounds go on without it until it is back (:meth:`up`, or a post)."""
        with self.lock:
            self.gone.add(robot)
        self.check()

    def up(self, robot: str) -> None:
        """``robot``'s process is up again."""
        with self.lock:
            self.gone.discard(robot)

    def check(self) -> None:
        """Answer every round that is ready, and give up on peers silent for longer than the timeout."""
        ready: list[tuple[_Wait, list[dict[str, Any]]]] = []
        with self.lock:
            now = time.monotonic()
            for w in list(self._waits):
                missing = self._missing(w)
                if missing and now - w.since > self.timeout:
                    for p in missing:
                        self.left[p] = min(w.step, self.left.get(p, w.step))
                    missing = []
                if not missing:
                    self._waits.remove(w)
                    ready.append((w, self._heard(w)))
            self._prune()
        for w, heard in ready:
            w.answer(heard)

    def watch(self, timers: Timers) -> None:
        """While posts wait for their round, :meth:`check` again every second on ``timers`` (a silent peer's timeout)."""
        with self.lock:
            if self._watching or not self._waits:
                return
            self._watching = True

        def again() -> None:
            with self.lock:
                self._watching = False
            self.check()
            self.watch(timers)

        timers.call_later(1.0, again)

    def waiting(self) -> int:
        """How many posts wait for their round."""
        with self.lock:
            return len(self._waits)

    def _missing(self, w: _Wait) -> list[str]:
        """The peers the round of ``w`` still waits for."""
        out = []
        posted = self.posts.get(w.step, {})
        for p, begins in w.peers.items():
            left = self.left.get(p)
            if p in posted or p in self.gone or begins > w.step or (left is not None and begins <= left <= w.step):
                continue  # (a leave before its walk began was an earlier walk's)
            latest = self.history.latest(p)
            if latest is not None and latest[0] > w.step and p not in posted:
                continue  # its history is past the step without a decision there: inside a move across it
            out.append(p)
        return out

    def _heard(self, w: _Wait) -> list[dict[str, Any]]:
        """The swaps of the round's posters that reach ``w.robot``, directly or relayed (sorted by robot)."""
        posted = self.posts.get(w.step, {})
        group = [r for r in posted if r == w.robot or r in w.peers]
        at = {r: loc for r in group if (loc := self.history.at(r, w.step)) is not None}
        got, todo = {w.robot}, ([w.robot] if w.robot in at else [])
        while todo:
            q = todo.pop()
            for r, loc in at.items():
                if r not in got and in_range(self.network, loc, at[q]) and not (self.out and self.out(r, q, w.step)):
                    got.add(r)
                    todo.append(r)
        return [posted[r] for r in sorted(got - {w.robot})]

    def _prune(self) -> None:
        """Forget the posts of steps no round waits for, but the last few (a restarted robot may post again)."""
        if not self.posts:
            return
        keep = min((w.step for w in self._waits), default=max(self.posts)) - 8
        for k in [k for k in self.posts if k < keep]:
            del self.posts[k]


def parse_post(body: Mapping[str, Any]) -> tuple[int, dict[str, int] | None, dict[str, Any] | None]:
    """A swap query's body as (step, peers, swap); (step, None, None) for a leave.

    Raises
    ------
    ValueError
        naming what is wrong, for a body that is neither
        ``{"step": k, "peers": {robot: step}, "swap": {...}}`` nor ``{"step": k, "leave": true}``.
    """
    step = body.get("step")
    if not isinstance(step, int) or isinstance(step, bool) or step < 0:
        raise ValueError(f"swap needs a whole step >= 0, got {step!r}")
    if body.get("leave") is True:
        return step, None, None
    peers, swap = body.get("peers"), body.get("swap")
    if not isinstance(peers, dict) or not all(isinstance(v, int) for v in peers.values()) or not isinstance(swap, dict):
        raise ValueError('swap needs {"step": k, "peers": {robot: step}, "swap": {...}} or {"step": k, "leave": true}')
    return step, peers, swap
