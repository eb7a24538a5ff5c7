"""One tuning protocol for every policy, planned or plan-less, on worlds the comparison does not use.

The protocol
------------
* **Parameters.** Each policy names its tunable parameters and the values to
  try (:func:`grid`): a baseline in its class's ``grid``
  (:mod:`sim.experiments.baselines`), a planned policy in
  :data:`sim.experiments.baselines.planned.PLANNED_GRID` (options of
  :class:`sim.mission.Mission`, such as the exploration budget). Every
  combination is one candidate (:func:`candidates`).
* **Worlds.** :data:`TUNING_WORLDS` (cave60 seed 2, cave80 seed 3, cave150 seed 4, cave200 seed 5) with
  teams of :data:`TUNING_ROBOTS` (2, 4, .., 20). The comparison
  runs on cave100 (seeds 1-10), which none of them is.
* **Objective** (:func:`objective`, one rule for every policy and for
  ``cavex compare --best-tuned``): the lowest mean data step over the
  missions, an incomplete mission counting as its step limit
  (:data:`INCOMPLETE_STEPS_PER_LOCATION` steps per location); means within
  1 % of the lowest tie (:data:`~sim.experiments.candidates.TIE_SHARE`), and
  the lower mean data latency decides between them, then the candidate's
  order in the grid (:func:`~sim.experiments.candidates.best_of`).
* **Machinery.** Every mission is a job of the comparison
  (:func:`sim.experiments.compare.compare_row`, through :func:`sim.experiments.baselines.run_policy`),
  so tuning runs wherever a comparison runs (``-j N``, Dask) and its rows
  land in ``OUT/results.csv``, which a rerun resumes.

``python -m sim.experiments.tuning --out DIR [--policies ...] [-j N]`` runs the protocol,
prints each policy's table and its choice, and writes them to
``DIR/tuning.md``. The baselines' choice is :data:`sim.experiments.baselines.DEFAULTS`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cavex import defaults
from cavex.errors import FieldError, InvalidInput
from sim.experiments.candidates import (
    INCOMPLETE_STEPS_PER_LOCATION,
    TUNING_ROBOTS,
    TUNING_WORLDS,
    Trial,
    candidates,
    grid,
    objective,
    params_text,
    pick,
    runs_with,
    tunable,
)

__all__ = ["main", "report", "tune", "tuning_jobs"]

def tuning_jobs(
    policies: Sequence[str], worlds: Sequence[tuple[str, int]] = TUNING_WORLDS, robots: Sequence[int] = TUNING_ROBOTS,
    *, time_limit: float | None = defaults.TIME_LIMIT, solver: str = "highs",
) -> list[Any]:
    """One comparison job per policy, candidate, world and team size."""
    from sim.experiments.compare import trial_job

    return [
        trial_job(p, world, n, seed, params, time_limit=time_limit, solver=solver)
        for p in policies for params in candidates(p) for world, seed in worlds for n in robots
    ]


def tune(
    policies: Sequence[str] | None = None, out: str | Path = "out/tuning", *,
    worlds: Sequence[tuple[str, int]] = TUNING_WORLDS, robots: Sequence[int] = TUNING_ROBOTS,
    executor: str = "local", workers: int = 1, scheduler: str | None = None, client: Any = None,
    time_limit: float | None = defaults.TIME_LIMIT, solver: str = "highs",
) -> dict[str, tuple[Trial, list[Trial]]]:
    """Run the protocol: each policy's best trial and the table of trials it was chosen from."""
    from sim.experiments.compare import COLUMNS, row_params
    from sim.experiments.executors import ResultsFile, run_table

    names = list(policies) if policies is not None else tunable()
    for p in names:
        grid(p)
    jobs = tuning_jobs(names, worlds, robots, time_limit=time_limit, solver=solver)
    run = run_table(jobs, ResultsFile(Path(out) / "results.csv", COLUMNS), executor=executor, workers=workers,
                    scheduler=scheduler, client=client)
    if run.failures:
        raise InvalidInput("tuning", [FieldError("", f"{o.job.describe()}: {o.error}") for o in run.failures])
    chosen = {}
    for p in names:
        table = []
        for params in candidates(p):
            mine = [r for r in run.rows if r["policy"] == p and runs_with(row_params(r), params)]
            step, lat = objective(mine)
            table.append(Trial(params, step, lat, len(mine)))
        chosen[p] = (pick(table), table)
    (Path(out) / "tuning.md").write_text(report(chosen, worlds, robots), encoding="utf-8")
    return chosen


def report(chosen: Mapping[str, tuple[Trial, list[Trial]]], worlds: Sequence[tuple[str, int]], robots: Sequence[int]) -> str:
    """Markdown: the protocol's worlds and each policy's trials, the choice marked."""
    where = ", ".join(f"{w} seed {s}" for w, s in worlds)
    lines = [f"Tuning on {where}; teams of {', '.join(map(str, robots))}. Objective: mean data step "
             f"(incomplete = {INCOMPLETE_STEPS_PER_LOCATION} steps per location), ties by mean latency.", ""]
    for p, (best, table) in chosen.items():
        lines += [f"## {p}", "", "| parameters | mean data step | mean latency | missions |", "|---|---|---|---|"]
        for t in table:
            mark = " **chosen**" if t is best else ""
            lines.append(f"| {params_text(t.params)}{mark} | {t.data_step:.1f} | {t.latency:.1f} | {t.missions} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m sim.experiments.tuning``: run the protocol and print its report."""
    ap = argparse.ArgumentParser(description="Tune every policy by one protocol (module docstring of sim.experiments.tuning).")
    ap.add_argument("--out", type=Path, default=Path("out/tuning"))
    ap.add_argument("--policies", default=",".join(tunable()))
    ap.add_argument("--robots", default=",".join(map(str, TUNING_ROBOTS)))
    ap.add_argument("-j", "--jobs", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=defaults.TIME_LIMIT)
    args = ap.parse_args(argv)
    from sim.experiments.executors import parse_counts

    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    chosen = tune(policies, args.out, robots=parse_counts(args.robots, "--robots"), workers=args.jobs,
                  time_limit=args.time_limit)
    print((args.out / "tuning.md").read_text(encoding="utf-8"))
    for p, (best, _) in chosen.items():
        print(f"{p}: {params_text(best.params)}")
    return 0


if __name__ == "__main__":  # pragma: no cover - a script: python -m sim.experiments.tuning
    sys.exit(main())
