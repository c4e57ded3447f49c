"""Gymnasium: rgb_array rendering, reset(options={"context": i}), and the adaptive environment whose episode is T
trials in one context."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from phyplan.envs import ADAPTIVE_OBSERVATION, OBSERVATION, observation


@pytest.mark.parametrize("name", ["Launch", "Slide", "Bounce", "Bridge"])
def test_the_adaptive_envs_pass_the_checker_with_rendering(name):
    env = gym.make(f"phyplan.envs:phyplan/{name}Adaptive-v0", render_mode="rgb_array", trials=2)
    check_env(env.unwrapped)
    env.close()


def test_rgb_array_renders_the_scene_and_marks_the_landing():
    env = gym.make("phyplan.envs:phyplan/Launch-v0", render_mode="rgb_array", render_size=128).unwrapped
    check_env(env)
    env.reset(seed=0, options={"context": 2})
    before = env.render()
    assert before.shape == (128, 128, 3) and before.dtype == np.uint8 and before.std() > 0
    magenta = (before == [255, 0, 255]).all(axis=-1)
    assert not magenta.any()
    env.step(env.action_space.sample())
    after = env.render()
    landing = env._landing
    from phyplan.taskfile.scene import extent

    x0, x1, y0, y1 = extent(env.task)
    inside = x0 <= landing[0] <= x1 and y0 <= landing[1] <= y1
    assert inside, "a launch lands within the drawn area"
    assert (after == [255, 0, 255]).all(axis=-1).sum() > 4 and (after != before).any(axis=-1).sum() < 40
    from phyplan.envs import TaskEnv

    with pytest.raises(ValueError, match="render_mode"):
        TaskEnv("launch", render_mode="ansi")


def test_reset_honours_the_context_option():
    env = gym.make("phyplan.envs:phyplan/Bridge-v0").unwrapped
    obs, info = env.reset(seed=0, options={"context": 3})
    assert info["context"] == 3 and np.array_equal(obs, observation(env.task.context(0, 3)))
    again, _ = env.reset(seed=99, options={"context": 3})
    other, _ = env.reset(options={"context": 4})
    assert np.array_equal(obs, again) and not np.array_equal(obs, other)
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="non-negative integer context index"):
            env.reset(options={"context": bad})
    env.close()


def test_an_adaptive_episode_is_t_trials_in_one_context_and_returns_one_minus_regret():
    env = gym.make("phyplan.envs:phyplan/SlideAdaptive-v0", trials=4).unwrapped
    assert env.observation_space.shape == (len(ADAPTIVE_OBSERVATION),)
    obs, info = env.reset(seed=1, options={"context": 5})
    n = len(OBSERVATION)
    assert np.array_equal(obs[:n], observation(env.task.context(0, 5))) and obs[n + 1] == 0.0  # no last outcome yet
    env.action_space.seed(1)
    total = 0.0
    for k in range(4):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += reward
        assert terminated == (k == 3) and not truncated and info["context"] == 5 and info["trial"] == k
        assert obs[n] == pytest.approx((k + 1) / 4) and obs[n + 1] == 1.0  # trial fraction, has_last
        goal = env.task.context(0, 5).goal
        assert obs[n + 3] == pytest.approx(info["landing"][0] - goal[0], abs=1e-5)
    assert total == pytest.approx(1.0 - info["regret"])  # the return is 1 - the best-so-far regret
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    # per-trial rewards: the observation carries the last trial's reward
    trial = gym.make("phyplan.envs:phyplan/SlideAdaptive-v0", trials=2, reward="trial").unwrapped
    trial.reset(seed=1, options={"context": 5})
    obs, reward, *_ = trial.step(trial.action_space.sample())
    assert obs[n + 2] == pytest.approx(max(reward, -100.0))
    with pytest.raises(ValueError, match="trials must be"):
        gym.make("phyplan.envs:phyplan/SlideAdaptive-v0", trials=0)
    env.close()
    trial.close()
