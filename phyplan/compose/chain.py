"""What a task's skill chain predicts: the coarse prediction each trial record keeps, and the one-line summary of the
skills' out-of-range queries over a run. ``phyplan check``'s analysis of a chain is :mod:`phyplan.core.chaincheck`.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from phyplan.core.errors import PhyPlanError
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome


@functools.cache
def coarse_simulator() -> Any:
    """The skill-chain simulator (built once per process: its skills' weights load once)."""
    from phyplan.core.factory import make_simulator

    return make_simulator("skills")


def model_context(task: Task, context: Context, latents: Mapping[str, float] | None = None) -> Context:
    """The context a model may use: the public one, with ``latents`` (estimates) or else the file's nominal values."""
    return context.public().with_latents({**task.nominal_latents(), **(latents or {})})


def predict(task: Task, context: Context, action: np.ndarray) -> dict[str, Any] | None:
    """The skill chain's prediction of ``action`` in ``context`` (give it :func:`model_context`): landing point,
    event, reward, the skills' queries outside their training ranges, and whether the chain left the piece in flight.
    None for a task without a skill chain; ``{"error": ...}`` where the chain cannot model it."""
    if not task.spec.skills:
        return None
    try:
        _, batch = coarse_simulator().chain(task, context, task.check_actions(action))
    except PhyPlanError as exc:
        return {"error": str(exc)}
    landing = batch.position[0]
    outcome = Outcome(None, tuple(float(v) for v in landing), batch.event[0], float(batch.time[0]))  # type: ignore[arg-type]
    return {
        "landing": [float(v) for v in landing],
        "event": str(batch.event[0]),
        "reward": float(task.score(context, outcome).reward),
        "out_of_range": batch.out_of_range(0),
        "handed_on": bool(batch.handed_on[0]),
    }


def out_of_range_summary(predictions: Iterable[dict[str, Any] | None]) -> str:
    """One line: how many trials' predictions queried a skill outside its training range, and the farthest value of
    each (skill, input) against its range; empty if none did."""
    total, flagged = 0, 0
    worst: dict[tuple[str, str], dict[str, Any]] = {}
    for p in predictions:
        if not p or "out_of_range" not in p:
            continue
        total += 1
        flagged += bool(p["out_of_range"])
        for q in p["out_of_range"]:
            key = (q["skill"], q["input"])
            lo, hi = q["range"]
            beyond = max(lo - q["value"], q["value"] - hi)
            if key not in worst or beyond > worst[key]["beyond"]:
                worst[key] = {**q, "beyond": beyond}
    if not flagged:
        return ""
    parts = [
        f"{s}.{i} {q['value']:.3g} (trained {q['range'][0]:.3g}..{q['range'][1]:.3g})" for (s, i), q in worst.items()
    ]
    return f"skill queries outside their training range in {flagged} of {total} trials (extrapolated): " + "; ".join(
        parts
    )
