"""The learned baselines: the DQN's scene images and training, the PPO policy, their weights, GP adaptation.

Every registered planner (dqn, dqn-noadapt, ppo, ppo-noadapt among them) also plans on every task in
tests/test_conformance.py, with the shipped weights.
"""

from __future__ import annotations

import numpy as np
import pytest

from phyplan.core import WeightsError, make_planner
from phyplan.core.types import Observation
from phyplan.plugins.planners import dqn, ppo
from phyplan.plugins.simulators.pybullet import PybulletSimulator
from phyplan.run.runner import RunConfig, run


@pytest.fixture(scope="module")
def engine():
    e = PybulletSimulator()  # renders the top-down image the image-based planners see
    yield e
    e.close()


def _goal_centroid(image: np.ndarray, color) -> np.ndarray:
    rows, cols = np.nonzero(np.abs(image.astype(int) - np.array(color)).sum(axis=2) < 30)
    assert len(rows), "the goal is not in the image"
    return np.array([rows.mean(), cols.mean()])


def test_the_image_shows_where_the_goal_is(tasks, engine):
    task = tasks["bridge"]
    color = task.spec.object(task.spec.goal).color
    a, b = task.context(0, 0).public(), task.context(0, 1).public()
    image_a, image_b = engine.render(task, a), engine.render(task, b)
    assert image_a.shape == (64, 64, 3) and image_a.dtype == np.uint8
    (ra, ca), (rb, cb) = _goal_centroid(image_a, color), _goal_centroid(image_b, color)
    # columns run with +x, rows against +y
    assert np.sign(cb - ca) == np.sign(b.goal[0] - a.goal[0]) and np.sign(rb - ra) == -np.sign(b.goal[1] - a.goal[1])
    assert np.array_equal(engine.render(task, a), image_a)  # deterministic


def test_a_goal_patch_without_collision_is_drawn(tasks, engine):
    task = tasks["slide"]
    assert not task.spec.object(task.spec.goal).collide
    _goal_centroid(engine.render(task, task.context(0, 0).public()), task.spec.object(task.spec.goal).color)


@pytest.mark.slow
def test_short_dqn_training_lowers_the_loss(tasks):
    data = dqn.generate(tasks["launch"], contexts=12, actions=10, seed=1)
    assert data.images.shape == (12, 64, 64, 3) and data.rollouts == 120
    _, history = dqn.fit(data, epochs=25, batch=4, seed=0)
    assert history["train_loss"][-1] < 0.5 * history["train_loss"][0]


def test_dqn_weights_round_trip_and_errors(tasks, tmp_path):
    task = tasks["launch"]
    net = dqn.ScoreNet(task.action_space.dim)
    path = tmp_path / "dqn-launch.pt"
    dqn.save(net, path, task, {"rollouts": 0})
    planner = make_planner("dqn", task, weights=str(path))
    planner.start(task.context(0, 0))
    task.check_actions(planner.propose(np.random.default_rng(0)))
    with pytest.raises(WeightsError, match="task is 'launch', but this code expects 'bridge'"):
        dqn.load(path, tasks["bridge"])
    with pytest.raises(WeightsError, match=r"phyplan baselines train dqn --task slide"):
        dqn.load(tmp_path / "missing.pt", tasks["slide"])
    path.write_bytes(b"not a tensor file")
    with pytest.raises(WeightsError, match="corrupt weights file"):
        dqn.load(path, task)


@pytest.mark.slow
def test_dqn_gp_learns_the_discrepancy(tasks, sim):
    task = tasks["bounce"]
    context = task.context(0, 3)
    planner = make_planner("dqn", task)
    planner.start(context)
    action = planner.propose(np.random.default_rng(0))
    outcome = sim.rollout(task, context, action)[0]
    score = task.score(context, outcome)
    planner.observe(Observation(action, outcome, score))
    unit = task.action_space.normalise(action[None])
    mean, _ = planner.gp.predict(unit)
    gap = score.reward - planner._predict(unit)[0]
    assert mean[0] == pytest.approx(gap, abs=0.05 + 0.2 * abs(gap))
    noadapt = make_planner("dqn-noadapt", task)
    noadapt.start(context)
    noadapt.observe(Observation(action, outcome, score))
    assert len(noadapt.gp) == 0


