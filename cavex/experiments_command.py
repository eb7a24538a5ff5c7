"""The bodies of ``cavex compare``, ``cavex sweep`` and ``cavex sim --policy BASELINE``.

They sit behind small typer stubs in :mod:`cavex.cli`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Self

from rich.console import Console

__all__ = ["compare", "parse_policies", "sim_baseline", "sweep"]


def parse_policies(text: str) -> list[str]:
    """``"paper,sneakernet"`` -> known policy names, in order (:class:`InvalidInput` for an unknown one)."""
    from sim.baselines import check_policies

    names = [p.strip() for p in text.split(",") if p.strip()]
    return check_policies(list(dict.fromkeys(names)))


class _Bar:
    """A rich progress bar over a run's jobs; reports every failed job with its parameters."""

    def __init__(self, title: str, total: int, console: Console) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.console = console
        self.progress = Progress(
            TextColumn(f"[bold]{title}"), BarColumn(), MofNCompleteColumn(), TextColumn("missions; last: {task.fields[last]}"),
            TimeElapsedColumn(), TimeRemainingColumn(), console=console,
        )
        self.task = self.progress.add_task(title, total=total, last="-")

    def __enter__(self) -> Self:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)  # type: ignore[arg-type]

    def done(self, o: Any) -> None:
        j = o.job
        if o.ok:
            r = o.row
            state = "complete" if r.get("complete") in (True, "True") else "NOT complete"
            steps = r.get("data_step", r.get("steps"))
            last = f"{j.policy} {j.robots} robot(s) seed {j.seed} budget {j.exploration_steps}: {state}, {steps} steps"
        else:
            last = f"FAILED {j.describe()}"
            self.progress.console.print(f"[bold red]job failed:[/] {j.describe()}: {o.error}", highlight=False, soft_wrap=True)
        self.progress.update(self.task, advance=1, last=last)


def _report(run: Any, out: Path, console: Console, err: Console, what: str) -> int:
    incomplete = [r for r in run.rows if r["complete"] != "True"]
    console.print(
        f"{len(run.rows)} mission(s) in {out}/results.csv ({run.ran} run now, {run.skipped} already there), "
        f"{len(run.rows) - len(incomplete)} complete; {what}",
        highlight=False, soft_wrap=True,
    )
    for o in run.failures:
        err.print(f"failed: {o.job.describe()}: {o.error}", highlight=False, soft_wrap=True)
    return 1 if run.failures else 0


def compare(
    world: str, robots: str, seeds: str, policies: str, out: Path, *, executor: str, workers: int,
    scheduler: str | None, exploration_steps: int, time_limit: float, solver: str,
    console: Console, err: Console,
) -> int:
    """``cavex compare``: returns the exit status (1 when a job failed)."""
    from sim.compare import COLUMNS, compare_jobs, run_compare
    from sim.executors import EXECUTORS, ResultsFile
    from sim.sweep import parse_counts

    counts, seed_list, names = parse_counts(robots, "--robots"), parse_counts(seeds, "--seeds"), parse_policies(policies)
    _check_executor(executor, scheduler, EXECUTORS)
    jobs = compare_jobs(
        world, counts, seed_list, names, exploration_steps=exploration_steps, time_limit=time_limit, solver=solver
    )
    todo = len(ResultsFile(out / "results.csv", COLUMNS).todo(jobs))
    with _Bar("compare", todo, err) as bar:
        run = run_compare(world, counts, seed_list, names, out, executor=executor, workers=workers, scheduler=scheduler,
                          exploration_steps=exploration_steps, time_limit=time_limit, solver=solver, done=bar.done)
    return _report(run, out, console, err, "figures coverage.png, data_step.png, latency.png; summary.md")


def sweep(
    world: str, robots: str, seeds: str, out: Path, *, budgets: str, executor: str, workers: int,
    scheduler: str | None, time_limit: float, solver: str, console: Console, err: Console, policy: str = "cavex",
) -> int:
    """``cavex sweep``: returns the exit status (1 when a job failed)."""
    from sim.executors import EXECUTORS, ResultsFile
    from sim.sweep import CSV_COLUMNS, parse_counts, plateau, run_sweep, sweep_jobs

    counts, seed_list = parse_counts(robots, "--robots"), parse_counts(seeds, "--seeds")
    budget_list = parse_counts(budgets, "--exploration-steps")
    _check_executor(executor, scheduler, EXECUTORS)
    jobs = sweep_jobs(world, counts, seed_list, budget_list, policy=policy)
    todo = len(ResultsFile(out / "results.csv", CSV_COLUMNS).todo(jobs))
    with _Bar("sweep", todo, err) as bar:
        run = run_sweep(world, counts, seed_list, out, solver=solver, time_limit=time_limit, exploration_steps=budget_list,
                        executor=executor, workers=workers, scheduler=scheduler, done=bar.done, policy=policy)
    plateaus = []
    for b in budget_list:
        p = plateau([r for r in run.rows if int(r["exploration_steps"]) == b])
        plateaus.append(f"budget {b}: plateau at {p} robot(s)")
    figures = "fig7.png, fig8.png" + (", budget.png" if len(budget_list) > 1 else "")
    return _report(run, out, console, err, f"{'; '.join(plateaus)}; figures {figures}")


def _check_executor(executor: str, scheduler: str | None, known: tuple[str, ...]) -> None:
    from cavex.errors import FieldError, InvalidInput

    if executor not in known:
        raise InvalidInput("--executor", [FieldError("", f"unknown executor {executor!r}; choose from {', '.join(known)}")])
    if executor == "dask" and not scheduler:
        raise InvalidInput("--scheduler", [FieldError("", "the dask executor needs --scheduler tcp://HOST:8786")])


def sim_baseline(policy: str, world: Any, robots: int, seed: int, json_out: Path | None, console: Console) -> int:
    """``cavex sim --policy NAME`` for a plan-less baseline: run, print the metrics, exit 1 when not complete."""
    import json

    from sim.baselines import run_policy

    m = run_policy(policy, world, robots, seed)
    row = m.row()
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps({**row, "coverage": m.coverage, "transitions": m.transitions}, indent=2) + "\n")
    console.print(
        f"{m.world}: {policy}, {robots} robot(s), {'complete' if m.complete else 'NOT complete'} "
        f"({m.locations_known_at_base}/{m.locations_total} locations at the base), data step {m.data_step}, "
        f"home step {m.home_step if m.home_step is not None else '-'}, latency mean {m.latency_mean:.1f} / max {m.latency_max}, "
        f"transitions per robot {min(m.transitions)}..{max(m.transitions)} (mean {m.transitions_mean:.1f}), "
        f"{m.messages} message(s), wall {m.wall_seconds:.2f} s. {m.note}",
        highlight=False, soft_wrap=True,
    )
    return 0 if m.complete else 1
