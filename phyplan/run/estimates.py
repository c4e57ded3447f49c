"""How well a planner's latent-parameter estimates did: how often it planned with one, and how far off it was.

Each trial record holds the estimates the planner planned that trial with (``TrialRecord.estimates``); the truth
is the context's own draw, ``task.context(seed, index).latents``, which planners never see. Only trials after the
first count (before any real trial there is nothing to estimate from). The nominal value's error on the same trials
is printed next to the estimate's: inference helps only where it is the smaller. A planner that plans every trial of
a context with one unchanged value (a prior's mean it never updates) is reported as fixed, not as estimating.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from phyplan.core.task import Task
from phyplan.run.results import TrialRecord
from phyplan.run.stats import mean_ci


@dataclass(frozen=True, slots=True)
class LatentSummary:
    """One latent parameter over the trials after the first of every context."""

    name: str
    trials: int  # trials after the first
    estimated: int  # of them, planned with an estimate of this latent
    error_mean: float  # |estimate - truth| over the estimated trials
    error_ci: float
    nominal_error: float  # |nominal - truth| over the same trials
    fixed: bool = False  # the value planned with never changed within a context: not inferred from the trials


def summarize_estimates(records: Iterable[TrialRecord], task: Task) -> list[LatentSummary]:
    """One row per latent parameter of ``task``; empty for a task without latents."""
    records = list(records)
    later = [r for r in records if r.trial > 0]
    nominal = task.nominal_latents()
    truths: dict[tuple[int, int], dict[str, float]] = {}
    rows = []
    for lat in task.spec.latents:
        errors, nominal_errors = [], []
        for r in later:
            if lat.name not in r.estimates:
                continue
            key = (r.seed, r.context)
            if key not in truths:
                truths[key] = dict(task.context(r.seed, r.context).latents)
            truth = truths[key][lat.name]
            errors.append(abs(r.estimates[lat.name] - truth))
            nominal_errors.append(abs(nominal[lat.name] - truth))
        mean, ci = mean_ci(errors)
        planned: dict[tuple[int, int], set[float]] = {}
        for r in records:
            if lat.name in r.estimates:
                planned.setdefault((r.seed, r.context), set()).add(r.estimates[lat.name])
        rows.append(
            LatentSummary(
                lat.name,
                len(later),
                len(errors),
                mean,
                ci,
                float(sum(nominal_errors) / len(errors)) if errors else math.nan,
                fixed=bool(errors) and all(len(values) == 1 for values in planned.values()),
            )
        )
    return rows


def format_estimates(rows: list[LatentSummary]) -> str:
    """A plain-text table of :func:`summarize_estimates`' rows."""
    lines = [f"{'latent':<18} {'estimated':>14}  {'|error| (mean ± 95% CI)':>24}  {'nominal |error|':>15}"]
    for r in rows:
        share = f"{r.estimated}/{r.trials}" + (f" ({r.estimated / r.trials:.0%})" if r.trials else "")
        if r.fixed:
            error, nominal = f"{'fixed (not inferred)':>24}", f"{'':>15}"
        elif r.estimated:
            ci = "   n/a" if math.isnan(r.error_ci) else f"{r.error_ci:6.3f}"
            error, nominal = f"{r.error_mean:>15.3f} ± {ci}", f"{r.nominal_error:>15.3f}"
        else:
            error, nominal = f"{'no estimate':>24}", f"{'':>15}"
        lines.append(f"{r.name:<18} {share:>14}  {error}  {nominal}")
    return "\n".join(lines)
