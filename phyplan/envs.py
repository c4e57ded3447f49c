"""Gymnasium environments: each task as a one-step contextual bandit, played in the fine simulator.

    import gymnasium as gym
    env = gym.make("phyplan.envs:phyplan/Bridge-v0")   # the module prefix imports this module, which registers

An episode is one real trial: ``reset`` draws a context (goal placement and hidden physical parameters) of
``context_seed`` at an index from the environment's seeded generator, the observation is what a planner may see
of it, ``step`` runs the action and ends the episode with the task's reward. ``info`` holds success, the landing
point, the distance to the goal and the context index. Any registered task works:
``gym.make("phyplan.envs:phyplan/Task-v0", task="my_task.yaml")``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from phyplan.core.factory import load_task, make_simulator
from phyplan.core.types import Context

TASKS = ("launch", "slide", "bounce", "bridge")
OBSERVATION = ("goal_x", "goal_y", "goal_z", "piece_x", "piece_y", "piece_z", "init_distance")


class TaskEnv(gym.Env):
    """A PhyPlan task through the fine simulator. The observation is :data:`OBSERVATION`; the action is the task's
    bounded action vector."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self, task: str = "bridge", simulator: str = "pybullet", render_mode: str | None = None, context_seed: int = 0
    ):
        if render_mode is not None:
            raise ValueError(
                f"render_mode {render_mode!r}: these environments do not render (replay recordings instead)"
            )
        self.task = load_task(task)
        self.simulator = make_simulator(simulator)
        space = self.task.action_space
        self.action_space = gym.spaces.Box(
            space.low.astype(np.float32), space.high.astype(np.float32), dtype=np.float32
        )
        self.observation_space = gym.spaces.Box(-100.0, 100.0, shape=(len(OBSERVATION),), dtype=np.float32)  # metres
        self.context_seed = int(context_seed)
        self.context = None

    def _observe(self) -> np.ndarray:
        return observation(self.context)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        index = int(self.np_random.integers(0, 2**31 - 1))
        self.context = self.task.context(self.context_seed, index)
        return self._observe(), {"context": index}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.context is None:
            raise RuntimeError("call reset() before step(): each episode is one trial")
        space = self.task.action_space
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"expected an action of shape {self.action_space.shape}, got {action.shape}")
        action = np.clip(action, space.low, space.high)  # float32 rounding at the bounds
        outcome = self.simulator.rollout(self.task, self.context, action)[0]
        score = self.task.score(self.context, outcome)
        info = {
            "success": score.success,
            "landing": np.array(outcome.landing),
            "distance": score.distance,
            "context": self.context.index,
        }
        observation = self._observe()
        self.context = None  # the episode is over: the next step needs a reset
        return observation, float(score.reward), True, False, info

    def close(self) -> None:
        self.simulator.close()


def observation(context: Context) -> np.ndarray:
    """The :data:`OBSERVATION` vector of a context: what a planner may see of it."""
    return np.array([*context.goal, *context.piece_start, context.init_distance], dtype=np.float32)


def register() -> None:
    """Register ``phyplan/<Task>-v0`` for the built-in tasks and ``phyplan/Task-v0`` for any task."""
    for name in TASKS:
        env_id = f"phyplan/{name.capitalize()}-v0"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="phyplan.envs:TaskEnv", kwargs={"task": name})
    if "phyplan/Task-v0" not in gym.registry:
        gym.register("phyplan/Task-v0", entry_point="phyplan.envs:TaskEnv")


register()
