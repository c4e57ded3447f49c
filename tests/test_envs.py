"""The Gymnasium environments: they pass Gymnasium's checker and are deterministic under a seed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env


@pytest.mark.parametrize("name", ["Launch", "Slide", "Bounce", "Bridge"])
def test_each_task_is_a_checked_gymnasium_env(name):
    env = gym.make(f"phyplan.envs:phyplan/{name}-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    _, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated and not truncated and isinstance(reward, float)
    assert {"success", "landing", "distance", "context"} <= set(info)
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
