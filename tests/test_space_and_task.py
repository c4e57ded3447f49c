"""Action bounds, contexts drawn from the seed alone, and scoring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from phyplan.core import ActionError, LandingEvent, Outcome, Track
from phyplan.run.stats import regret_curve


def test_out_of_bounds_action_names_the_parameter(tasks):
    task = tasks["bridge"]
    with pytest.raises(ActionError, match=r"theta = 3 rad is outside its bounds \[0.261799, 1.5708\] rad"):
        task.check_actions([0.5, 3.0, 0.5])
    with pytest.raises(ActionError, match=r"beta is nan"):
        task.check_actions([0.5, 1.0, float("nan")])
    with pytest.raises(ActionError, match=r"expected shape \(B, 3\)"):
        task.check_actions([0.5, 1.0])


def test_contexts_depend_on_seed_and_index_only(tasks):
    task = tasks["slide"]
    assert task.contexts(7, 3) == task.contexts(7, 5)[:3]
    assert task.context(7, 0) != task.context(8, 0)
    ctx = task.context(7, 0)
    assert ctx.public().latents == {} and 0.15 <= ctx.latents["table_friction"] <= 0.45


def test_goal_distributions(tasks):
    for name, (dmin, dmax) in {"launch": (0.3, 0.6), "slide": (0.45, 1.6), "bridge": (0.5, 1.5)}.items():
        ctxs = tasks[name].contexts(0, 200)
        d = np.array([c.init_distance for c in ctxs])
        assert d.min() >= dmin and d.max() <= dmax
        g = np.array([c.goal[:2] for c in ctxs])
        assert np.all(g <= 1e-12), f"{name}: goals lie in the third quadrant"
    goals = np.array([c.goal[:2] for c in tasks["bounce"].contexts(0, 200)])
    assert np.all(np.abs(goals[:, 0]) >= 0.3) and np.all((goals[:, 1] <= -0.3) & (goals[:, 1] >= -0.75))
    # Bounce measures the initial distance from the release point above the wedge
    ctx = tasks["bounce"].context(0, 0)
    assert ctx.init_distance == pytest.approx(math.hypot(*ctx.goal[:2]))


def _outcome(x: float, y: float) -> Outcome:
    z = np.zeros((1, 3))
    return Outcome(Track(np.zeros(1), z, z), (x, y, 0.1), LandingEvent.CONTACT, 0.0, "floor")


def test_score(tasks):
    task = tasks["launch"]
    ctx = task.context(0, 0)
    gx, gy, _ = ctx.goal
    hit = task.score(ctx, _outcome(gx + 0.04, gy - 0.04))
    assert hit.success and hit.reward == pytest.approx(1 - math.hypot(0.04, 0.04) / ctx.init_distance)
    miss = task.score(ctx, _outcome(gx + 0.06, gy))
    assert not miss.success
    start = task.score(ctx, _outcome(0.0, 0.0))
    assert start.reward == pytest.approx(0.0)


def test_regret_curve_is_best_so_far():
    assert regret_curve([0.2, 0.5, 0.1, 0.9]) == pytest.approx([0.8, 0.5, 0.5, 0.1])
