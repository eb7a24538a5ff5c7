"""The experiment of the paper's Figures 7 and 8: missions over a range of team sizes.

For every number of robots and every seed one simulated mission runs
(:func:`sim.mission.Mission`); the rows go to ``results.csv`` and two
figures are drawn from them:

* ``fig7.png``: each robot's transitions (grey points), their mean and
  standard deviation (black), and the total exploration time (mission
  ``steps``, right axis), against the number of robots;
* ``fig8.png``: per plan (one per cycle: pre- plus post-exploration plan),
  the mean number of transitions of all robots, of messages across
  communication edges (ExtCom) and of messages between robots at one location
  (IntCom), against the number of robots.

With several seeds the points pool every mission and the lines show the mean
over seeds with the standard deviation as error bars. A built-in world name
``caveN`` is the generated cave of N locations for each seed
(:func:`sim.cave.generate_cave`); a world file is the same for every seed.
"""

from __future__ import annotations

import csv
import re
import statistics
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cavex.errors import FieldError, InvalidInput
from planner.files import write_json
from sim.mission import CycleRecord, Mission, MissionResult
from sim.world import World, load_world

__all__ = ["SweepRow", "parse_counts", "world_for", "run_sweep", "write_results", "fig7", "fig8", "CSV_COLUMNS"]

_NAMED = re.compile(r"^cave(\d+)$")

CSV_COLUMNS = [
    "world",
    "robots",
    "seed",
    "complete",
    "robots_home",
    "cycles",
    "steps",
    "home_step",
    "locations_known_at_base",
    "locations_total",
    "transitions_mean",
    "transitions_std",
    "transitions",
    "plan_transitions_mean",
    "ext_com_per_plan",
    "int_com_per_plan",
    "planning_seconds",
    "wall_seconds",
    "reason",
]
"""Columns of ``results.csv``; ``transitions`` lists every robot's count, separated by spaces."""


@dataclass
class SweepRow:
    """One mission of the sweep: its result and its cycles."""

    robots: int
    seed: int
    result: MissionResult
    cycles: list[CycleRecord]
    reason: str

    @property
    def transitions(self) -> list[int]:
        return list(self.result.transitions.values())

    def per_plan(self) -> tuple[float, float, float]:
        """Mean transitions, ExtCom and IntCom per cycle plan (0 without plans)."""
        if not self.cycles:
            return 0.0, 0.0, 0.0
        return (
            statistics.fmean(c.plan_moves for c in self.cycles),
            statistics.fmean(c.ext_com for c in self.cycles),
            statistics.fmean(c.int_com for c in self.cycles),
        )

    def csv(self) -> dict[str, object]:
        r = self.result
        t = self.transitions
        moves, ext, internal = self.per_plan()
        return {
            "world": r.world,
            "robots": self.robots,
            "seed": self.seed,
            "complete": r.complete,
            "robots_home": r.robots_home,
            "cycles": r.cycles,
            "steps": r.steps,
            "home_step": r.home_step,
            "locations_known_at_base": r.locations_known_at_base,
            "locations_total": r.locations_total,
            "transitions_mean": round(statistics.fmean(t), 3),
            "transitions_std": round(statistics.pstdev(t), 3),
            "transitions": " ".join(str(x) for x in t),
            "plan_transitions_mean": round(moves, 3),
            "ext_com_per_plan": round(ext, 3),
            "int_com_per_plan": round(internal, 3),
            "planning_seconds": r.planning_seconds_total,
            "wall_seconds": r.wall_seconds,
            "reason": self.reason,
        }


def parse_counts(text: str, what: str = "--robots") -> list[int]:
    """``"1-20"``, ``"1,2,5"`` or ``"1-5,10"`` -> sorted whole numbers >= 1 (duplicates dropped).

    Raises
    ------
    InvalidInput
        Naming ``what`` and the part that is not a number or a range ``a-b`` with ``1 <= a <= b``.
    """
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if m is None:
            raise InvalidInput(what, [FieldError("", f"{part!r} is not a number or a range like 1-20 (in {text!r})")])
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        if a < 1 or b < a:
            raise InvalidInput(what, [FieldError("", f"{part!r}: a range a-b needs 1 <= a <= b")])
        out.update(range(a, b + 1))
    return sorted(out)


def world_for(spec: str, seed: int) -> World:
    """The world a ``--world`` value names: a ``cavex-world/1`` file, or ``caveN`` (generated with ``seed``).

    Raises
    ------
    InvalidInput
        When ``spec`` is neither an existing file nor ``caveN``, or the file is not a valid world.
    """
    path = Path(spec)
    if path.is_file():
        return load_world(path)
    m = _NAMED.match(spec)
    if m is None:
        raise InvalidInput("--world", [FieldError("", f"{spec!r} is neither a world file nor a built-in cave name like cave100")])
    from sim.cave import generate_cave

    return generate_cave(locations=int(m.group(1)), seed=seed, name=spec)


