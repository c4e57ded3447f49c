"""The coarse simulator and the PhyPlan planner: search, adaptation, latent inference, agreement, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from phyplan.core import PluginSpec, Simulator, get_registry, hookimpl, make_planner, make_simulator
from phyplan.core.registry import reset_registry
from phyplan.core.types import Observation
from phyplan.run.runner import RunConfig, planner_rng, run
from phyplan.taskfile.task import load_task

from .conftest import write_task

TARGET = """\
name: target
objects:
  - {name: floor, type: plane}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.03, position: [0, 0, 0.1]}
  - {name: goal, type: goal, size: [0.04, 0.04], z: 0}
piece: ball
goal: goal
actions:
  - {name: x, object: ball, mode: x, low: -1, high: 1, unit: m}
  - {name: y, object: ball, mode: y, low: -1, high: 1, unit: m}
context:
  goal:
    polar: {origin: [0, 0], angle: [-pi, pi], distance: [0.3, 0.8]}
scoring:
  landing_surfaces: [floor, goal]
"""


class Shifted(Simulator):
    """The fine simulator with every landing point moved 8 cm along +x: a model biased on purpose."""

    id = "shifted-test"
    fidelity = "coarse"

    def __init__(self):
        self.inner = make_simulator("pybullet")

    def _rollout(self, task, context, actions):
        from dataclasses import replace

        return [
            replace(o, landing=(o.landing[0] + 0.08, *o.landing[1:]))
            for o in self.inner.rollout(task, context, actions)
        ]

    def close(self):
        self.inner.close()


class _TestPlugin:
    @hookimpl
    def phyplan_simulators(self):
        return [PluginSpec("shifted-test", f"{__name__}:Shifted")]


@pytest.fixture
def shifted():
    get_registry().register(_TestPlugin(), name="test-shifted")
    yield
    reset_registry()


def _episode(planner, task, context, trials, seed=0):
    """Run one context through a planner against the fine simulator; return the landing points."""
    fine = make_simulator("pybullet")
    planner.start(context)
    landings = []
    for k in range(trials):
        action = planner.propose(planner_rng(seed, context.index, k))
        outcome = fine.rollout(task, context, action)[0]
        planner.observe(Observation(action, outcome, task.score(context, outcome)))
        landings.append(outcome.landing)
    return np.array(landings)


def test_the_search_finds_a_known_optimum(tmp_path):
    task = load_task(write_task(tmp_path, TARGET))
    context = task.context(0, 0)
    planner = make_planner("phyplan", task, simulator="pybullet", adapt=False, infer_latents=False)
    (landing,) = _episode(planner, task, context, 1)
    assert math.hypot(landing[0] - context.goal[0], landing[1] - context.goal[1]) < 0.02


@pytest.mark.slow
def test_the_gp_corrects_a_biased_model(tmp_path, shifted):
    task = load_task(write_task(tmp_path, TARGET))
    context = task.context(0, 1)

    def miss(**options):
        planner = make_planner("phyplan", task, simulator="shifted-test", infer_latents=False, **options)
        landings = _episode(planner, task, context, 4)
        return np.hypot(landings[:, 0] - context.goal[0], landings[:, 1] - context.goal[1])

    adapted, fixed = miss(), miss(adapt=False)
    assert adapted[0] > 0.06 and fixed.min() > 0.06, "without the correction the bias stays"
    assert adapted[1:].min() < 0.02, "after a real trial the GP has learned the bias"
    paper = miss(correct="reward")
    assert paper.min() < adapted[0], "the paper's reward correction moves toward the optimum too"


@pytest.mark.slow
def test_latent_inference_recovers_friction_on_slide(tasks, sim):
    task = tasks["slide"]
    coarse = make_simulator("skills")
    for c in range(4):
        context = task.context(5, c)
        action = np.array([0.7, 0.9])
        outcome = sim.rollout(task, context, action)[0]
        found = coarse.infer_latents(task, context.public(), action, outcome)
        assert found["table_friction"] == pytest.approx(context.latents["table_friction"], rel=0.05)


# median distance between coarse and fine landing points over random actions, with the true latents
AGREEMENT = {"launch": 0.03, "bounce": 0.035, "bridge": 0.06, "slide": 0.07}


@pytest.mark.parametrize("name", sorted(AGREEMENT))
@pytest.mark.slow
def test_the_coarse_simulator_agrees_with_the_fine_one(tasks, sim, name):
    task = tasks[name]
    coarse = make_simulator("skills")
    errors = []
    for c in range(3):
        context = task.context(0, c)
        actions = task.action_space.sample(np.random.default_rng(c), 30)
        fine = sim.landings(task, context, actions)
        predicted = coarse.landings(task, context, actions)
        errors.append(np.hypot(*(fine[:, :2] - predicted[:, :2]).T))
    assert np.median(np.concatenate(errors)) < AGREEMENT[name]


def test_coarse_outcomes_have_the_fine_simulator_type(tasks):
    coarse = make_simulator("skills")
    task = tasks["bridge"]
    outcomes = coarse.rollout(task, task.context(0, 0), task.action_space.sample(np.random.default_rng(1), 4))
    for o in outcomes:
        assert o.piece.positions.shape[1] == 3 and len(o.piece.times) > 3
        assert np.all(np.diff(o.piece.times) > 0)
        assert np.allclose(o.piece.positions[-1], o.landing, atol=0.05)


@pytest.mark.slow
def test_a_run_is_reproducible_and_beats_random(tmp_path):
    a = run(
        RunConfig("launch", "phyplan", tmp_path / "a", contexts=3, trials=3, seed=1, log=False, simulator="pybullet")
    )
    b = run(
        RunConfig("launch", "phyplan", tmp_path / "b", contexts=3, trials=3, seed=1, log=False, simulator="pybullet")
    )
    assert [(r.action, r.reward) for r in a] == [(r.action, r.reward) for r in b]
    rnd = run(
        RunConfig("launch", "random", tmp_path / "r", contexts=3, trials=3, seed=1, log=False, simulator="pybullet")
    )
    last = [r.regret for r in a if r.trial == 2]
    assert np.mean(last) < np.mean([r.regret for r in rnd if r.trial == 2])


@pytest.mark.parametrize("name", ["launch", "slide", "bounce", "bridge"])
@pytest.mark.slow
def test_planning_smoke_per_task(tmp_path, name):
    out = tmp_path / name
    records = run(RunConfig(name, "phyplan", out, contexts=1, trials=2, seed=0, simulator="pybullet"))
    assert len(records) == 2
    # the record's regret is best-so-far, 1 - max reward, and the second trial acts on what the first showed
    assert records[0].regret == pytest.approx(1 - records[0].reward)
    assert records[1].regret == pytest.approx(1 - max(r.reward for r in records))
    assert records[1].action != records[0].action
    import rerun as rr

    entities = set(
        rr.chunk.RrdReader(out / "recordings" / "context-000" / "trial-01.rrd").store().schema().entity_paths()
    )
    assert {"/world/plan/candidates", "/world/plan/predicted", "/metrics/gp_std"} <= entities


def test_an_aim_step_puts_an_affine_landing_on_the_goal():
    from phyplan.plugins.planners.phyplan_planner import _aim_step

    rng = np.random.default_rng(0)
    jac, l0, goal = np.array([[0.8, -0.2, 0.1], [0.3, 0.5, -0.4]]), np.array([0.2, -0.1]), np.array([0.25, -0.05])
    offsets = rng.normal(0.0, 0.02, (12, 3))
    step = _aim_step(offsets, l0 + offsets @ jac.T, goal, trust=1.0)
    assert l0 + jac @ step == pytest.approx(goal, abs=1e-6)
    short = _aim_step(offsets, l0 + offsets @ jac.T, goal, trust=0.01)
    assert np.linalg.norm(short) == pytest.approx(0.01) and short @ step > 0  # same way, cut to the trust region


def test_the_chance_of_success_is_the_boxs_gaussian_mass():
    from phyplan.plugins.planners.phyplan_planner import _in_box

    half, sigma = np.array([0.05, 0.05]), np.full((3, 2), 0.025)
    offsets = np.array([[0.0, 0.0], [0.045, 0.0], [0.045, 0.045]])
    p = _in_box(offsets, half, sigma)
    draws = offsets[:, None, :] + np.random.default_rng(1).normal(0.0, 0.025, (3, 200_000, 2))
    mc = np.all(np.abs(draws) <= half, axis=2).mean(axis=1)
    assert p == pytest.approx(mc, abs=0.005)
    assert p[0] > 0.9 > p[1] > p[2]  # a landing well inside the goal beats one at its edge, and its corner


def test_aiming_puts_the_models_landing_on_the_goal():
    """After the tree search, the aim rounds bring the model's landing onto the goal; without them it stays off."""
    task = load_task("bounce")

    def misses(**options):
        planner = make_planner("phyplan", task, **options)
        out = []
        for index in range(6):
            context = task.context(0, index)
            planner.start(context.public())
            planner.propose(planner_rng(0, index, 0))
            r = planner.report
            assert r is not None
            out.append(math.hypot(*(r.landings[r.chosen][:2] - np.asarray(context.goal[:2]))))
        return np.median(out)

    assert misses() < 0.02
    assert misses(aim=0) > 0.025  # one local batch around the best (aim off) leaves it centimetres off
