"""Benchmark of cycle planning with moves that take their time, against one step per move.

Usage (from the repository root)::

    .venv/bin/python bench/durations.py [--locations 300] [--robots 20] [--seeds 0-2]
                                        [--time-limit 10] [--json bench/results/durations.json]

Each case is a generated tunnel cave (:func:`sim.cave.generate_cave`) known
to the base station in full, with frontiers at the branch tips and the deepest
locations and the team at the base (as in ``bench/cycle.py``). One mission
cycle, both phases, is planned with :func:`planner.cycle.plan_cycle`
(``clusters="auto"``) three times on the same cave:

- ``unit``: every move one step (the cave as generated);
- ``mixed``: each passage given a length of 50, 100 or 150 m (seeded draw),
  robots at 1 m/s with 50 s steps: moves of 1, 2 or 3 steps;
- ``double``: every 50 m passage driven at 0.5 m/s: every move two steps,
  the case that stretches every horizon most.

It reports planning seconds (total and per phase), MILP variables, the cycle's
length in steps and the objectives, and the ratio of each timed variant's
planning time to the unit one. Target: within 2x on cave300 x 20. Each cycle
is planned ``--repeats`` times and the fastest counts; the machine's load
(``os.getloadavg``) is written before and after each case, because the
solver's time depends on what else runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

# Run as ``python bench/durations.py`` the script's folder comes first on sys.path: use the root instead.
_ROOT = Path(__file__).resolve().parent.parent
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(_ROOT)

import argparse
import datetime as _dt
import os
import platform
import random
import time
from typing import Any

from rich.console import Console
from rich.table import Table

from bench.cycle import known_cave
from cavex import defaults
from planner.cycle import check_cycle, plan_cycle
from planner.files import write_json
from sim.cave import generate_cave
from sim.world import World

EXPLORATION_STEPS = 10
"""Minimum exploration budget of the cycle (as in ``bench/cycle.py``)."""
RATIO_TARGET = 2.0
"""Planning with durations may take at most this many times the unit-step planning."""
STEP_SECONDS = 50.0
"""Seconds of one plan step in the timed variants."""
LENGTHS = (50.0, 100.0, 150.0)
"""The ``mixed`` variant's passage lengths, drawn per edge."""
VARIANTS = ("unit", "mixed", "double")


def variant(world: World, name: str, seed: int) -> World:
    """The cave as the variant drives it (see the module docstring)."""
    if name == "unit":
        return world
    slow = world.model_copy(update={"step_seconds": STEP_SECONDS})
    if name == "double":
        return slow.at_speed(0.5)
    rng = random.Random(seed)
    edges = [e.model_copy(update={"length": rng.choice(LENGTHS)}) for e in world.network.mobility_edges]
    return slow.model_copy(update={"network": world.network.model_copy(update={"mobility_edges": edges})}).at_speed(1.0)


def run_case(world: World, robots: int, name: str, time_limit: float, repeats: int = 1) -> dict[str, Any]:
    """Plan one cycle ``repeats`` times (the fastest counts: the others met more of the machine's other load)."""
    state = known_cave(world, robots, name)
    steps = [e.steps for e in world.network.mobility_edges]
    row: dict[str, Any] = {"case": name, "frontiers": len(state.frontiers), "mean_move_steps": sum(steps) / len(steps),
                           "load_before": os.getloadavg()[0], "status": "ok"}
    times, cpu = [], []
    for _ in range(repeats):
        began, used = time.perf_counter(), time.process_time()
        try:
            cyc = plan_cycle(state, time_limit=time_limit)
        except Exception as exc:  # a benchmark reports, it does not stop
            row["status"] = f"{type(exc).__name__}: {exc}"
            return row
        times.append(round(time.perf_counter() - began, 3))
        cpu.append(round(time.process_time() - used, 3))
    row["seconds"] = min(times)
    row["all_seconds"] = times
    row["cpu_seconds"] = min(cpu)  # this process's CPU time (the solver runs in it): what other jobs change least
    row["all_cpu_seconds"] = cpu
    row["load_after"] = os.getloadavg()[0]
    broken = check_cycle(cyc)
    row.update({
        "valid": not broken,
        "clusters": cyc.clusters,
        "pre_seconds": round(cyc.pre_stats.seconds, 3),
        "post_seconds": round(cyc.post_stats.seconds, 3),
        "variables": cyc.pre_stats.variables + cyc.post_stats.variables,
        "max_variables": max(cyc.pre_stats.max_variables, cyc.post_stats.max_variables),
        "pre_horizon": cyc.pre.plan.horizon if cyc.pre.plan is not None else 0,
        "post_horizon": cyc.post.plan.horizon if cyc.post.plan is not None else 0,
        "cycle_steps": cyc.timing.post_end,
        "explorers": len(cyc.exploration),
        "objective": round(sum(p.plan.objective for p in (cyc.pre, cyc.post) if p.plan is not None), 3),
        "statuses": sorted({cyc.pre_stats.status, cyc.post_stats.status}),
        "notes": cyc.notes,
    })
    return row


