"""Planning under latent uncertainty: the belief's prior, its posterior after a real trial, and the planner's use."""

from __future__ import annotations

import numpy as np
import pytest

from phyplan.belief import LatentBelief
from phyplan.core import PluginLoadError, make_planner, make_simulator
from phyplan.core.types import Observation
from phyplan.run.runner import planner_rng
from phyplan.taskfile.task import load_task


def test_the_prior_is_uniform_and_its_particles_spread_over_it():
    task = load_task("bridge")
    belief = LatentBelief(task.spec.latents, points=20)
    assert belief.mean() == pytest.approx({"table_friction": 0.3, "bridge_friction": 0.3})
    assert belief.std()["table_friction"] == pytest.approx(0.3 / np.sqrt(12), rel=0.01)
    settings, weights = belief.particles(4)
    assert len(settings) == 4 and weights.sum() == pytest.approx(1.0)
    for name in ("table_friction", "bridge_friction"):  # each latent at its prior quartile midpoints
        assert sorted(s[name] for s in settings) == pytest.approx([0.1875, 0.2625, 0.3375, 0.4125], abs=0.004)


def test_an_estimate_concentrates_the_posterior_and_its_particles():
    task = load_task("slide")
    belief = LatentBelief(task.spec.latents)
    belief.observe_estimate("table_friction", 0.2, sigma=0.003)
    assert belief.mean()["table_friction"] == pytest.approx(0.2, abs=0.004)
    assert belief.std()["table_friction"] < 0.01
    settings, weights = belief.particles(6)
    values = [s["table_friction"] for s in settings]
    assert max(values) - min(values) < 0.02 and weights.sum() == pytest.approx(1.0)
    belief.observe_estimate("table_friction", 0.2, sigma=1e-6)  # a certain estimate: one grid cell, few settings
    assert len(belief.particles(6)[0]) <= 3
    belief.reset()
    assert belief.mean()["table_friction"] == pytest.approx(0.3)


@pytest.mark.slow
def test_a_real_trial_moves_the_planners_belief_to_the_true_friction():
    task = load_task("slide")
    fine = make_simulator("pybullet")
    planner = make_planner("phyplan", task, samples=6, iterations=3)
    learned = 0
    for index in range(3):
        context = task.context(3, index)
        truth = context.latents["table_friction"]
        planner.start(context.public())
        action = planner.propose(planner_rng(3, index, 0))
        assert planner.report is not None and planner.report.scalars["latent_settings"] > 1  # planned over the prior
        outcome = fine.rollout(task, context, action)[0]
        planner.observe(Observation(action, outcome, task.score(context, outcome)))
        if outcome.event.value != "rest":
            continue
        assert planner.latents["table_friction"] == pytest.approx(truth, abs=0.03)
        assert planner.belief.std()["table_friction"] < 0.04  # from 0.087 under the prior
        learned += 1
    assert learned >= 2, "the puck stopped on the table in most of these trials"
    point = make_planner("phyplan", task, belief="point", samples=6, iterations=3)
    point.start(task.context(3, 0).public())
    assert point.latents == {} and not point.belief  # the ablation: nominal values until an estimate
    point.propose(planner_rng(3, 0, 0))
    assert point.report is not None and point.report.scalars["latent_settings"] == 1
    with pytest.raises(PluginLoadError, match="'belief': Input should be 'posterior' or 'point'"):
        make_planner("phyplan", task, belief="median")


def test_a_landing_gp_keeps_the_landing_errors_scale():
    """One observed landing error of 3 cm: with the landing scale as its prior, the GP's std far from the trial is
    centimetres (what the chance of success is computed with), not the reward prior's tenths of a metre."""
    from phyplan.gp import DiscrepancyGP

    stds = {}
    for scale in (0.025, None):
        gp = DiscrepancyGP(2, scale=scale)
        gp.set_data(np.array([[0.5, 0.5]]), np.array([0.03]))
        mean, std = gp.predict(np.array([[0.5, 0.5], [0.0, 1.0]]))
        assert 0.0297 < mean[0] < 0.0303  # at the trial, the error is learned (the fine simulator is deterministic)
        stds[scale] = std[1]
    assert 0.01 < stds[0.025] < 0.05 and stds[None] > 0.2


def test_a_landing_gp_takes_an_observed_error_for_the_model_s_not_for_noise():
    """Its noise prior is in the discrepancy's units: with a reward's (a noise of 3 cm on a landing) the GP learned
    72% of a 3 cm error at the trial itself, and the second of two close trials 3.1 cm of 3.5."""
    from phyplan.gp import DiscrepancyGP

    gp = DiscrepancyGP(2, scale=0.025)
    x = np.array([[0.5, 0.5], [0.55, 0.5]])
    gp.set_data(x, np.array([0.03, 0.035]))
    mean, _ = gp.predict(x)
    assert mean == pytest.approx([0.03, 0.035], abs=3e-4)
    assert gp.noise < 1e-5  # m²: under (3 mm)²
