"""Benchmark of cycle planning (pre- and post-exploration, clustered or not) on generated caves.

Usage (from the repository root)::

    .venv/bin/python bench/cycle.py [--quick] [--clusters auto|off|N] [--time-limit 10]
                                    [--reference-limit 120] [--reference-max-size 30000]
                                    [--json bench/results/cycle.json] [--render bench/results/cycle.json]

Each case is a generated tunnel cave (:func:`sim.cave.generate_cave`, seed 0)
known to the base station in full, with frontiers at the branch tips and at
the deepest known locations, and a team of 5, 10 or 20 robots at the base.
One mission cycle is planned with :func:`planner.cycle.plan_cycle` (by
default ``clusters="auto"``) and reported: clusters used, MILP variables
(over all local problems and of the largest one) and solver seconds per
phase, objectives, the cycle's length in steps and the total planning time.

Where the whole-network problem is not too large (``--reference-max-size``,
by the size estimate of :mod:`planner.clustering`), the cycle is planned
unclustered as well with ``--reference-limit`` seconds per solver call; where
both of its phases are solved to optimality, the row gives the objective gap
of the clustered plan against it.

Targets: every cycle on a 100-location map with 10 or 20 robots planned in
under 10 s in total; on 30-location maps the clustered objective within 10 %
of the unclustered optimum.
"""

from __future__ import annotations

import sys
from pathlib import Path

# Run as ``python bench/cycle.py`` the script's folder comes first on sys.path: use the root instead.
_ROOT = Path(__file__).resolve().parent.parent
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(_ROOT)

import argparse
import datetime as _dt
import platform
import time
from dataclasses import asdict, dataclass
from typing import Any

import networkx as nx
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from cavex import defaults
from planner import clustering
from planner.cycle import check_cycle, plan_cycle
from planner.cycle_plan import CyclePlan, MissionState, StateFrontier, StateRobot
from planner.files import write_json
from sim.cave import generate_cave, tunnel_frontiers
from sim.world import World

CAVE_SEED = 0
"""Seed of every benchmark cave."""
EXPLORATION_STEPS = 10
"""Minimum exploration budget of the cycle."""
TIME_TARGET = 10.0
"""Seconds within which a 100-location cycle with 10 or 20 robots must be planned."""
GAP_TARGET = 0.10
"""Largest objective gap of clustering on 30-location maps."""


@dataclass(frozen=True)
class Case:
    """One benchmark cycle: cave size and team size."""

    locations: int
    robots: int

    @property
    def name(self) -> str:
        return f"cave{self.locations}-{self.robots}r"

    @property
    def time_target(self) -> float | None:
        return TIME_TARGET if self.locations == 100 and self.robots >= 10 else None

    @property
    def gap_target(self) -> float | None:
        return GAP_TARGET if self.locations == 30 else None


FULL = [Case(n, r) for n in (30, 60, 100) for r in (5, 10, 20)]
QUICK = [Case(30, 5), Case(60, 10), Case(100, 10), Case(100, 20)]


def frontier_locations(world: World) -> list[str]:
    """Branch tips and the deepest known locations (file order)."""
    depth = nx.single_source_shortest_path_length(world.network.mobility, world.base)
    deepest = max(depth.values())
    tips = set(tunnel_frontiers(world))
    return [v for v in world.network.ids if v in tips or (depth.get(v) == deepest and v != world.base)]


def known_cave(world: World, robots: int, name: str) -> MissionState:
    """The whole cave known, frontiers at tips and deepest points, ``robots`` robots at the base (horizons in steps)."""
    depth = max(nx.single_source_shortest_path_length(world.network.mobility, world.base).values())
    team = [StateRobot(id="base", at=world.base, static=True, explorer=False)]
    team += [StateRobot(id=f"r{i}", at=world.base) for i in range(1, robots + 1)]
    return MissionState(
        name=name,
        network=world.network,
        base_robot="base",
        robots=team,
        frontiers=[StateFrontier(location=f) for f in frontier_locations(world)],
        exploration_steps=EXPLORATION_STEPS,
        max_horizon=max(24, depth + 2),
    )


def whole_size(state: MissionState) -> int:
    """The unclustered problem's size estimate (robots x arcs x deepest frontier)."""
    depth = nx.single_source_shortest_path_length(state.network.mobility, state.base.at)
    arcs = state.network.mobility.number_of_edges() + state.network.communication.number_of_edges()
    movers = sum(1 for r in state.robots if not r.static)
    return clustering.problem_size(movers, arcs, max(depth[f.location] for f in state.frontiers))


