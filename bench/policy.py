"""The ``cavex`` policy's constants by the tuning protocol's objective, on the protocol's worlds: table and JSON.

Usage (from the repository root)::

    .venv/bin/python bench/policy.py [--decays 0.5,0.6,0.7,0.8,0.9] [--depth-steps 3,6,12,24,48,1000]
                                     [--couriers 3,4,5,1000] [-j 2] [--json bench/results/policy.json]

``executive.robot.policy`` has three constants that are not options of a
mission: ``CAVEX_DECAY`` (how a frontier's reward falls with each further
robot), ``DEPTH_STEPS`` (how long a homeward walk may take beyond 3/4 of
the depth) and ``COURIER_STEPS`` (after how long a walk an explorer with
nothing open for it carries its data home instead of following its
teammates, in a group of ``COURIER_GROUP`` or more), both in multiples of
``exploration_steps``. This bench runs every
triple of the grid on the tuning protocol's worlds and teams
(:data:`sim.experiments.candidates.TUNING_WORLDS`, ``TUNING_ROBOTS``: never
cave100, the comparison's world) with the default budget, and scores each by
the protocol's objective: the mean data step, an incomplete mission counting
as its step limit, means within 1 % of the lowest tied and broken by the
lower mean latency, then by the grid's order
(:func:`sim.experiments.candidates.best_of`). The chosen triple is the one
the policy ships. A walk's bound is also how long the base station waits for
an explorer's label before it suspects it (the schedule's rejoin step), so
an unbounded walk (``DEPTH_STEPS`` of :data:`UNBOUNDED`) is scored and shown,
for what the bound costs, but never chosen: a robot lost while exploring
would hold the next cycle for good. Nor is any bound beyond
:data:`LONGEST_CHOSEN`, the one the fault handling is tested for. Nothing
else of the protocol changes: ``exploration_steps`` is tuned by ``python -m
sim.experiments.tuning`` as for every policy.
"""

from __future__ import annotations

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(_ROOT)

import argparse
import concurrent.futures
import time
from typing import Any

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from executive.robot import policy
from planner.files import write_json
from sim.experiments.baselines.planned import run_planned
from sim.experiments.candidates import TUNING_ROBOTS, TUNING_WORLDS, best_of, objective
from sim.scenario import world_for

UNBOUNDED = 1000
"""A ``DEPTH_STEPS`` this large bounds no walk: the bench shows what the bound costs."""

LONGEST_CHOSEN = 12
"""The longest ``DEPTH_STEPS`` the bench may choose; longer ones are scored and shown, never chosen.

A walk's bound is also when the base station starts to miss an explorer gone silent, and the fault handling of the
real stack is built and tested for this one. Until 2026-12-25 it was 6: with 48, the tests of silent, lost, killed
and restarted robots on real processes failed, their faults falling inside walks that ran to the cave's end while
an explorer done with its walk waited for an Exploration Timer of the whole budget. A homeward walk's timer is 0 s
now (:func:`executive.robot.operations.should_explore`), and with 12 the whole suite passes (one test's premise
moved to another robot). On the tuning worlds (2026-12-25, after followers of small groups began to follow longer)
the cap binds: at the chosen decay and couriers, 24 scores 3.3 % and 48 4.6 % better than 12 (81.72 and 80.65
against 84.53), at a latency 10 % higher (43.9 and 44.0 against 39.8)."""


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x]


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def score(decay: float, depth_steps: int, courier_steps: int) -> dict[str, Any]:
    """The protocol's objective for one triple: every tuning world and team, one mission each."""
    saved = policy.CAVEX_DECAY, policy.DEPTH_STEPS, policy.COURIER_STEPS
    policy.CAVEX_DECAY, policy.DEPTH_STEPS, policy.COURIER_STEPS = decay, depth_steps, courier_steps
    try:
        rows = []
        for name, seed in TUNING_WORLDS:
            world = world_for(name, seed)
            rows += [run_planned("cavex", world, robots, seed).row() for robots in TUNING_ROBOTS]
    finally:
        policy.CAVEX_DECAY, policy.DEPTH_STEPS, policy.COURIER_STEPS = saved
    data_step, latency = objective(rows)
    return {"decay": decay, "depth_steps": depth_steps, "courier_steps": courier_steps,
            "data_step": round(data_step, 2), "latency": round(latency, 2), "missions": len(rows)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decays", type=_floats, default=[0.5, 0.6, 0.7, 0.8, 0.9])
    ap.add_argument("--depth-steps", type=_ints, default=[3, 6, 12, 24, 48, UNBOUNDED],
                    help=f"DEPTH_STEPS values (chosen up to {LONGEST_CHOSEN}; {UNBOUNDED}: no bound)")
    ap.add_argument("--couriers", type=_ints, default=[3, 4, 5, 1000], help="COURIER_STEPS values (1000: never)")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="grid points scored at once, each in its own process")
    ap.add_argument("--json", type=Path, default=_ROOT / "bench" / "results" / "policy.json")
    args = ap.parse_args(argv)
    began = time.perf_counter()
    grid = [(decay, depth_steps, courier) for decay in args.decays for depth_steps in args.depth_steps
            for courier in args.couriers]
    with Progress(console=Console(stderr=True)) as bar, \
            concurrent.futures.ProcessPoolExecutor(max(1, args.jobs)) as pool:
        task = bar.add_task("grid", total=len(grid))
        futures = [pool.submit(score, *triple) for triple in grid]
        for _ in concurrent.futures.as_completed(futures):
            bar.advance(task)
        rows = [f.result() for f in futures]  # in grid order
    best = best_of([r for r in rows if r["depth_steps"] <= LONGEST_CHOSEN], lambda r: (r["data_step"], r["latency"]))
    table = Table(title="cavex constants on the tuning worlds (mean data step, lower is better; then latency)")
    for col in ("decay", "depth steps", "courier steps", "data step", "latency", "missions", ""):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(f"{r['decay']:g}", f"{r['depth_steps']:g}", f"{r['courier_steps']:g}", f"{r['data_step']:.2f}",
                      f"{r['latency']:.2f}", str(r["missions"]), "chosen" if r is best else "")
    Console().print(table)
    write_json(args.json, {"format": "cavex-bench-policy/1", "worlds": [list(w) for w in TUNING_WORLDS],
                           "robots": list(TUNING_ROBOTS), "rows": rows, "chosen": best,
                           "shipped": {"decay": policy.CAVEX_DECAY, "depth_steps": policy.DEPTH_STEPS,
                                       "courier_steps": policy.COURIER_STEPS},
                           "wall_seconds": round(time.perf_counter() - began, 1)})
    print(f"JSON {args.json}; chosen decay {best['decay']:g}, depth steps {best['depth_steps']:g}, "
          f"courier steps {best['courier_steps']:g}; shipped {policy.CAVEX_DECAY:g}, {policy.DEPTH_STEPS:g}, "
          f"{policy.COURIER_STEPS:g}")


if __name__ == "__main__":
    main()
