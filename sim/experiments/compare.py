"""``cavex compare``: every policy on the same worlds, team sizes and seeds, measured alike.

One mission per policy, team size and seed (:func:`sim.experiments.baselines.run_policy`),
run by an executor (:mod:`sim.experiments.executors`); ``DIR/results.csv`` holds one row
per mission (:data:`COLUMNS`), and three figures are drawn from it:

* ``coverage.png``: locations on the base station's map over time, per
  policy (mean over seeds), for a few team sizes;
* ``data_step.png``: the data step against the team size, mean with a ±sd band,
  and the physical floor no policy can beat (:func:`sim.experiments.metrics.first_sight_bound`);
* ``latency.png``: the mean data latency against the team size (mean ± sd
  band) and the mean of the maximum latency (dashed).

When one or two robots take far longer than any team, these two have a
second, larger panel with the y axis cut where the policies differ
(:func:`zoom_top`).

``summary.md`` is the table of means per team size and policy, with that floor.

``oracle`` (:mod:`sim.experiments.baselines.oracle`) is a reference that reads the whole
cave, a bound and not a baseline; every table and figure names it so.

With ``best_tuned`` (``cavex compare --best-tuned``) each baseline also runs at
every value of its tuning grid (:mod:`sim.experiments.tuning`) on every comparison
mission, and the tables and figures add, beside the baseline as tuned
elsewhere, the baseline at its best value for each world and team size (one
value for all the world's seeds, as a user tuning it for that deployment
would set it) by the tuning protocol's objective (``POLICY@best``, labelled
"best here"): a policy that beats that does not win by the baselines' luck.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from cavex import defaults
from sim.experiments.executors import KEY_COLUMNS, Job, Outcome, ResultsFile, TableRun, run_table
from sim.experiments.metrics import coverage_at, parse_coverage
from sim.figures import mean_sd, save_figure

__all__ = [
    "BEST_SUFFIX",
    "COLOURS",
    "COLUMNS",
    "COMPARE_TASK",
    "best_tuned_rows",
    "compare_jobs",
    "compare_row",
    "data_step_floor",
    "draw_figures",
    "label",
    "row_params",
    "run_compare",
    "shown_rows",
    "summary_table",
    "trial_job",
    "zoom_top",
]

COMPARE_TASK = "sim.experiments.compare:compare_row"
"""What a compare job names as the function that makes its row (:attr:`~sim.experiments.executors.Job.task`)."""

BEST_SUFFIX = "@best"
"""Appended to a baseline's name for its rows at the best grid value on each mission (``--best-tuned``)."""

COLUMNS = [
    *KEY_COLUMNS,
    "complete",
    "robots_home",
    "data_step",
    "home_step",
    "transitions_mean",
    "transitions_per_robot_per_plan",
    "latency_mean",
    "latency_max",
    "messages",
    "locations_known_at_base",
    "locations_total",
    "plans",
    "idle_share",
    "coverage",
    "note",
]
"""Columns of the comparison's ``results.csv``; ``coverage`` holds change points ``step:count``."""

COLOURS = {"paper": "#7f7f7f", "cavex": "black", "sneakernet": "#1f77b4", "relay-chain": "#2ca02c", "rendezvous": "#d62728",
           "oracle": "#e377c2"}


def label(policy: str) -> str:
    """How tables and figures name a policy (the oracle as a bound, a ``@best`` row as "best here")."""
    from sim.experiments.baselines import policy_label

    if policy.endswith(BEST_SUFFIX):
        return f"{policy.removesuffix(BEST_SUFFIX)} (best here)"
    return policy_label(policy)


def trial_job(
    policy: str, world: str, robots: int, seed: int, params: dict[str, int], *,
    exploration_steps: int = defaults.EXPLORATION_STEPS, time_limit: float | None = defaults.TIME_LIMIT, solver: str = "highs",
) -> Job:
    """The job of one mission at the grid values ``params`` (a planned policy's budget goes to the job's own field)."""
    rest = dict(params)
    budget = rest.pop("exploration_steps", exploration_steps)
    return Job(COMPARE_TASK, policy, world, robots, seed, budget, tuple(sorted(rest.items())), time_limit, solver)


