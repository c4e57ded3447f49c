"""Gymnasium environments of the tasks, played in the fine simulator.

    import gymnasium as gym
    env = gym.make("phyplan.envs:phyplan/Bridge-v0")   # the module prefix imports this module, which registers

Two kinds, for any registered task or task file (``gym.make("phyplan.envs:phyplan/Task-v0", task="my.yaml")``):

* ``phyplan/<Task>-v0`` (:class:`TaskEnv`): a one-step contextual bandit. ``reset`` draws a context (goal placement
  and hidden physical parameters) of ``context_seed``, at a random index or at ``options={"context": i}``; the
  observation is what a planner may see of it (:data:`OBSERVATION`); ``step`` runs one real trial and ends the
  episode with the task's reward.
* ``phyplan/<Task>Adaptive-v0`` (:class:`AdaptiveTaskEnv`): an episode is ``trials`` real trials in one context,
  the few-trial adaptation PhyPlan is about. The observation adds the trial number and the last outcome
  (:data:`ADAPTIVE_OBSERVATION`), so a recurrent-free agent can learn to correct itself; with ``reward="best"``
  (the default) each step pays the improvement of the best reward so far, so an episode's return is
  1 − the best-so-far regret after the last trial.

``info`` holds success, the landing point, the distance to the goal and the context index.
``render_mode="rgb_array"`` renders the scene from above (the simulator's renderer), with the last landing point
marked.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from phyplan.core.factory import make_simulator
from phyplan.core.types import Context
from phyplan.taskfile.task import load_task

TASKS = ("launch", "slide", "bounce", "bridge")
OBSERVATION = ("goal_x", "goal_y", "goal_z", "piece_x", "piece_y", "piece_z", "init_distance")
ADAPTIVE_OBSERVATION = (
    *OBSERVATION, "trial_fraction", "has_last", "last_reward", "last_dx", "last_dy", "best_reward",
)  # fmt: skip
_BOUND = 100.0  # metres; rewards are clipped to [-_BOUND, 1] in observations (they have no lower bound)
_MARK = np.array([255, 0, 255], dtype=np.uint8)


class TaskEnv(gym.Env):
    """A PhyPlan task through the fine simulator, one trial per episode. The observation is :data:`OBSERVATION`;
    the action is the task's bounded action vector."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self,
        task: str = "bridge",
        simulator: str = "pybullet",
        render_mode: str | None = None,
        context_seed: int = 0,
        render_size: int = 256,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected None or one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self.task = load_task(task)
        self.simulator = make_simulator(simulator)
        space = self.task.action_space
        self.action_space = gym.spaces.Box(
            space.low.astype(np.float32), space.high.astype(np.float32), dtype=np.float32
        )
        self.observation_space = gym.spaces.Box(-_BOUND, _BOUND, shape=(len(OBSERVATION),), dtype=np.float32)
        self.context_seed = int(context_seed)
        self.context: Context | None = None
        self._shown: Context | None = None  # the context render() draws: the current or the last one
        self._landing: np.ndarray | None = None

    @property
    def _played(self) -> Context:
        """The context of the current (or just finished) episode."""
        if self._shown is None:
            raise RuntimeError("call reset() first: there is no context yet")
        return self._shown

    def _observe(self) -> np.ndarray:
        return observation(self._played)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        index = (options or {}).get("context")
        if index is None:
            index = int(self.np_random.integers(0, 2**31 - 1))
        elif isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
            raise ValueError(f"reset(options={{'context': {index!r}}}): expected a non-negative integer context index")
        self.context = self._shown = self.task.context(self.context_seed, int(index))
        self._landing = None
        return self._observe(), {"context": int(index)}

    def _trial(self, action: np.ndarray) -> tuple[Any, Any, dict[str, Any]]:
        """One real trial in the current context: (outcome, score, info)."""
        if self.context is None:
            raise RuntimeError("call reset() before step(): the episode is over")
        space = self.task.action_space
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"expected an action of shape {self.action_space.shape}, got {action.shape}")
        action = np.clip(action, space.low, space.high)  # float32 rounding at the bounds
        outcome = self.simulator.rollout(self.task, self.context, action)[0]
        score = self.task.score(self.context, outcome)
        self._landing = np.array(outcome.landing)
        info = {
            "success": score.success,
            "landing": np.array(outcome.landing),
            "distance": score.distance,
            "context": self.context.index,
        }
        return outcome, score, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        _, score, info = self._trial(action)
        observation = self._observe()
        self.context = None  # the episode is over: the next step needs a reset
        return observation, float(score.reward), True, False, info

    def render(self) -> np.ndarray | None:
        """The scene from above as (render_size, render_size, 3) uint8, the last landing point in magenta."""
        if self.render_mode is None:
            return None
        image = self.simulator.render(self.task, self._played, self.render_size)
        if self._landing is not None:
            _mark(image, self.task, self._landing)
        return image

    def close(self) -> None:
        self.simulator.close()


