"""One tuning protocol for every policy, and `cavex compare --best-tuned`: the best grid value is the one picked."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cavex.cli import app
from cavex.errors import InvalidInput
from sim.experiments.baselines import BASELINES, DEFAULTS
from sim.experiments.baselines.planned import PLANNED
from sim.experiments.candidates import (
    TUNING_WORLDS,
    Trial,
    best_of,
    candidates,
    grid,
    objective,
    params_text,
    pick,
    tunable,
)
from sim.experiments.compare import BEST_SUFFIX, best_tuned_rows, row_params, shown_rows, summary_table
from sim.experiments.tuning import tune


def _row(step: int, latency: float, complete: bool = True, total: int = 10) -> dict[str, str]:
    return {"data_step": str(step), "latency_mean": str(latency), "complete": str(complete), "locations_total": str(total)}


def test_the_objective_counts_an_incomplete_mission_as_its_step_limit_and_breaks_ties_by_latency() -> None:
    assert objective([_row(10, 2.0), _row(20, 4.0)]) == (15.0, 3.0)
    assert objective([_row(10, 2.0, complete=False, total=12)]) == (480.0, 2.0)
    trials = [Trial({"a": 1}, 30.0, 5.0, 2), Trial({"a": 2}, 20.0, 9.0, 2), Trial({"a": 3}, 20.0, 4.0, 2),
              Trial({"a": 4}, 20.0, 4.0, 2)]
    assert pick(trials).params == {"a": 3}


def test_every_policy_but_the_oracle_names_its_grid_and_the_tuning_worlds_are_not_the_comparisons() -> None:
    assert set(tunable()) == {*PLANNED, *BASELINES}
    for p in tunable():
        g = grid(p)
        assert g and all(len(v) >= 2 for v in g.values())
        assert len(list(candidates(p))) == len(set(map(params_text, candidates(p))))
    for p in BASELINES:
        assert DEFAULTS[p] in list(candidates(p)), f"{p}'s tuned value is on its grid"
    with pytest.raises(InvalidInput, match="'oracle' has no tuning grid"):
        grid("oracle")
    assert all(w != "cave100" for w, _ in TUNING_WORLDS)


def test_tuning_runs_every_candidate_and_chooses_the_lowest_objective(tmp_path: Path) -> None:
    chosen = tune(["sneakernet", "paper"], tmp_path, worlds=[("cave12", 1)], robots=(1, 2))
    with (tmp_path / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    for p in ("sneakernet", "paper"):
        best, table = chosen[p]
        assert [t.params for t in table] == list(candidates(p))
        assert all(t.missions == 2 for t in table)
        for t in table:  # each trial's objective is that of its own rows
            mine = [r for r in rows if r["policy"] == p and all(row_params(r)[k] == v for k, v in t.params.items())]
            assert objective(mine) == (t.data_step, t.latency)
        assert (best.data_step, best.latency) == min((t.data_step, t.latency) for t in table)
    assert "**chosen**" in (tmp_path / "tuning.md").read_text()


def test_compare_best_tuned_reports_each_baseline_at_its_best_grid_value_for_each_world_and_team(tmp_path: Path) -> None:
    args = ["compare", "--world", "cave12", "--robots", "2,4", "--seeds", "1-2", "--policies", "sneakernet,oracle",
            "--out", str(tmp_path), "--best-tuned"]
    run = CliRunner().invoke(app, args)
    assert run.exit_code == 0, run.output
    with (tmp_path / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    trials = len(list(candidates("sneakernet")))
    assert len([r for r in rows if r["policy"] == "sneakernet"]) == trials * 4  # the tuned value's row is one of them
    best = best_tuned_rows(rows, ["sneakernet", "oracle"])
    assert {r["policy"] for r in best} == {"sneakernet" + BEST_SUFFIX} and len(best) == 4
    for n in ("2", "4"):  # one grid value for both seeds, the best of the grid by the objective over them
        mine = [b for b in best if b["robots"] == n]
        assert sorted(b["seed"] for b in mine) == ["1", "2"] and len({b["params"] for b in mine}) == 1
        given = params_text(DEFAULTS["sneakernet"])
        trials: dict[str, list[dict[str, str]]] = {}
        for r in rows:
            if r["policy"] == "sneakernet" and r["robots"] == n:
                trials.setdefault(r["params"] or given, []).append(r)
        assert mine[0]["params"] in trials
        assert objective(mine) == objective(trials[mine[0]["params"]])
        assert objective(mine)[0] <= min(objective(t)[0] for t in trials.values()) * 1.01
    summary = (tmp_path / "summary.md").read_text()
    assert "sneakernet (best here) data_step / latency" in summary and "sneakernet data_step / latency" in summary
    assert "oracle (bound: knows the cave)" in summary
    # redrawn from the CSV alone (bench/figures.py): the trials are not averaged into the baseline's own line
    shown = shown_rows(rows)
    assert sorted(r["policy"] for r in shown) == sorted(["oracle"] * 4 + ["sneakernet"] * 4 + ["sneakernet" + BEST_SUFFIX] * 4)
    assert all(r["params"] == "" for r in shown if r["policy"] == "sneakernet")
    assert summary_table(shown) == summary


def test_compare_without_best_tuned_runs_no_trials(tmp_path: Path) -> None:
    run = CliRunner().invoke(app, ["compare", "--world", "cave12", "--robots", "2", "--seeds", "1",
                                   "--policies", "sneakernet", "--out", str(tmp_path)])
    assert run.exit_code == 0, run.output
    with (tmp_path / "results.csv").open(newline="") as f:
        assert [r["params"] for r in csv.DictReader(f)] == [""]
    assert "best here" not in (tmp_path / "summary.md").read_text()


def test_a_planned_policy_runs_at_a_tuned_budget_given_as_its_parameters(tmp_path: Path) -> None:
    from sim.experiments.compare import run_compare

    run = run_compare("cave12", [2], [1], ["paper", "sneakernet"], tmp_path, params={"paper": {"exploration_steps": 6}})
    assert not run.failures
    paper = [r for r in run.rows if r["policy"] == "paper"]
    assert [(r["exploration_steps"], r["params"]) for r in paper] == [("6", "")]
    assert row_params(paper[0]) == {"exploration_steps": 6}
    assert "| 2 |" in (tmp_path / "summary.md").read_text()


def test_data_steps_within_a_hundredth_of_the_lowest_tie_and_the_lower_latency_decides() -> None:
    trials = [Trial({"a": 1}, 87.2, 49.8, 40), Trial({"a": 2}, 87.25, 43.2, 40), Trial({"a": 3}, 89.0, 30.0, 40)]
    assert pick(trials).params == {"a": 2}, "87.25 is within 1 % of 87.2; 89.0 is not, however low its latency"
    assert pick(trials[:1] + trials[2:]).params == {"a": 1}
    assert best_of(["x", "y"], lambda s: (10.0, 1.0)) == "x", "a full tie goes to the first in grid order"