def row_params(row: dict[str, str]) -> dict[str, int]:
    """The parameters a row ran with, as a grid names them (a planned policy's budget included)."""
    from sim.experiments.baselines import PLANNED

    out = {k: int(v) for k, v in (part.split("=") for part in row["params"].split())}
    if row["policy"] in PLANNED:
        out["exploration_steps"] = int(row["exploration_steps"])
    return out


def compare_jobs(
    world: str, robots: Sequence[int], seeds: Sequence[int], policies: Sequence[str], *,
    exploration_steps: int = defaults.EXPLORATION_STEPS, time_limit: float | None = defaults.TIME_LIMIT, solver: str = "highs",
    params: dict[str, dict[str, int]] | None = None, best_tuned: bool = False,
) -> list[Job]:
    """The comparison's jobs, policy by policy, then team size, then seed; then the grid trials of ``best_tuned``."""
    from sim.experiments.baselines import BASELINES, DEFAULTS
    from sim.experiments.candidates import candidates

    params = params or {}
    jobs = [  # a planned policy's given exploration_steps goes to the job's own field, as in a tuning trial
        trial_job(p, world, n, s, params.get(p, {}), exploration_steps=exploration_steps, time_limit=time_limit,
                  solver=solver)
        for p in policies for n in robots for s in seeds
    ]
    if best_tuned:
        jobs += [
            trial_job(p, world, n, s, c, exploration_steps=exploration_steps, time_limit=time_limit, solver=solver)
            for p in policies if p in BASELINES for c in candidates(p) if c != {**DEFAULTS[p], **params.get(p, {})}
            for n in robots for s in seeds
        ]
    return jobs


def compare_row(job: Job) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run one comparison job (on a worker) and return its row."""
    from sim.experiments.baselines import PLANNED, run_policy
    from sim.scenario import world_for

    w = world_for(job.world, job.seed)
    if job.policy in PLANNED:
        m = run_policy(job.policy, w, job.robots, job.seed, exploration_steps=job.exploration_steps,
                       time_limit=job.time_limit, solver=job.solver, **dict(job.params))
    else:
        m = run_policy(job.policy, w, job.robots, job.seed, **dict(job.params))
    row = m.row()
    for k in ("policy", "world", "robots", "seed"):
        row.pop(k)
    return row, {"clock": m.clock()}


def run_compare(
    world: str, robots: Sequence[int], seeds: Sequence[int], policies: Sequence[str], out: str | Path, *,
    executor: str = "local", workers: int = 1, scheduler: str | None = None, client: Any = None,
    exploration_steps: int = defaults.EXPLORATION_STEPS, time_limit: float | None = defaults.TIME_LIMIT, solver: str = "highs",
    params: dict[str, dict[str, int]] | None = None, done: Callable[[Outcome], None] | None = None,
    best_tuned: bool = False,
) -> TableRun:
    """Run the comparison (skipping rows already in ``out/results.csv``), draw its figures and its summary.

    The figures and the summary show each policy's rows at its given (tuned)
    parameters and, with ``best_tuned``, each baseline's best rows
    (:func:`best_tuned_rows`); ``results.csv`` holds every trial.
    """
    out = Path(out)
    params = params or {}
    jobs = compare_jobs(world, robots, seeds, policies, exploration_steps=exploration_steps,
                        time_limit=time_limit, solver=solver, params=params, best_tuned=best_tuned)
    run = run_table(jobs, ResultsFile(out / "results.csv", COLUMNS), executor=executor, workers=workers,
                    scheduler=scheduler, client=client, done=done)
    if run.rows:
        main = compare_jobs(world, robots, seeds, policies, exploration_steps=exploration_steps,
                            time_limit=time_limit, solver=solver, params=params)
        shown = main_rows(run.rows, main)
        if best_tuned:
            shown = _ordered(shown + best_tuned_rows(run.rows, policies, params), policies)
        draw_figures(shown, out)
        (out / "summary.md").write_text(summary_table(shown), encoding="utf-8")
    return run


def main_rows(rows: list[dict[str, str]], jobs: Sequence[Job]) -> list[dict[str, str]]:
    """The rows of ``jobs``, each policy at its given parameters (not the grid trials of ``--best-tuned``)."""
    keys = {j.key for j in jobs}
    return [r for r in rows if tuple(r[c] for c in KEY_COLUMNS) in keys]


def best_tuned_rows(
    rows: list[dict[str, str]], policies: Sequence[str], params: dict[str, dict[str, int]] | None = None,
) -> list[dict[str, str]]:
    """Each baseline's rows at its best grid value on each world and team size, as ``POLICY@best``.

    A baseline tuned at its best for a deployment: for each world and team
    size, the grid value whose missions (one per seed) score best by the
    tuning protocol's objective (:func:`sim.experiments.candidates.objective`
    and :func:`~sim.experiments.candidates.best_of`: the lower mean data
    step, an incomplete mission counting as the step limit, within 1 % a tie
    broken by the lower mean latency, then by the earlier grid value), and
    that value's row for every seed; the rows' ``params`` say which value it
    is. One value for all the seeds, as a user would set it: not each seed's
    own best, picked with hindsight.
    """
    from sim.experiments.candidates import best_of, objective

    out = []
    for trials in _trials(rows, policies, params).values():
        out += [{**r, "policy": r["policy"] + BEST_SUFFIX} for r in best_of(list(trials.values()), objective)]
    return out


def _trials(
    rows: list[dict[str, str]], policies: Sequence[str], params: dict[str, dict[str, int]] | None,
) -> dict[tuple[str, str, str], dict[str, list[dict[str, str]]]]:
    """Each baseline's grid trials per (policy, world, team size): its rows by grid value, in grid order."""
    from sim.experiments.baselines import BASELINES, DEFAULTS
    from sim.experiments.candidates import candidates, params_text

    params = params or {}
    out: dict[tuple[str, str, str], dict[str, list[dict[str, str]]]] = {}
    for p in policies:
        if p not in BASELINES:
            continue
        main, given = params_text(params.get(p, {})), params_text({**DEFAULTS[p], **params.get(p, {})})
        order = {params_text(c): i for i, c in enumerate(candidates(p))}
        groups: dict[tuple[str, str, str], dict[str, list[dict[str, str]]]] = {}
        for r in sorted((r for r in rows if r["policy"] == p), key=lambda r: int(r["seed"])):
            text = given if r["params"] == main else r["params"]  # the row at the given values is the grid's candidate
            groups.setdefault((p, r["world"], r["robots"]), {}).setdefault(text, []).append({**r, "params": text})
        for key, trials in groups.items():
            out[key] = dict(sorted(trials.items(), key=lambda kv: order.get(kv[0], len(order))))
    return out


