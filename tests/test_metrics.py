"""Trial-efficiency metrics: solved within k trials, mean trials to first success, AUCCESS."""

from __future__ import annotations

import math

import pytest

from phyplan.run.results import TrialRecord
from phyplan.run.stats import auccess, efficiency, format_efficiency


def _episode(context: int, successes: list[bool]) -> list[TrialRecord]:
    out, solved = [], False
    for k, s in enumerate(successes):
        solved = solved or s
        out.append(TrialRecord("t", "p", 0, context, k, {}, 0.0, 0.0, s, solved, 0.0, [], "", [], 0.0, 0.0))
    return out


def test_efficiency_counts_first_successes():
    records = _episode(0, [True, False, True]) + _episode(1, [False, True, False]) + _episode(2, [False] * 3)
    e = efficiency(records, horizon=3)
    assert e.contexts == 3 and e.trials == 3
    assert e.solved_within == pytest.approx((1 / 3, 2 / 3, 2 / 3))
    assert e.trials_to_success == pytest.approx((1 + 2 + 4) / 3)  # the unsolved context counts as T + 1
    assert e.auccess_exact and e.auccess == pytest.approx(auccess([1 / 3, 2 / 3, 2 / 3]))


def test_auccess_weighs_early_success_and_bounds_short_runs():
    assert auccess([1.0] * 10) == pytest.approx(1.0) and auccess([0.0] * 10) == 0.0
    assert auccess([1.0, 1.0]) > auccess([0.0, 1.0]) > 0.0
    assert auccess([0.0, 1.0]) == pytest.approx(math.log(3 / 2) / math.log(3))
    short = efficiency(_episode(0, [False, True]) + _episode(1, [False, False]), horizon=10)
    assert not short.auccess_exact and short.auccess == pytest.approx(auccess([0.0] + [0.5] * 9))
    text = format_efficiency(short)
    assert "1:0%" in text and "2:50%" in text and "lower bound" in text
    # every context solved within the run: later trials cannot change the curve, so the value is exact
    solved = efficiency(_episode(0, [False, True]) + _episode(1, [True, False]), horizon=10)
    assert solved.auccess_exact and solved.auccess == pytest.approx(auccess([0.5] + [1.0] * 9))
    assert "lower bound" not in format_efficiency(solved)


def test_the_run_summary_reports_trial_efficiency(tmp_path, capsys):
    from phyplan.cli import main

    args = ["run", "launch", "--planner", "random", "--contexts", "2", "--trials", "2", "--out", str(tmp_path / "r")]
    assert main([*args, "--no-log"]) == 0
    text = capsys.readouterr().out
    assert "solved within k trials  1:" in text and "2:" in text
    assert "mean trials to first success" in text and "AUCCESS over 10 trials" in text
