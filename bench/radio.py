"""The two radios: how far each plan's messages reach, and every policy under the tunnel radio: tables and JSON.

Usage (from the repository root)::

    .venv/bin/python bench/radio.py [--world cave100] [--robots 10] [--seeds 1-10] [--radios range,tunnel]
                                    [--policies cavex,paper,sneakernet,relay-chain,rendezvous,oracle]
                                    [--out bench/results/radio] [--json bench/results/radio.json] [--skip-compare]

Two parts, both on generated caves (one per seed) under ``range`` (a
neighbour only) and ``tunnel`` (the SubT model, :mod:`sim.radio_model`):

1. **ExtCom per plan** (the default policy in the in-process simulator): for
   every cycle's plans, the messages between robots at different locations
   (ExtCom) and how many locations each one spans (moves between the sender's
   and the receiver's location), the plans' horizons, the data and home steps
   and the planning time;
2. **the comparison**: ``cavex compare`` (:func:`sim.experiments.compare.run_compare`) of
   every policy on the same worlds, once per radio, into ``OUT/<radio>/``
   (``results.csv``, figures, ``summary.md``; a rerun keeps the rows there).
   The table gives each policy's mean data step and latency with their spread.

Rerun it on the code of the day: the missions run on whatever the policies are
then. The JSON holds every mission of part 1 and the means of both parts.
"""

from __future__ import annotations

import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(_ROOT)

import argparse
import datetime as _dt
import os
import platform
import statistics
import time
from typing import Any

from rich.console import Console
from rich.table import Table

from planner.files import write_json
from sim.experiments.executors import parse_counts
from sim.mission import Mission
from sim.scenario import world_for

RADIOS = ["range", "tunnel"]
POLICIES = ["cavex", "paper", "sneakernet", "relay-chain", "rendezvous", "oracle"]


def plan_reach(world: str, robots: int, seed: int, radio: str) -> dict[str, Any]:
    """One mission of the default policy: its plans' ExtCom messages and how far each reaches."""
    w = world_for(f"{world}:{radio}", seed)
    mission = Mission(w, robots, seed=seed)
    began = time.perf_counter()
    result = mission.run()
    wall = time.perf_counter() - began
    hops = w.network.hops
    spans: list[int] = []
    per_plan: list[int] = []
    horizons: list[int] = []
    for cyc in mission.station.cycles:
        for phase in (cyc.pre, cyc.post):
            if phase.plan is None:
                continue
            plan = phase.plan
            horizons.append(plan.horizon)
            ext = [hops[plan.trajectories[c.sender][c.t]][plan.trajectories[c.receiver][c.t]]
                   for c in plan.communications
                   if plan.trajectories[c.sender][c.t] != plan.trajectories[c.receiver][c.t]]
            per_plan.append(len(ext))
            spans += ext
    return {
        "world": world, "radio": radio, "robots": robots, "seed": seed, "complete": result.complete,
        "communication_edges": len(w.network.communication_edges), "plans": len(per_plan),
        "ext_com_per_plan": round(statistics.fmean(per_plan), 2) if per_plan else 0.0,
        "ext_com": sum(per_plan), "span_mean": round(statistics.fmean(spans), 2) if spans else 0.0,
        "span_max": max(spans, default=0),
        "multi_location_share": round(sum(s > 1 for s in spans) / len(spans), 3) if spans else 0.0,
        "horizon_mean": round(statistics.fmean(horizons), 2) if horizons else 0.0,
        "data_step": result.steps, "home_step": result.home_step, "cycles": result.cycles,
        "planning_seconds": round(result.planning_seconds_total, 2), "wall_seconds": round(wall, 2),
    }


