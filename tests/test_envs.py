"""The Gymnasium environments: they pass Gymnasium's checker and are deterministic under a seed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from phyplan.core import make_simulator
from phyplan.envs import observation


@pytest.mark.parametrize("name", ["Launch", "Slide", "Bounce", "Bridge"])
def test_each_task_is_a_checked_gymnasium_env(name):
    env = gym.make(f"phyplan.envs:phyplan/{name}-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    action = env.action_space.sample()
    _, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and isinstance(reward, float)
    assert {"success", "landing", "distance", "context"} <= set(info)
    # the reward is the task's score of that action in the fine simulator, in the context the observation shows
    task = env.unwrapped.task
    context = task.context(0, info["context"])
    assert np.array_equal(obs, observation(context))
    with make_simulator("pybullet") as sim:
        score = task.score(context, sim.rollout(task, context, action)[0])
    assert reward == pytest.approx(score.reward) and info["success"] == score.success
    assert info["distance"] == pytest.approx(score.distance) and reward == pytest.approx(
        1 - score.distance / context.init_distance
    )
    env.close()


def test_same_seed_same_contexts_and_rewards():
    def episode(seed):
        env = gym.make("phyplan.envs:phyplan/Slide-v0")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        _, reward, *_ = env.step(env.action_space.sample())
        env.close()
        return obs, reward

    (a, ra), (b, rb), (c, _) = episode(7), episode(7), episode(8)
    assert np.array_equal(a, b) and ra == rb and not np.array_equal(a, c)


def test_any_task_file(tmp_path):
    from .test_taskspec import GOOD

    path = tmp_path / "mini.yaml"
    path.write_text(GOOD)
    env = gym.make("phyplan.envs:phyplan/Task-v0", task=str(path))
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[2]


def test_wrong_action_shapes_and_steps_after_the_end_are_refused():
    env = gym.make("phyplan.envs:phyplan/Launch-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected an action of shape \(2,\)"):
        env.step(np.float32(0.5))
    env.step(env.action_space.sample())
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