class AdaptiveTaskEnv(TaskEnv):
    """``trials`` real trials in one context per episode; the observation is :data:`ADAPTIVE_OBSERVATION`.

    ``reward="best"``: each step pays the improvement of the best reward so far (the first step its reward), so
    the return is 1 − the best-so-far regret; ``reward="trial"``: each step pays its own trial's reward.
    """

    def __init__(self, task: str = "bridge", trials: int = 5, reward: str = "best", **kwargs: Any):
        if not isinstance(trials, int) or trials < 1:
            raise ValueError(f"trials must be a positive integer, got {trials!r}")
        if reward not in ("best", "trial"):
            raise ValueError(f"reward {reward!r}: expected 'best' or 'trial'")
        super().__init__(task, **kwargs)
        self.trials, self.reward_mode = trials, reward
        self.observation_space = gym.spaces.Box(
            -_BOUND, _BOUND, shape=(len(ADAPTIVE_OBSERVATION),), dtype=np.float32
        )
        self._k = 0
        self._last = np.zeros(4, dtype=np.float32)  # has_last, last_reward, last_dx, last_dy
        self._best = -np.inf

    def _observe(self) -> np.ndarray:
        best = np.float32(0.0) if not np.isfinite(self._best) else np.float32(np.clip(self._best, -_BOUND, 1.0))
        return np.concatenate(
            [observation(self._played), np.array([self._k / self.trials], np.float32), self._last, [best]]
        ).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        self._k, self._best = 0, -np.inf
        self._last = np.zeros(4, dtype=np.float32)
        return super().reset(seed=seed, options=options)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        outcome, score, info = self._trial(action)
        goal = self._played.goal
        self._last = np.clip(
            np.array([1.0, score.reward, outcome.landing[0] - goal[0], outcome.landing[1] - goal[1]]),
            [0.0, -_BOUND, -_BOUND, -_BOUND], [1.0, 1.0, _BOUND, _BOUND],
        ).astype(np.float32)  # fmt: skip
        previous = self._best
        self._best = max(self._best, score.reward)
        reward = score.reward if self.reward_mode == "trial" or self._k == 0 else self._best - previous
        self._k += 1
        done = self._k >= self.trials
        info.update({"trial": self._k - 1, "best_reward": self._best, "regret": 1.0 - self._best})
        observation = self._observe()
        if done:
            self.context = None
        return observation, float(reward), done, False, info


def observation(context: Context) -> np.ndarray:
    """The :data:`OBSERVATION` vector of a context: what a planner may see of it."""
    return np.array([*context.goal, *context.piece_start, context.init_distance], dtype=np.float32)


def _mark(image: np.ndarray, task: Any, point: np.ndarray) -> None:
    """Draw a small cross at world ``point`` (x, y) on a top-down render (rows +y to -y, columns -x to +x)."""
    from phyplan.taskfile.scene import extent

    x0, x1, y0, y1 = extent(task)
    cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0) / 2
    n = image.shape[0]
    col = round((point[0] - (cx - half)) / (2 * half) * (n - 1))
    row = round(((cy + half) - point[1]) / (2 * half) * (n - 1))
    arm = max(2, n // 64)
    for d in range(-arm, arm + 1):
        for r, c in ((row + d, col), (row, col + d)):
            if 0 <= r < n and 0 <= c < n:
                image[r, c] = _MARK


def register() -> None:
    """Register ``phyplan/<Task>-v0`` and ``phyplan/<Task>Adaptive-v0`` for the built-in tasks, and
    ``phyplan/Task-v0`` and ``phyplan/TaskAdaptive-v0`` for any task."""
    for name in (*TASKS, None):
        stem = name.capitalize() if name else "Task"
        kwargs = {"task": name} if name else {}
        for suffix, entry in (("", "TaskEnv"), ("Adaptive", "AdaptiveTaskEnv")):
            env_id = f"phyplan/{stem}{suffix}-v0"
            if env_id not in gym.registry:
                gym.register(env_id, entry_point=f"phyplan.envs:{entry}", kwargs=kwargs)


register()
