"""Summary statistics over contexts: regret and success per trial number, with 95% confidence intervals."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from phyplan.core.types import TrialRecord

# Student t quantiles t_{0.975, df} for df = 1..30; beyond that the normal quantile is close enough.
_T975 = (
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
)


def t975(df: int) -> float:
    """The 97.5% quantile of Student's t with ``df`` degrees of freedom."""
    if df < 1:
        return math.nan
    return _T975[df - 1] if df <= len(_T975) else 1.96 + 2.4 / df


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% confidence interval (t interval; nan for fewer than 2 values)."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) == 0:
        return math.nan, math.nan
    if len(x) == 1:
        return float(x[0]), math.nan
    return float(x.mean()), float(t975(len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


@dataclass(frozen=True, slots=True)
class TrialSummary:
    """Over contexts, after ``trial`` + 1 real trials: best-so-far regret and the fraction solved."""

    trial: int
    contexts: int
    regret_mean: float
    regret_ci: float
    success_rate: float


def summarize(records: Iterable[TrialRecord]) -> list[TrialSummary]:
    """One row per trial number, over the contexts that reached it."""
    by_trial: dict[int, list[TrialRecord]] = {}
    for r in records:
        by_trial.setdefault(r.trial, []).append(r)
    rows = []
    for k in sorted(by_trial):
        recs = by_trial[k]
        mean, ci = mean_ci([r.regret for r in recs])
        rows.append(TrialSummary(k, len(recs), mean, ci, float(np.mean([r.solved for r in recs]))))
    return rows


def format_table(rows: Sequence[TrialSummary], title: str = "") -> str:
    """A plain-text table: trials, contexts, regret mean ± 95% CI, success rate."""
    lines = [title] if title else []
    lines.append(f"{'trials':>6}  {'contexts':>8}  {'regret (mean ± 95% CI)':>24}  {'solved':>7}")
    for r in rows:
        ci = "   n/a" if math.isnan(r.regret_ci) else f"{r.regret_ci:6.3f}"
        lines.append(f"{r.trial + 1:>6}  {r.contexts:>8}  {r.regret_mean:>15.3f} ± {ci}  {r.success_rate:>7.0%}")
    return "\n".join(lines)