def reach_means(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for radio in dict.fromkeys(r["radio"] for r in rows):
        g = [r for r in rows if r["radio"] == radio]
        m = {k: round(statistics.fmean(float(r[k]) for r in g), 2) for k in (
            "communication_edges", "plans", "ext_com_per_plan", "span_mean", "multi_location_share", "horizon_mean",
            "data_step", "home_step", "cycles", "planning_seconds")}
        m.update(radio=radio, missions=len(g), complete=sum(bool(r["complete"]) for r in g),
                 span_max=max(r["span_max"] for r in g))
        out.append(m)
    return out


def reach_table(means: list[dict[str, Any]], title: str) -> Table:
    t = Table(title=title)
    for col in ("radio", "complete", "comm. edges", "plans", "ExtCom / plan", "span mean", "span max",
                "ExtCom over >1 location", "horizon / plan", "cycles", "data step", "home step", "planning s"):
        t.add_column(col, justify="left" if col == "radio" else "right")
    for m in means:
        t.add_row(m["radio"], f"{m['complete']}/{m['missions']}", f"{m['communication_edges']:.0f}", f"{m['plans']:.1f}",
                  f"{m['ext_com_per_plan']:.1f}", f"{m['span_mean']:.2f}", str(m["span_max"]),
                  f"{100 * m['multi_location_share']:.0f} %", f"{m['horizon_mean']:.1f}", f"{m['cycles']:.1f}",
                  f"{m['data_step']:.1f}", f"{m['home_step']:.1f}", f"{m['planning_seconds']:.1f}")
    return t


def compare_means(rows: list[dict[str, str]], radio: str) -> list[dict[str, Any]]:
    out = []
    for policy in dict.fromkeys(r["policy"] for r in rows):
        g = [r for r in rows if r["policy"] == policy]
        data = [float(r["data_step"]) for r in g]
        lat = [float(r["latency_mean"]) for r in g]
        out.append({
            "radio": radio, "policy": policy, "missions": len(g), "complete": sum(r["complete"] == "True" for r in g),
            "data_step": round(statistics.fmean(data), 1), "data_step_sd": round(statistics.pstdev(data), 1),
            "latency_mean": round(statistics.fmean(lat), 1), "latency_sd": round(statistics.pstdev(lat), 1),
            "messages": round(statistics.fmean(float(r["messages"] or 0) for r in g), 1),
        })
    return out


def compare_table(means: list[dict[str, Any]], title: str) -> Table:
    t = Table(title=title)
    for col in ("radio", "policy", "complete", "data step", "latency", "messages"):
        t.add_column(col, justify="left" if col in ("radio", "policy") else "right")
    for m in means:
        t.add_row(m["radio"], m["policy"], f"{m['complete']}/{m['missions']}",
                  f"{m['data_step']:.1f} ± {m['data_step_sd']:.1f}", f"{m['latency_mean']:.1f} ± {m['latency_sd']:.1f}",
                  f"{m['messages']:.0f}")
    return t


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="cave100")
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--radios", default=",".join(RADIOS))
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--out", type=Path, default=_ROOT / "bench" / "results" / "radio")
    ap.add_argument("--json", type=Path, default=_ROOT / "bench" / "results" / "radio.json")
    ap.add_argument("--skip-compare", action="store_true", help="part 1 only")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="worker processes for the comparison")
    args = ap.parse_args(argv)
    console = Console(width=200)
    seeds = parse_counts(args.seeds, "--seeds")
    radios = [r.strip() for r in args.radios.split(",") if r.strip()]
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    meta = {"bench": "radio", "machine": platform.node(), "python": platform.python_version(),
            "load_before": os.getloadavg(), "world": args.world, "robots": args.robots, "seeds": seeds}
    reach: list[dict[str, Any]] = []
    for radio in radios:
        for seed in seeds:
            row = plan_reach(args.world, args.robots, seed, radio)
            reach.append(row)
            console.print(f"{args.world} x {args.robots} {radio} seed {seed}: ExtCom/plan {row['ext_com_per_plan']}, "
                          f"span max {row['span_max']}, data {row['data_step']}, planning {row['planning_seconds']} s",
                          highlight=False)
    means = reach_means(reach)
    console.print(reach_table(means, f"ExtCom per plan under each radio: {args.world} x {args.robots}, "
                                     f"default policy, seeds {args.seeds} (means)"))
    compared: list[dict[str, Any]] = []
    if not args.skip_compare:
        from sim.experiments.compare import run_compare

        for radio in radios:
            run = run_compare(f"{args.world}:{radio}", [args.robots], seeds, policies, args.out / radio,
                              workers=args.jobs, executor="local")
            if run.failures:
                console.print(f"[red]{len(run.failures)} mission(s) failed under {radio}[/]")
            compared += compare_means(run.rows, radio)
        console.print(compare_table(compared, f"Policies under each radio: {args.world} x {args.robots}, "
                                              f"seeds {args.seeds} (mean ± sd)"))
    meta["load_after"] = os.getloadavg()
    write_json(args.json, {**meta, "when": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                           "reach": reach, "reach_means": means, "compare_means": compared})
    console.print(f"JSON {args.json}" + ("" if args.skip_compare else f", comparison folders {args.out}/<radio>"),
                  highlight=False)


if __name__ == "__main__":
    main()