def _summary(cyc: CyclePlan, seconds: float) -> dict[str, Any]:
    return {
        "clusters": cyc.clusters,
        "pre_variables": cyc.pre_stats.variables,
        "pre_max_variables": cyc.pre_stats.max_variables,
        "post_variables": cyc.post_stats.variables,
        "post_max_variables": cyc.post_stats.max_variables,
        "pre_seconds": cyc.pre_stats.seconds,
        "post_seconds": cyc.post_stats.seconds,
        "pre_status": cyc.pre_stats.status,
        "post_status": cyc.post_stats.status,
        "pre_horizon": cyc.pre.plan.horizon if cyc.pre.plan else 0,
        "post_horizon": cyc.post.plan.horizon if cyc.post.plan else 0,
        "pre_objective": cyc.pre.plan.objective if cyc.pre.plan else 0.0,
        "post_objective": cyc.post.plan.objective if cyc.post.plan else 0.0,
        "objective": cyc.objective,
        "cycle_steps": cyc.timing.post_end,
        "explorers": len(cyc.exploration),
        "seconds": seconds,
        "valid": not check_cycle(cyc),
        "notes": list(cyc.notes),
    }


def run_case(
    case: Case, world: World, clusters: Any, time_limit: float, reference_limit: float, reference_max_size: int
) -> dict[str, Any]:
    """Plan one cycle (and its unclustered reference where affordable); failures become the row's status."""
    state = known_cave(world, case.robots, case.name)
    row: dict[str, Any] = {"case": case.name, "locations": case.locations, "robots": case.robots,
                           "frontiers": len(state.frontiers), "size": whole_size(state), "status": "ok"}
    began = time.perf_counter()
    try:
        cyc = plan_cycle(state, time_limit=time_limit, clusters=clusters)
        row.update(_summary(cyc, time.perf_counter() - began))
    except Exception as exc:  # a benchmark reports, it does not stop
        row["status"] = f"{type(exc).__name__}: {exc}"
        return row
    row["reference"] = None
    if row["clusters"] == 1:
        row["reference"] = {"status": "same", "objective": row["objective"], "seconds": 0.0}
    elif row["size"] <= reference_max_size:
        began = time.perf_counter()
        try:
            ref = plan_cycle(state, time_limit=reference_limit, clusters="off")
            summary = _summary(ref, time.perf_counter() - began)
            optimal = summary["pre_status"] == "optimal" and summary["post_status"] in ("optimal", "none")
            row["reference"] = summary | {"status": "optimal" if optimal else "not optimal"}
        except Exception as exc:
            row["reference"] = {"status": f"{type(exc).__name__}: {exc}"}
    else:
        row["reference"] = {"status": "skipped"}
    ref = row["reference"]
    row["gap"] = row["gap_to_found"] = None
    if ref.get("objective"):
        row["gap_to_found"] = (ref["objective"] - row["objective"]) / abs(ref["objective"])
        if ref.get("status") in ("optimal", "same"):
            row["gap"] = row["gap_to_found"]
    row["time_target"] = case.time_target
    row["time_met"] = None if case.time_target is None else row["seconds"] < case.time_target
    row["gap_target"] = case.gap_target
    row["gap_met"] = None if case.gap_target is None or row["gap"] is None else row["gap"] <= case.gap_target
    return row


COLUMNS = [
    ("case", "case"),
    ("frontiers", "fr"),
    ("clusters", "clusters"),
    ("variables", "variables pre/post (max)"),
    ("solve", "solve s pre/post"),
    ("seconds", "total s"),
    ("objectives", "objective pre/post"),
    ("objective", "objective"),
    ("cycle_steps", "cycle steps"),
    ("reference", "unclustered"),
    ("gap", "gap"),
    ("targets", "targets"),
]


def _cells(row: dict[str, Any]) -> list[str]:
    if row.get("status") != "ok":
        return [row["case"], str(row.get("frontiers", "-"))] + ["-"] * (len(COLUMNS) - 3) + [f"[red]{row['status']}[/]"]
    ref = row.get("reference") or {}
    if ref.get("status") == "same":
        ref_cell = "same plan"
    elif "objective" in ref:
        ref_cell = f"{ref['objective']:.2f} ({ref['status']}, {ref['seconds']:.0f} s)"
    else:
        ref_cell = str(ref.get("status", "-"))
    targets = []
    if row["time_met"] is not None:
        targets.append("[green]time met[/]" if row["time_met"] else "[red]time missed[/]")
    if row["gap_met"] is not None:
        targets.append("[green]gap met[/]" if row["gap_met"] else "[red]gap missed[/]")
    elif row["gap_target"] is not None:
        targets.append("[yellow]gap n/a[/]")
    if not row["valid"]:
        targets.append("[red]INVALID[/]")
    status = "" if row["pre_status"] == "optimal" and row["post_status"] in ("optimal", "none") else " *"
    return [
        row["case"],
        str(row["frontiers"]),
        str(row["clusters"]),
        f"{row['pre_variables']}/{row['post_variables']} ({max(row['pre_max_variables'], row['post_max_variables'])})",
        f"{row['pre_seconds']:.2f}/{row['post_seconds']:.2f}{status}",
        f"{row['seconds']:.2f}",
        f"{row['pre_objective']:.2f}/{row['post_objective']:.2f}",
        f"{row['objective']:.2f}",
        str(row["cycle_steps"]),
        ref_cell,
        _gap(row),
        ", ".join(targets) or "-",
    ]


