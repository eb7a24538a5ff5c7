"""One background thread that runs callables at their due times (radio delays, move completions)."""

from __future__ import annotations

import heapq
import itertools
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["Timers"]

log = logging.getLogger(__name__)


@dataclass(order=True)
class _Due:
    due: float
    order: int
    fn: Callable[[], None] = field(compare=False)


class Timers:
    """Runs each scheduled callable once, at its due time, in due order, on one daemon thread.

    The thread starts with the first call and is joined by :meth:`close`. A
    callable that raises is logged; the others still run.

    Parameters
    ----------
    name
        the thread's name (shows in stack dumps).
    clock
        monotonic seconds the due times refer to.
    """

    def __init__(self, name: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.name = name
        self.clock = clock
        self._heap: list[_Due] = []
        self._order = itertools.count()
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._closed = False

    def call_later(self, delay: float, fn: Callable[[], None]) -> bool:
        """Run ``fn`` ``delay`` seconds from now; ``False`` (and nothing scheduled) once closed."""
        with self._cond:
            if self._closed:
                return False
            heapq.heappush(self._heap, _Due(self.clock() + max(delay, 0.0), next(self._order), fn))
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
                self._thread.start()
            self._cond.notify()
            return True

    def __len__(self) -> int:
        with self._cond:
            return len(self._heap)

    def _run(self) -> None:
        while True:
            with self._cond:
                while True:
                    if self._closed:
                        return
                    if not self._heap:
                        self._cond.wait()
                        continue
                    wait = self._heap[0].due - self.clock()
                    if wait <= 0:
                        item = heapq.heappop(self._heap)
                        break
                    self._cond.wait(wait)
            try:
                item.fn()
            except Exception:
                log.exception("%s: a scheduled call failed", self.name)

    def close(self) -> int:
        """Stop: drop what is still scheduled, join the thread; returns how many calls were dropped."""
        with self._cond:
            if self._closed:
                return 0
            self._closed = True
            dropped = len(self._heap)
            self._heap.clear()
            self._cond.notify_all()
            thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        return dropped