def table(rows: list[dict[str, Any]]) -> Table:
    """The results as a rich table."""
    title = f"cavex cycle planning with moves of several steps ({rows[0]['case'].rsplit('-s', 1)[0]})" if rows else ""
    out = Table(title=title, header_style="bold")
    for title in ("case", "mean steps/move", "clusters", "variables (max)", "solve s pre/post", "total s",
                  "x unit", "cpu s", "x unit (cpu)", "horizons pre/post", "cycle steps", "explorers", "solver", "load", "valid"):
        out.add_column(title, justify="left" if title in ("case", "solver") else "right")
    for r in rows:
        case = f"s{r['seed']} {r['variant']}" if "seed" in r else r["case"]
        if r["status"] != "ok":
            out.add_row(case, f"{r['mean_move_steps']:.2f}", *[""] * 12, f"[red]{r['status']}[/]")
            continue
        ratio, cpu_ratio = r.get("ratio"), r.get("cpu_ratio")

        def shown(x: float | None) -> str:
            return "-" if x is None else f"{'[green]' if x <= RATIO_TARGET else '[red]'}{x:.2f}[/]"

        out.add_row(
            case, f"{r['mean_move_steps']:.2f}", str(r["clusters"]), f"{r['variables']} ({r['max_variables']})",
            f"{r['pre_seconds']:.1f}/{r['post_seconds']:.1f}", f"{r['seconds']:.1f}",
            shown(ratio), f"{r['cpu_seconds']:.1f}", shown(cpu_ratio), f"{r['pre_horizon']}/{r['post_horizon']}",
            str(r["cycle_steps"]), str(r["explorers"]), ",".join(r["statuses"]),
            f"{r['load_before']:.1f}-{r['load_after']:.1f}", "yes" if r["valid"] else "[red]NO[/]",
        )
    return out


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-", 1)
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",") if x.strip()]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 1 when a plan is invalid or a case failed, else 0."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--locations", type=int, default=300, help="locations of each cave (default 300)")
    parser.add_argument("--robots", type=int, default=20, help="mobile robots (default 20)")
    parser.add_argument("--seeds", default="0-2", help="cave seeds, e.g. 0-2 or 0,5 (default 0-2)")
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"which of {', '.join(VARIANTS)} (default all)")
    parser.add_argument("--time-limit", type=float, default=defaults.TIME_LIMIT,
                        help=f"seconds per solver call (default {defaults.TIME_LIMIT:g})")
    parser.add_argument("--repeats", type=int, default=3, help="plan each cycle this many times, the fastest counts (default 3)")
    parser.add_argument("--json", type=Path, default=Path("bench/results/durations.json"), help="where to write the results")
    args = parser.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in names if v not in VARIANTS]
    if bad:
        parser.error(f"--variants: unknown {', '.join(bad)}; choose from {', '.join(VARIANTS)}")
    console = Console() if Console().is_terminal else Console(width=200)
    rows: list[dict[str, Any]] = []
    for seed in _seeds(args.seeds):
        cave = generate_cave(locations=args.locations, seed=seed)
        unit_seconds = unit_cpu = None
        for name in names:
            row = run_case(variant(cave, name, seed), args.robots, f"cave{args.locations}-{args.robots}r-s{seed}-{name}",
                           args.time_limit, max(1, args.repeats))
            row.update(seed=seed, variant=name)
            if name == "unit" and row["status"] == "ok":
                unit_seconds, unit_cpu = row["seconds"], row["cpu_seconds"]
            if name != "unit" and unit_seconds and unit_cpu and row["status"] == "ok":
                row["ratio"] = round(row["seconds"] / unit_seconds, 3)
                row["cpu_ratio"] = round(row["cpu_seconds"] / unit_cpu, 3)
            rows.append(row)
            console.print(f"{row['case']}: {row.get('seconds', '-')} s ({row['status']})", highlight=False)
    console.print(table(rows))
    summary: dict[str, dict[str, Any]] = {}
    for v in names:
        if v == "unit":
            continue
        for key, what in (("ratio", "wall"), ("cpu_ratio", "cpu")):
            x = [r[key] for r in rows if r.get("variant") == v and key in r]
            if not x:
                continue
            s = {"mean": round(sum(x) / len(x), 3), "max": max(x), "within_target": max(x) <= RATIO_TARGET}
            summary.setdefault(v, {})[what] = s
            console.print(f"{v}: planning time ({what}) x{s['mean']:.2f} of unit steps on average, at most x{s['max']:.2f} "
                          f"(target x{RATIO_TARGET:g}: {'met' if s['within_target'] else 'NOT met'})", highlight=False)
    write_json(args.json, {
        "benchmark": "durations",
        "when": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
        "args": {k: str(v) for k, v in vars(args).items()},
        "rows": rows,
        "summary": summary,
    })
    console.print(f"results: {args.json}", highlight=False)
    return 0 if all(r["status"] == "ok" and r["valid"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
