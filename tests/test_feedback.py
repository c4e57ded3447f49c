"""Equal feedback: the baselines adapting on the landing point (PhyPlan's signal), the presets of both regimes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phyplan.core import get_registry, make_planner
from phyplan.core.types import Observation
from phyplan.plugins.planners.feedback import LandingGP


def _fabricated(task, sim, context, unit, landing):
    """The observation of a real trial of ``unit``, with its landing point moved to ``landing``."""
    action = task.action_space.denormalise(unit)
    outcome = dataclasses.replace(sim.rollout(task, context, action)[0], landing=tuple(landing))
    return Observation(action, outcome, task.score(context, outcome))


@pytest.fixture(scope="module")
def either_side(tasks, sim):
    """Two trials of equal reward that landed on opposite sides of the goal: only their landings say where to aim."""
    task = tasks["launch"]
    context = task.context(0, 0)
    goal, d = np.array(context.goal), 0.3 * context.init_distance
    a1, a2 = np.full(task.action_space.dim, 0.4), np.full(task.action_space.dim, 0.6)
    history = [
        _fabricated(task, sim, context, a1, goal + np.array([d, 0, 0])),
        _fabricated(task, sim, context, a2, goal - np.array([d, 0, 0])),
    ]
    return task, context, np.array([a1, a2]), history


@pytest.mark.slow
def test_the_landing_model_aims_between_trials_that_landed_either_side(either_side):
    task, context, unit, history = either_side
    assert history[0].score.reward == pytest.approx(history[1].score.reward)
    model = LandingGP(task.action_space.dim)
    model.set_data(unit, history)
    reward, _ = model.reward(np.array([unit[0], unit.mean(axis=0), unit[1]]), context)
    assert reward[1] > 0.95 and reward[0] == pytest.approx(0.7, abs=0.02) and reward[2] == pytest.approx(0.7, abs=0.02)
    # far from the trials the fused value is the planner's prior, near one of them the landing model's
    far, near = np.full((1, task.action_space.dim), 0.95), unit[:1]
    fused_far, _ = model.fuse(far, context, np.array([0.2]), 0.05)
    fused_near, _ = model.fuse(near, context, np.array([0.2]), 0.05)
    assert abs(fused_far[0] - 0.2) < 0.1 and fused_near[0] == pytest.approx(0.7, abs=0.03)


@pytest.mark.parametrize("baseline", ["dqn", "ppo"])
@pytest.mark.slow
def test_landing_feedback_changes_what_the_baseline_does(baseline, either_side):
    task, context, _, history = either_side
    proposals = {}
    for planner_id in (baseline, f"{baseline}-landing"):
        planner = make_planner(planner_id, task)
        planner.start(context)
        for observation in history:
            planner.observe(observation)
        proposals[planner_id] = planner.propose(np.random.default_rng(1))
        assert len(planner.landing) == (2 if planner_id.endswith("landing") else 0)
        planner.close()
    assert not np.allclose(proposals[baseline], proposals[f"{baseline}-landing"])


def test_bad_feedback_is_one_clear_error(tasks):
    from phyplan.core.errors import PluginLoadError

    expected = r"planner 'dqn': option 'feedback': Input should be 'reward' or 'landing', found 'x'"
    with pytest.raises(PluginLoadError, match=expected):
        make_planner("dqn", tasks["launch"], feedback="x")


def test_both_feedback_regimes_are_presets():
    reg = get_registry()
    options = {i: dict(reg.get("planner", i).options) for i in reg.ids("planner")}
    assert options["dqn-landing"] == {"feedback": "landing"} and options["ppo-landing"] == {"feedback": "landing"}
    assert options["phyplan-reward"] == {"correct": "reward", "infer_latents": False}  # the reward, nothing else
    assert options["hifi-mcts"] == {} and options["hifi-mcts-nominal"] == {"infer_latents": False}


@pytest.mark.slow
def test_hifi_mcts_plans_with_phyplan_s_latent_estimates(tasks, sim):
    task = tasks["slide"]
    context = task.context(0, 0)
    # hifi-mcts plans on PhyPlan's point estimates (a belief over the fine model would be too slow)
    planners = {
        "hifi-mcts": make_planner("hifi-mcts", task, iterations=1, samples=3),
        "phyplan": make_planner("phyplan", task, iterations=1, samples=3, belief="point"),
    }
    action = task.action_space.denormalise(np.full(task.action_space.dim, 0.7))
    outcome = sim.rollout(task, context, action)[0]
    estimates = {}
    for planner_id, planner in planners.items():
        planner.start(context)
        planner.observe(Observation(action, outcome, task.score(context, outcome)))
        estimates[planner_id] = dict(planner.latents)
        planner.close()
    assert estimates["hifi-mcts"] and estimates["hifi-mcts"] == estimates["phyplan"]
    nominal = make_planner("hifi-mcts-nominal", task, iterations=1, samples=3)
    nominal.start(context)
    nominal.observe(Observation(action, outcome, task.score(context, outcome)))
    assert nominal.latents == {}
    nominal.close()


@pytest.mark.parametrize("task_id", ["launch", "slide", "bridge"])
def test_pybullet_landings_from_a_reused_scene_match_full_rollouts(tasks, task_id):
    """hifi-mcts's rollouts (``landings``: one scene per latent setting, restored per action) land where full
    rollouts do, the same in any order of calls, after a latent change too, and leave full rollouts bitwise
    unchanged."""
    from phyplan.core import make_simulator

    task = tasks[task_id]
    actions = task.action_space.denormalise(np.random.default_rng(3).random((8, task.action_space.dim)))
    first, second = task.context(0, 1), task.context(0, 2)
    contexts = [first, second, second.with_latents({lat.name: lat.high for lat in task.spec.latents}), first]
    sims = [make_simulator("pybullet") for _ in range(3)]
    reused, again, fresh = sims
    try:
        for context in contexts:
            full = np.array([o.landing for o in fresh.rollout(task, context, actions)])
            fast = reused.landings(task, context, actions)
            assert np.array_equal(fast, again.landings(task, context, actions[::-1])[::-1])  # in any order
            off = np.hypot(*(fast - full)[:, :2].T)
            # float rounding only: the contacts are solved in a fixed order (engine.CONTACT_ENGINE); in the
            # broadphase's own order the bridge's plank-and-puck chain amplified the rounding to 2 cm
            assert off.max() < 1e-6, off
            a, b = reused.rollout(task, context, actions[:1])[0], fresh.rollout(task, context, actions[:1])[0]
            assert a.landing == b.landing and np.array_equal(a.piece.positions, b.piece.positions)
    finally:
        for sim in sims:
            sim.close()