def shown_rows(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """What a comparison's figures and summary show of a whole ``results.csv`` (as :func:`run_compare` draws them).

    Every policy at its given parameters, not the grid trials of ``--best-tuned``
    (a baseline's trial rows carry ``params``); where those trials were run,
    each baseline at its best beside it (:func:`best_tuned_rows`).
    """
    from sim.experiments.baselines import BASELINES

    main = [r for r in rows if r["params"] == "" or r["policy"] not in BASELINES]
    policies = list(dict.fromkeys(r["policy"] for r in main))
    if len(main) < len(rows):
        main = _ordered(main + best_tuned_rows(rows, policies), policies)
    return main


def _ordered(rows: list[dict[str, str]], policies: Sequence[str]) -> list[dict[str, str]]:
    """Rows with each ``POLICY@best`` right after its policy."""
    rank = {}
    for i, p in enumerate(policies):
        rank[p], rank[p + BEST_SUFFIX] = 2 * i, 2 * i + 1
    return sorted(rows, key=lambda r: rank.get(r["policy"], len(rank)))


# ------------------------------------------------------------------ tables
def _groups(rows: list[dict[str, str]]) -> dict[str, dict[int, list[dict[str, str]]]]:
    out: dict[str, dict[int, list[dict[str, str]]]] = {}
    for r in rows:
        out.setdefault(r["policy"], {}).setdefault(int(r["robots"]), []).append(r)
    return {p: dict(sorted(g.items())) for p, g in out.items()}


def data_step_floor(rows: list[dict[str, str]]) -> float:
    """The mean over the rows' worlds (one per world and seed) of the data step no policy can beat."""
    from sim.experiments.metrics import first_sight_bound
    from sim.scenario import world_for

    bounds = []
    for world, seed in sorted({(r["world"], int(r["seed"])) for r in rows}):
        w = world_for(world, seed)
        bounds.append(first_sight_bound(w.network, w.base))
    return statistics.fmean(bounds) if bounds else 0.0


def summary_table(rows: list[dict[str, str]]) -> str:
    """Markdown: per team size, each policy's mean data step and mean latency (incomplete missions marked)."""
    groups = _groups(rows)
    policies = list(groups)
    sizes = sorted({n for g in groups.values() for n in g})
    floor = data_step_floor(rows)
    head = "| robots | " + " | ".join(f"{label(p)} data_step / latency" for p in policies) + " |"
    lines = [(f"Mean over seeds; no policy can have all data at the base before step {floor:.0f} "
              "(the farthest location's first sighting).")]
    if any(p == "oracle" for p in policies):
        lines.append("oracle is a reference schedule that knows the whole cave: a bound, not a baseline.")
    best = [p for p in policies if p.endswith(BEST_SUFFIX)]
    if best:
        lines.append("A baseline without a mark runs as tuned elsewhere (sim.experiments.tuning); "
                     "\"(best here)\" is the same baseline at its best grid value for each world and team "
                     "size (one value for all its seeds), by the tuning objective.")
    lines += ["", head, "|" + "---|" * (len(policies) + 1)]
    for n in sizes:
        cells = []
        for p in policies:
            g = groups[p].get(n, [])
            if not g:
                cells.append("-")
                continue
            d = statistics.fmean(float(r["data_step"]) for r in g)
            lat = statistics.fmean(float(r["latency_mean"]) for r in g)
            bad = sum(1 for r in g if r["complete"] != "True")
            cells.append(f"{d:.0f} / {lat:.1f}" + (f" ({bad} incomplete)" if bad else ""))
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    for p in best:
        chosen = {n: ", ".join(dict.fromkeys(r["params"] for r in g)) for n, g in sorted(groups[p].items())}
        lines += ["", f"{label(p)}: " + "; ".join(f"{n} robots {v}" for n, v in chosen.items())]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ figures
def _colour(policy: str) -> str:
    return COLOURS.get(policy.removesuffix(BEST_SUFFIX), "#9467bd")


def _style(policy: str) -> str:
    """A ``@best`` row dash-dots its baseline's colour; the oracle is dotted."""
    return "-." if policy.endswith(BEST_SUFFIX) else ":" if policy == "oracle" else "-"


def _band(ax: Any, groups: dict[int, list[dict[str, str]]], column: str, policy: str, name: str) -> None:
    xs = list(groups)
    stats = [mean_sd([float(r[column]) for r in g]) for g in groups.values()]
    mean = [m for m, _ in stats]
    colour = _colour(policy)
    ax.plot(xs, mean, color=colour, marker="o", markersize=3, linewidth=1.5, linestyle=_style(policy), label=name)
    if not policy.endswith(BEST_SUFFIX):
        ax.fill_between(xs, [m - s for m, s in stats], [m + s for m, s in stats], color=colour, alpha=0.15, linewidth=0)


def _title(rows: list[dict[str, str]]) -> str:
    worlds = sorted({r["world"] for r in rows})
    seeds = sorted({int(r["seed"]) for r in rows})
    span = f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 2 else ", ".join(map(str, seeds))
    return f"{', '.join(worlds)}; seeds {span}"


def zoom_top(groups: dict[str, dict[int, list[dict[str, str]]]], column: str) -> float | None:
    """Where to cut the y axis so that it shows where the policies differ, or ``None`` when nothing needs cutting.

    The top is 1.1 x the largest mean + sd over every policy at the third
    smallest team size and above: one or two robots (one robot carrying all
    the data) can take several times longer than any team, and would squash
    the range in which the policies compare. No cut when that top is above
    half of the whole range, or when there are fewer than five team sizes.
    """
    sizes = sorted({n for g in groups.values() for n in g})
    if len(sizes) < 5:
        return None
    highs: list[float] = []
    every: list[float] = []
    for g in groups.values():
        for n, rows in g.items():
            mean, sd = mean_sd([float(r[column]) for r in rows])
            every.append(mean + sd)
            if n >= sizes[2]:
                highs.append(mean + sd)
    top = 1.1 * max(highs)
    return top if top < 0.5 * max(every) else None


def _policy_lines(ax: Any, groups: dict[str, dict[int, list[dict[str, str]]]], column: str, labels: bool) -> None:
    for p, g in groups.items():
        colour = _colour(p)
        _band(ax, g, column, p, label(p) if labels else "_" + p)
        if column == "latency_mean" and not p.endswith(BEST_SUFFIX):
            ax.plot(list(g), [statistics.fmean(float(r["latency_max"]) for r in v) for v in g.values()],
                    color=colour, linestyle="--", linewidth=1, alpha=0.7)


def _by_robots(ax: Any) -> None:
    ax.set_xlabel("number of robots")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)


