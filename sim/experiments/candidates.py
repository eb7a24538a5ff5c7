"""What tuning tries and how it judges: each policy's grid, its candidates, and the one objective.

The rules of the tuning protocol (:mod:`sim.experiments.tuning` runs it), used
alike by tuning and by ``cavex compare --best-tuned``
(:mod:`sim.experiments.compare`).
"""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from cavex.errors import FieldError, InvalidInput

__all__ = [
    "INCOMPLETE_STEPS_PER_LOCATION",
    "TIE_SHARE",
    "TUNING_ROBOTS",
    "TUNING_WORLDS",
    "Trial",
    "best_of",
    "candidates",
    "grid",
    "objective",
    "params_text",
    "pick",
    "runs_with",
    "tunable",
]

TUNING_WORLDS: tuple[tuple[str, int], ...] = (("cave60", 2), ("cave80", 3), ("cave150", 4), ("cave200", 5))
"""The worlds (built-in cave, seed) tuning runs on; the comparison (cave100, seeds 1-10) uses none of them.

Two smaller and two larger than the comparison's: on cave60 and cave80 alone every walk of more than 120 steps
ends before its bound and seven robots explore as fast as twenty, so the protocol could not tell those apart."""

TUNING_ROBOTS: tuple[int, ...] = tuple(range(2, 21, 2))
"""The team sizes tuning runs."""

INCOMPLETE_STEPS_PER_LOCATION = 40
"""An incomplete mission's data step, per location of its world: the baselines' step limit."""

TIE_SHARE = 0.01
"""Mean data steps within this share of the lowest tie (:func:`best_of`): the lower latency decides between them."""

T = TypeVar("T")


def tunable() -> list[str]:
    """Every policy with a tuning grid: the planned ones, then the baselines (the oracle has nothing to tune)."""
    from sim.experiments.baselines import BASELINES
    from sim.experiments.baselines.planned import PLANNED_GRID

    return [*PLANNED_GRID, *BASELINES]


def grid(policy: str) -> dict[str, tuple[int, ...]]:
    """The parameters ``policy`` names as tunable and the values tried; :class:`InvalidInput` for one without."""
    from sim.experiments.baselines import BASELINES
    from sim.experiments.baselines.planned import PLANNED_GRID

    if policy in PLANNED_GRID:
        return PLANNED_GRID[policy]
    if policy in BASELINES:
        return dict(BASELINES[policy].grid)
    raise InvalidInput("--policies", [FieldError("", f"{policy!r} has no tuning grid; tunable: {', '.join(tunable())}")])


def candidates(policy: str) -> Iterator[dict[str, int]]:
    """Every combination of the grid's values for ``policy``, in grid order."""
    g = grid(policy)
    names = list(g)
    for values in itertools.product(*(g[n] for n in names)):
        yield dict(zip(names, values, strict=True))


def params_text(params: Mapping[str, int]) -> str:
    """Parameters as the ``params`` column writes them: ``"a=1 b=2"``, sorted by name."""
    return " ".join(f"{k}={v}" for k, v in sorted(params.items()))


def _score(row: Mapping[str, Any]) -> float:
    """A mission's data step; an incomplete mission counts as its step limit."""
    if str(row["complete"]) == "True":
        return float(row["data_step"])
    return float(INCOMPLETE_STEPS_PER_LOCATION * int(row["locations_total"]))


def objective(rows: Iterable[Mapping[str, Any]]) -> tuple[float, float]:
    """The protocol's objective over missions (rows of ``results.csv``): (mean data step, mean latency), lower is better."""
    rows = list(rows)
    if not rows:
        return (float("inf"), float("inf"))
    return statistics.fmean(_score(r) for r in rows), statistics.fmean(float(r["latency_mean"]) for r in rows)


@dataclass(frozen=True)
class Trial:
    """One candidate's missions and their objective."""

    params: dict[str, int]
    data_step: float
    latency: float
    missions: int


def best_of(items: Sequence[T], score: Callable[[T], tuple[float, float]]) -> T:
    """The best of ``items`` (in grid order) by their (data step, latency) ``score``: the protocol's one rule.

    The lowest data step wins; every item within :data:`TIE_SHARE` of it ties
    (a hundredth of the mean is no difference worth a worse latency), and
    among those the lower latency wins, then the first in order.
    """
    scored = [(score(x), i) for i, x in enumerate(items)]
    low = min(s[0] for s, _ in scored)
    return items[min((s[1], i) for s, i in scored if s[0] <= low * (1 + TIE_SHARE))[1]]


def pick(trials: Sequence[Trial]) -> Trial:
    """The best trial by :func:`objective` and :func:`best_of`."""
    return best_of(trials, lambda t: (t.data_step, t.latency))


def runs_with(got: Mapping[str, int], params: Mapping[str, int]) -> bool:
    """Whether a row's parameters ``got`` include every one of ``params``."""
    return all(got.get(k) == v for k, v in params.items())
