"""Means with t confidence intervals and the per-trial summary table."""

from __future__ import annotations

import math

import pytest

from phyplan.run.results import TrialRecord
from phyplan.run.stats import format_table, mean_ci, summarize, t975


def test_mean_ci():
    mean, half = mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert math.isnan(mean_ci([1.0])[1])
    assert t975(1000) == pytest.approx(1.96, abs=0.01)


def _rec(context, trial, regret, solved):
    return TrialRecord("t", "p", 0, context, trial, {}, 0.0, regret, solved, solved, 0.0, [], "", [], 0.0, 0.0)


def test_summarize_and_table():
    rows = summarize([_rec(0, 0, 0.5, False), _rec(1, 0, 0.3, True), _rec(0, 1, 0.1, True), _rec(1, 1, 0.3, True)])
    assert [(r.trial, r.contexts) for r in rows] == [(0, 2), (1, 2)]
    assert rows[0].regret_mean == pytest.approx(0.4) and rows[0].success_rate == 0.5
    assert rows[1].success_rate == 1.0
    table = format_table(rows, "title")
    assert table.splitlines()[0] == "title" and "50%" in table and "100%" in table