@pytest.mark.slow
def test_ppo_training_moves_the_policy_and_round_trips(tasks, tmp_path):
    """A short run changes the policy it starts from (the shipped policies' gain over zeroed ones is tested in
    tests/test_learning.py); the saved policy is the one that plans."""
    import torch

    untrained = ppo._policy(tasks["launch"])
    policy, info = ppo.train("launch", steps=1024, seed=0)
    assert info["rollouts"] >= 1024 and np.isfinite(info["final_mean_reward"])
    path = tmp_path / "ppo-launch.pt"
    ppo.save(policy, path, tasks["launch"], info)
    planner = make_planner("ppo", tasks["launch"], weights=str(path))
    for (name, p), q in zip(planner.policy.state_dict().items(), policy.state_dict().values(), strict=True):
        assert torch.equal(p, q), name
    moved = [n for n, p in policy.state_dict().items() if not torch.equal(p, untrained.state_dict()[n])]
    assert any("action_net" in n for n in moved) and any("value_net" in n for n in moved)
    planner.start(tasks["launch"].context(0, 0))
    tasks["launch"].check_actions(planner.propose(np.random.default_rng(0)))


@pytest.mark.slow
def test_ppo_explores_only_with_adaptation(tasks, sim):
    task = tasks["slide"]
    context = task.context(0, 2)
    proposals = {}
    for planner_id in ("ppo", "ppo-noadapt"):
        planner = make_planner(planner_id, task)
        planner.start(context)
        actions = []
        for k in range(3):
            action = planner.propose(np.random.default_rng(k))
            outcome = sim.rollout(task, context, action)[0]
            planner.observe(Observation(action, outcome, task.score(context, outcome)))
            actions.append(action)
        proposals[planner_id] = np.array(actions)
    assert np.array_equal(proposals["ppo"][0], proposals["ppo-noadapt"][0])  # both start from the policy mean
    assert (proposals["ppo-noadapt"] == proposals["ppo-noadapt"][0]).all()
    assert not np.array_equal(proposals["ppo"][1], proposals["ppo"][0])


@pytest.mark.slow
@pytest.mark.parametrize("planner_id", ["dqn", "ppo"])
def test_runs_are_reproducible_and_recorded(planner_id, tmp_path):
    def rewards(out):
        records = run(
            RunConfig(
                "bridge", planner_id, tmp_path / out, contexts=2, trials=2, seed=5, log=out == "a", simulator="pybullet"
            )
        )
        return [r.reward for r in records]

    assert rewards("a") == rewards("b")
    recordings = sorted((tmp_path / "a" / "recordings").rglob("*.rrd"))
    assert len(recordings) == 4
    import rerun as rr

    entities = set(rr.chunk.RrdReader(recordings[-1]).store().schema().entity_paths())
    assert "/planner/candidate_values" in entities
    assert ("/planner/view/scene" in entities) == (planner_id == "dqn")  # what the network looked at


def test_nan_from_a_network_is_a_clear_error(tasks, tmp_path):
    import torch

    from phyplan.core import SimulationError

    task = tasks["launch"]
    net = dqn.ScoreNet(task.action_space.dim)
    with torch.no_grad():
        net.head[-1].bias.fill_(float("nan"))
    path = tmp_path / "nan-dqn.pt"
    dqn.save(net, path, task, {"rollouts": 0})
    planner = make_planner("dqn", task, weights=str(path))
    planner.start(task.context(0, 0))
    with pytest.raises(SimulationError, match=r"nan-dqn\.pt predicted a non-finite reward for action"):
        planner.propose(np.random.default_rng(0))

    policy, _ = ppo.load(ppo.weights_path("launch"), task)
    with torch.no_grad():
        next(policy.parameters()).fill_(float("nan"))
    path = tmp_path / "nan-ppo.pt"
    ppo.save(policy, path, task, {"rollouts": 0})
    with pytest.raises(SimulationError, match=r"nan-ppo\.pt gave a non-finite action distribution"):
        make_planner("ppo", task, weights=str(path)).start(task.context(0, 0))
