"""Summary statistics over contexts: regret and success per trial number with 95% confidence intervals, and the
trial-efficiency metrics (solved within k trials, mean trials to first success, AUCCESS)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from phyplan.run.results import TrialRecord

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


def regret_curve(rewards: Sequence[float]) -> list[float]:
    """Best-so-far regret after each trial: 1 - max_{i<=k} r_i."""
    out, best = [], -math.inf
    for r in rewards:
        best = max(best, r)
        out.append(1.0 - best)
    return out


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


def auccess(solved_within: Sequence[float]) -> float:
    """AUCCESS (PHYRE's area under the success curve): Σ_k w_k s_k / Σ_k w_k over attempts k = 1..K, where s_k is
    the fraction of contexts solved within k attempts and w_k = log(k+1) − log(k) weighs early successes most."""
    weights = [math.log(k + 1) - math.log(k) for k in range(1, len(solved_within) + 1)]
    return sum(w * s for w, s in zip(weights, solved_within, strict=True)) / sum(weights)


@dataclass(frozen=True, slots=True)
class Efficiency:
    """How many real trials the contexts took: solved within k trials (k = 1..T), mean trials to the first
    success (a context never solved counts as T + 1) with its 95% CI, and AUCCESS over ``horizon`` trials.

    Where the runs are shorter than the horizon, AUCCESS carries the solved fraction after T forward (a context
    solved by T stays solved; one not solved may still be later), so it is a lower bound (``auccess_exact``
    False) unless every context was solved by T: then no later trial can change it.
    """

    contexts: int
    trials: int
    solved_within: tuple[float, ...]
    trials_to_success: float
    trials_to_success_ci: float
    auccess: float
    horizon: int
    auccess_exact: bool


def efficiency(records: Iterable[TrialRecord], horizon: int = 10) -> Efficiency:
    """Trial efficiency over the episodes (seed, context) in ``records``; T is the fewest trials any episode ran."""
    episodes: dict[tuple[int, int], dict[int, bool]] = {}
    for r in records:
        episodes.setdefault((r.seed, r.context), {})[r.trial] = r.success
    if not episodes:
        return Efficiency(0, 0, (), math.nan, math.nan, math.nan, horizon, False)
    trials = min(len(e) for e in episodes.values())
    first = []
    for e in episodes.values():
        hits = [k for k in range(trials) if e.get(k, False)]
        first.append(hits[0] + 1 if hits else trials + 1)
    first_a = np.asarray(first)
    solved = tuple(float(np.mean(first_a <= k)) for k in range(1, trials + 1))
    curve = [solved[min(k, trials) - 1] for k in range(1, horizon + 1)]
    mean, ci = mean_ci(first)
    exact = trials >= horizon or solved[-1] == 1.0
    return Efficiency(len(episodes), trials, solved, mean, ci, auccess(curve), horizon, exact)


def format_efficiency(e: Efficiency) -> str:
    """One block: solved within k trials, mean trials to first success ± 95% CI, AUCCESS."""
    if e.contexts == 0:
        return "no trials"
    within = "  ".join(f"{k}:{s:.0%}" for k, s in enumerate(e.solved_within, start=1))
    ci = "n/a" if math.isnan(e.trials_to_success_ci) else f"{e.trials_to_success_ci:.2f}"
    bound = "" if e.auccess_exact else f" (lower bound: {e.trials} trials run)"
    return (
        f"solved within k trials  {within}\n"
        f"mean trials to first success {e.trials_to_success:.2f} ± {ci} (unsolved count as {e.trials + 1})\n"
        f"AUCCESS over {e.horizon} trials {e.auccess:.3f}{bound}"
    )