def run_sweep(
    world: str,
    robots: Iterable[int],
    seeds: Iterable[int],
    out: str | Path,
    solver: str = "highs",
    time_limit: float | None = 10.0,
    exploration_steps: int = 10,
    max_cycles: int = 200,
    done: Callable[[SweepRow], None] | None = None,
) -> list[SweepRow]:
    """Run every mission of the sweep and write ``out/results.csv``, ``fig7.png``, ``fig8.png``.

    Each mission's result also goes to ``out/missions/<world>-n<robots>-s<seed>.json``.
    ``done`` is called after every mission (for progress displays).
    """
    out = Path(out)
    (out / "missions").mkdir(parents=True, exist_ok=True)
    rows: list[SweepRow] = []
    seeds = list(seeds)
    for n in robots:
        for seed in seeds:
            w = world_for(world, seed)
            mission = Mission(
                w, n, seed=seed, solver=solver, time_limit=time_limit,
                exploration_steps=exploration_steps, max_cycles=max_cycles,
            )
            result = mission.run()
            write_json(out / "missions" / f"{Path(world).stem}-n{n}-s{seed}.json", result.dump())
            row = SweepRow(robots=n, seed=seed, result=result, cycles=mission.trace.cycles, reason=mission.reason)
            rows.append(row)
            if done is not None:
                done(row)
    write_results(rows, out / "results.csv")
    fig7(rows, out / "fig7.png")
    fig8(rows, out / "fig8.png")
    return rows


def write_results(rows: list[SweepRow], path: str | Path) -> Path:
    """The sweep as CSV, one mission per row (:data:`CSV_COLUMNS`)."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow(row.csv())
    return path


def _by_count(rows: list[SweepRow]) -> dict[int, list[SweepRow]]:
    groups: dict[int, list[SweepRow]] = {}
    for row in rows:
        groups.setdefault(row.robots, []).append(row)
    return dict(sorted(groups.items()))


def _mean_sd(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), (statistics.pstdev(values) if len(values) > 1 else 0.0)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=100)
    return path


def _title(rows: list[SweepRow]) -> str:
    worlds = sorted({r.result.world for r in rows})
    seeds = sorted({r.seed for r in rows})
    return f"{', '.join(worlds)}; seeds {', '.join(map(str, seeds))}"


def fig7(rows: list[SweepRow], path: str | Path) -> Path:
    """Transitions per robot (grey points, mean and standard deviation in black) and exploration time."""
    groups = _by_count(rows)
    fig = Figure(figsize=(8, 4.8))
    ax = fig.add_subplot()
    for n, group in groups.items():
        values = [t for row in group for t in row.transitions]
        k = len(values)
        xs = [n + (0.3 * (i / (k - 1) - 0.5) if k > 1 else 0.0) for i in range(k)]
        ax.scatter(xs, values, s=14, color="#8a8a8a", alpha=0.8, linewidths=0, zorder=2)
    counts = list(groups)
    stats = [_mean_sd([float(t) for row in g for t in row.transitions]) for g in groups.values()]
    ax.errorbar(counts, [m for m, _ in stats], yerr=[s for _, s in stats], color="black", marker="o",
                markersize=4, capsize=3, linewidth=1.5, zorder=3, label="transitions per robot (mean, sd)")
    ax.set_xlabel("number of robots")
    ax.set_ylabel("transitions per robot")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    right = ax.twinx()
    steps = [_mean_sd([float(row.result.steps) for row in g]) for g in groups.values()]
    right.errorbar(counts, [m for m, _ in steps], yerr=[s for _, s in steps], color="#c0392b", marker="s",
                   markersize=4, capsize=3, linewidth=1.5, linestyle="--", zorder=3, label="exploration time")
    right.set_ylabel("total exploration time (steps)", color="#c0392b")
    right.tick_params(axis="y", colors="#c0392b")
    right.set_ylim(bottom=0)
    incomplete = [row for row in rows if not row.result.complete]
    if incomplete:
        ax.scatter([r.robots for r in incomplete], [0] * len(incomplete), marker="x", color="#c0392b", zorder=4,
                   label="incomplete mission")
    handles = ax.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper center", fontsize=8, frameon=False)
    ax.set_xticks(counts)
    ax.set_title(f"Transitions and exploration time ({_title(rows)})", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def fig8(rows: list[SweepRow], path: str | Path) -> Path:
    """Mean transitions, ExtCom and IntCom per plan against the number of robots."""
    groups = _by_count(rows)
    counts = list(groups)
    fig = Figure(figsize=(8, 4.8))
    ax = fig.add_subplot()
    series = (
        (0, "transitions per plan", "black", "o", "-"),
        (1, "ExtCom per plan", "#1f77b4", "s", "--"),
        (2, "IntCom per plan", "#2ca02c", "^", ":"),
    )
    for k, label, colour, marker, style in series:
        stats = [_mean_sd([row.per_plan()[k] for row in g]) for g in groups.values()]
        ax.errorbar(counts, [m for m, _ in stats], yerr=[s for _, s in stats], color=colour, marker=marker,
                    markersize=4, capsize=3, linewidth=1.5, linestyle=style, label=label)
    ax.set_xlabel("number of robots")
    ax.set_ylabel("mean per plan (pre- + post-exploration)")
    ax.set_ylim(bottom=0)
    ax.set_xticks(counts)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, frameon=False)
    ax.set_title(f"Transitions and messages per plan ({_title(rows)})", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
