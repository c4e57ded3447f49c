"""Latent inference reported honestly: how often a planner planned with an estimate, and its error against the truth."""

from __future__ import annotations

import math

import pytest

from phyplan.run.estimates import format_estimates, summarize_estimates
from phyplan.run.results import TrialRecord


def _record(context: int, trial: int, estimates: dict[str, float]) -> TrialRecord:
    return TrialRecord(
        "slide", "p", 0, context, trial, {}, 0.5, 0.5, False, False, 0.1, [0, 0, 0], "rest", [0, 0, 0], 0.0, 0.0,
        estimates=estimates,
    )  # fmt: skip


def test_counts_and_errors_against_each_context_s_own_truth(tasks):
    task = tasks["slide"]
    truth = [task.context(0, c).latents["table_friction"] for c in range(2)]
    records = [
        _record(0, 0, {}),  # the first trial never counts
        _record(0, 1, {"table_friction": truth[0] + 0.1}),
        _record(0, 2, {"table_friction": truth[0] - 0.1}),
        _record(1, 0, {"table_friction": 9.0}),
        _record(1, 1, {}),
        _record(1, 2, {"table_friction": truth[1]}),
    ]
    (row,) = summarize_estimates(records, task)
    assert (row.name, row.trials, row.estimated) == ("table_friction", 4, 3)
    assert row.error_mean == pytest.approx(0.2 / 3)
    nominal = task.nominal_latents()["table_friction"]
    assert row.nominal_error == pytest.approx((2 * abs(nominal - truth[0]) + abs(nominal - truth[1])) / 3)
    assert "3/4 (75%)" in format_estimates([row])


def test_a_planner_without_estimates_is_reported_as_such(tasks):
    rows = summarize_estimates([_record(0, 1, {}), _record(0, 2, {})], tasks["bridge"])
    assert [r.name for r in rows] == ["table_friction", "bridge_friction"]
    assert all(r.estimated == 0 and math.isnan(r.error_mean) for r in rows)
    assert format_estimates(rows).count("no estimate") == 2
    assert summarize_estimates([_record(0, 1, {})], tasks["launch"]) == []


def test_a_value_that_never_changes_is_reported_as_fixed_not_as_an_estimate(tasks):
    task = tasks["slide"]
    prior = [_record(c, t, {"table_friction": 0.3}) for c in range(2) for t in range(3)]
    (row,) = summarize_estimates(prior, task)
    assert row.fixed and row.estimated == 4
    assert "fixed (not inferred)" in format_estimates([row])
    moved = [*prior[:2], _record(0, 2, {"table_friction": 0.31}), *prior[3:]]
    (row,) = summarize_estimates(moved, task)
    assert not row.fixed and "fixed" not in format_estimates([row])


@pytest.mark.slow
def test_run_prints_the_estimates_phyplan_planned_with(tmp_path, capsys):
    from phyplan.cli import main

    out = tmp_path / "run"
    argv = ["run", "slide", "--planner", "phyplan", "--contexts", "2", "--trials", "2", "--out", str(out), "--no-log"]
    assert main([*argv, "--option", "iterations=2", "--option", "samples=4"]) == 0
    printed = capsys.readouterr().out
    assert "latent estimates the planner planned with" in printed
    line = next(line for line in printed.splitlines() if line.startswith("table_friction"))
    assert "2/2 (100%)" in line  # slide's friction is read off every observed slide