def _gap(row: dict[str, Any]) -> str:
    """The gap to the unclustered optimum; in brackets, to a non-optimal unclustered plan (negative: clustering does better)."""
    if row["gap"] is not None:
        return f"{row['gap']:.2%}"
    found = row.get("gap_to_found")
    return "-" if found is None else f"[yellow]({found:.2%})[/]"


def table(rows: list[dict[str, Any]]) -> Table:
    """The results as a rich table (``*``: some MILP stopped at its time limit or a heuristic plan was kept)."""
    out = Table(title="cavex cycle planning benchmark", header_style="bold")
    for key, title in COLUMNS:
        out.add_column(title, justify="left" if key in ("case", "reference", "targets") else "right")
    for row in rows:
        out.add_row(*_cells(row))
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns the exit status (1 when a plan is invalid, 0 otherwise)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="only four cases (30x5, 60x10, 100x10, 100x20)")
    parser.add_argument("--only", default=None, help="comma-separated case names, e.g. cave30-5r,cave100-20r")
    parser.add_argument("--clusters", default="auto", help="auto, off or a number of clusters (default auto)")
    parser.add_argument("--time-limit", type=float, default=defaults.TIME_LIMIT,
                        help=f"seconds per solver call (default {defaults.TIME_LIMIT:g})")
    parser.add_argument("--reference-limit", type=float, default=120.0, help="seconds per unclustered solver call (default 120)")
    parser.add_argument("--reference-max-size", type=int, default=30000,
                        help="plan the unclustered reference only up to this size estimate (default 30000)")
    parser.add_argument("--size-limit", type=int, default=None, help="override planner.clustering.SIZE_LIMIT")
    parser.add_argument("--local-limit", type=int, default=None, help="override planner.clustering.LOCAL_LIMIT")
    parser.add_argument("--json", type=Path, default=Path("bench/results/cycle.json"), help="where to write the results")
    parser.add_argument("--render", type=Path, default=None, help="only print the table of an earlier results file")
    args = parser.parse_args(argv)
    console = Console()
    if not console.is_terminal:
        console = Console(width=220)
    if args.render is not None:
        import json

        rows: list[dict[str, Any]] = json.loads(args.render.read_text())["rows"]
        for row in rows:  # results written before the gap to a non-optimal plan was kept
            ref = row.get("reference") or {}
            if "gap_to_found" not in row and ref.get("objective") and row.get("objective") is not None:
                row["gap_to_found"] = (ref["objective"] - row["objective"]) / abs(ref["objective"])
        console.print(table(rows))
        return 0
    clusters: Any = int(args.clusters) if args.clusters.isdigit() else args.clusters
    if clusters not in ("auto", "off") and not isinstance(clusters, int):
        parser.error(f"--clusters: expected auto, off or a number, got {args.clusters!r}")
    if args.size_limit is not None:
        clustering.SIZE_LIMIT = args.size_limit
    if args.local_limit is not None:
        clustering.LOCAL_LIMIT = args.local_limit
    cases = QUICK if args.quick else FULL
    if args.only:
        wanted = {n.strip() for n in args.only.split(",") if n.strip()}
        unknown = wanted - {c.name for c in FULL}
        if unknown:
            parser.error(f"--only: unknown case(s) {', '.join(sorted(unknown))}; cases are {', '.join(c.name for c in FULL)}")
        cases = [c for c in FULL if c.name in wanted]
    worlds: dict[int, World] = {}
    rows = []
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        task = progress.add_task("planning", total=len(cases))
        for case in cases:
            if case.locations not in worlds:
                worlds[case.locations] = generate_cave(case.locations, seed=CAVE_SEED)
            progress.update(task, description=case.name)
            rows.append(
                run_case(case, worlds[case.locations], clusters, args.time_limit, args.reference_limit, args.reference_max_size)
            )
            progress.advance(task)
    console.print(table(rows))
    result = {
        "format": "cavex-bench-cycle/1",
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "processor": platform.processor()},
        "cave_seed": CAVE_SEED,
        "clusters": clusters,
        "time_limit": args.time_limit,
        "reference_limit": args.reference_limit,
        "reference_max_size": args.reference_max_size,
        "size_limit": clustering.SIZE_LIMIT,
        "local_limit": clustering.LOCAL_LIMIT,
        "exploration_steps": EXPLORATION_STEPS,
        "cases": [asdict(c) | {"name": c.name} for c in cases],
        "rows": rows,
    }
    write_json(args.json, result)
    console.print("[bold]*[/]: some MILP stopped at its time limit, or a heuristic plan was kept; "
                  "(gap): against an unclustered plan that is not optimal, negative when clustering does better")
    console.print(f"results: {args.json}")
    return 1 if any(r.get("status") == "ok" and not r["valid"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