def draw_figures(rows: list[dict[str, str]], out: str | Path) -> list[Path]:
    """``coverage.png``, ``data_step.png`` and ``latency.png`` from the comparison's rows.

    When a few small teams take far longer than the rest (:func:`zoom_top`), a
    figure has two panels: the whole range on the left, and on the right the
    y axis cut where the policies differ; the right panel's title says so.
    """
    from matplotlib.lines import Line2D

    out = Path(out)
    groups = _groups(rows)
    paths = []
    for column, name, ylabel, title in (
        ("data_step", "data_step.png", "data step (all data at the base)", "Data step"),
        ("latency_mean", "latency.png", "data latency (steps)", "Data latency"),
    ):
        top = zoom_top(groups, column)
        fig = Figure(figsize=(13, 4.6) if top is not None else (10, 4.8))
        if top is not None:
            whole, ax = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 2]})
            _policy_lines(whole, groups, column, labels=False)
            _by_robots(whole)
            whole.set_ylim(bottom=0)
            whole.set_ylabel(ylabel)
            whole.axhspan(0, top, color="#f1c40f", alpha=0.12, linewidth=0)
            whole.set_title("whole range (shaded: the right panel)", fontsize=9)
        else:
            ax = fig.add_subplot()
        _policy_lines(ax, groups, column, labels=True)
        if column == "data_step":
            ax.axhline(data_step_floor(rows), color="#555555", linestyle=":", linewidth=1.2,
                       label="floor: farthest location first seen")
        extra = [Line2D([], [], color="#555555", linewidth=1.5, label="mean (band: ± sd over seeds)")]
        if column == "latency_mean":
            extra.append(Line2D([], [], color="#555555", linestyle="--", linewidth=1, label="mean of the maximum latency"))
        _by_robots(ax)
        ax.set_ylabel(ylabel)
        ax.set_ylim(0, top)
        handles = ax.get_legend_handles_labels()[0]
        ax.legend(handles=[*handles, *extra], fontsize=8, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1))
        if top is not None:
            ax.set_title(f"cut at {top:.0f} steps: where the policies differ", fontsize=9)
        fig.suptitle(f"{title} against team size ({_title(rows)})", fontsize=10)
        fig.tight_layout()
        paths.append(save_figure(fig, out / name))
    paths.append(_coverage_figure(rows, groups, out / "coverage.png"))
    return paths


def _coverage_figure(rows: list[dict[str, str]], groups: dict[str, dict[int, list[dict[str, str]]]], path: Path) -> Path:
    sizes = sorted({n for g in groups.values() for n in g})
    picks = sorted({sizes[0], *(n for n in (4, 10) if n in sizes), sizes[-1]})
    fig = Figure(figsize=(4 * len(picks), 3.8))
    for i, n in enumerate(picks):
        ax = fig.add_subplot(1, len(picks), i + 1)
        for p, g in groups.items():
            missions = [parse_coverage(r["coverage"]) for r in g.get(n, [])]
            if not missions:
                continue
            end = max(pts[-1][0] for pts in missions if pts) + 1
            step = max(1, end // 200)
            ts = list(range(0, end + step, step))
            ax.plot(ts, [statistics.fmean(coverage_at(pts, t) for pts in missions) for t in ts],
                    color=_colour(p), linestyle=_style(p), linewidth=1.3, label=label(p))
        ax.set_title(f"{n} robot(s)", fontsize=9)
        ax.set_xlabel("mission step")
        if i == 0:
            ax.set_ylabel("locations on the base's map (mean)")
            ax.legend(fontsize=7, frameon=False)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Coverage over time ({_title(rows)})", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
