"""The PPO baseline: stable-baselines3's PPO, trained on the task's Gymnasium environment (:mod:`phyplan.envs`).

Training runs PPO on one-step episodes (a contextual bandit) whose contexts come from a training seed that no
evaluation uses; actions are rescaled to [-1, 1]. Only the policy's tensors are shipped (read back with
``weights_only=True``, never unpickled). ``ppo-noadapt`` executes the policy's mean action at every trial;
``ppo`` executes the mean first, then ranks ``samples`` actions drawn from the policy with a GP of the rewards
observed so far in the context (prior mean: their mean; value μ + sqrt(β)·σ) and executes the best. With
``feedback="landing"`` (``ppo-landing``) the samples are ranked on the signal PhyPlan adapts on instead: the reward
of each sample's landing point predicted by a GP of the real landing points (:class:`LandingGP`), fused by precision
with the mean reward so far (variance: the rewards' variance), plus sqrt(β)·σ.
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import Field

from phyplan.core.errors import SimulationError, WeightsError
from phyplan.core.options import PluginOptions
from phyplan.core.planner import Planner
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, PlanReport
from phyplan.core.weights import load_weights, save_weights
from phyplan.gp import DiscrepancyGP
from phyplan.plugins.planners.feedback import BaselineOptions, LandingGP, restore

TRAIN_SEED = 7919  # contexts for training; evaluations use other seeds
NET_ARCH = [64, 64]
VERSION = 1
WEIGHTS = Path(__file__).parent / "weights"
_PRIOR_VAR = 0.01  # the least variance of the mean-reward prior that landing feedback is weighed against
HYPERPARAMETERS: dict[str, Any] = {
    "n_steps": 512,
    "batch_size": 128,
    "n_epochs": 10,
    "learning_rate": 1e-3,
    "gamma": 0.0,
}


def _spaces(task: Task) -> tuple[Any, Any]:
    import gymnasium as gym

    from phyplan.envs import OBSERVATION

    observation = gym.spaces.Box(-100.0, 100.0, shape=(len(OBSERVATION),), dtype=np.float32)
    return observation, gym.spaces.Box(-1.0, 1.0, shape=(task.action_space.dim,), dtype=np.float32)


def _policy(task: Task) -> Any:
    from stable_baselines3.common.policies import ActorCriticPolicy

    observation, action = _spaces(task)
    return ActorCriticPolicy(observation, action, lambda _: 0.0, net_arch=NET_ARCH)


def train(task: str, steps: int = 20_000, *, seed: int = 0, progress: bool = False) -> tuple[Any, dict[str, Any]]:
    """PPO for ``steps`` environment steps (each one fine-simulator rollout); returns the policy and its costs."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    from phyplan.envs import TaskEnv

    class _Progress(BaseCallback):
        def __init__(self, bar: tqdm):
            super().__init__()
            self.bar = bar

        def _on_step(self) -> bool:
            self.bar.update(1)
            return True

    with warnings.catch_warnings():  # the wrapper's float64 bounds in a float32 Box: harmless
        warnings.filterwarnings("ignore", message=".*precision lowered by casting to float32")
        base = TaskEnv(task, context_seed=TRAIN_SEED)
        env = gym.wrappers.RescaleAction(base, np.float32(-1.0), np.float32(1.0))
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs={"net_arch": NET_ARCH}, **HYPERPARAMETERS)
    start = time.perf_counter()
    with tqdm(total=steps, desc=f"ppo {base.task.id}", unit="step", disable=not progress) as bar:
        model.learn(total_timesteps=steps, callback=_Progress(bar))
    seconds = time.perf_counter() - start
    rewards = [float(info["r"]) for info in model.ep_info_buffer] if model.ep_info_buffer else []
    env.close()
    info = {"rollouts": int(model.num_timesteps), "seconds": seconds, "final_mean_reward": float(np.mean(rewards))}
    return model.policy, info


def weights_path(task_id: str) -> Path:
    return WEIGHTS / f"ppo-{task_id}.pt"


def save(policy: Any, path: Path, task: Task, info: dict[str, Any]) -> None:
    meta = {
        "model": "ppo",
        "version": VERSION,
        "task": task.id,
        "config": {"action_dim": task.action_space.dim, "net_arch": NET_ARCH},
        "hyperparameters": HYPERPARAMETERS,
        **info,
    }
    save_weights(path, meta, policy.state_dict())


def load(path: Path, task: Task) -> tuple[Any, dict[str, Any]]:
    """The policy in ``path`` for ``task``; errors name the file and the command that regenerates it."""
    hint = f"train it with `phyplan baselines train ppo --task {task.id}`"
    meta, state = load_weights(path, {"model": "ppo", "version": VERSION, "task": task.id}, hint=hint)
    want = {"action_dim": task.action_space.dim, "net_arch": NET_ARCH}
    if meta["config"] != want:
        raise WeightsError(f"{path}: config is {meta['config']}, but this code expects {want}")
    return restore(_policy(task), state, path, "the PPO policy"), meta


class PPOPlanner(Planner):
    """The trained policy's mean action first; with ``adapt``, then the GP-ranked best of its samples."""

    id = "ppo"

    class Options(BaselineOptions):
        samples: int = Field(200, ge=1, description="candidate actions scored at each trial")

    class TrainOptions(PluginOptions):
        steps: int = Field(20_000, ge=1, description="environment steps, each one fine rollout")

    # Trainable (phyplan.core.trainable): how `phyplan baselines train ppo` trains, saves and finds the weights
    train = staticmethod(train)
    save = staticmethod(save)
    load = staticmethod(load)
    weights_path = staticmethod(weights_path)

    def __init__(self, task: Task, **options: Any):
        super().__init__(task)
        o = self.options = self.Options(**options)
        self.samples, self.adapt, self.beta, self.feedback = o.samples, o.adapt, o.beta, o.feedback
        self.weights = Path(o.weights) if o.weights else weights_path(task.id)
        self.policy, self.meta = load(self.weights, task)
        self.gp = DiscrepancyGP(task.action_space.dim)
        self.landing = LandingGP(task.action_space.dim)
        self._mean = self._std = np.zeros(task.action_space.dim)

    def _start(self, context: Context) -> None:
        from phyplan.envs import observation

        problem = (
            f"planner {self.id!r}: the policy in {self.weights} gave a non-finite action distribution "
            f"for context {context.index}"
        )
        try:
            with torch.no_grad():
                dist = self.policy.get_distribution(torch.from_numpy(observation(context))[None]).distribution
        except ValueError:  # torch's own check of the distribution's parameters
            raise SimulationError(problem) from None
        self._mean = dist.mean[0].double().numpy()
        self._std = dist.stddev[0].double().numpy()
        if not (np.isfinite(self._mean).all() and np.isfinite(self._std).all()):
            raise SimulationError(problem)
        self.gp.reset()
        self.landing.reset()

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        space = self.task.action_space
        mean = np.clip((self._mean + 1.0) / 2.0, 0.0, 1.0)  # policy space [-1, 1] -> normalised [0, 1]
        if not (self.adapt and self.history):
            self.report = PlanReport(
                candidates=space.denormalise(mean[None]),
                values=np.array([math.nan]),
                chosen=0,
                predicted_reward=math.nan,
            )
            return space.denormalise(mean)
        samples = np.clip((rng.normal(self._mean, self._std, (self.samples, space.dim)) + 1.0) / 2.0, 0.0, 1.0)
        unit = np.vstack([mean, samples])
        rewards = np.array([o.score.reward for o in self.history])
        if self.feedback == "landing":
            assert self.context is not None
            prior = np.full(len(unit), rewards.mean())
            fused, sigma = self.landing.fuse(unit, self.context, prior, max(float(rewards.var()), _PRIOR_VAR))
            mu = fused - prior
        else:
            mu, sigma = self.gp.predict(unit)
        values = rewards.mean() + mu + math.sqrt(self.beta) * sigma
        best = int(np.argmax(values))
        self.report = PlanReport(
            candidates=space.denormalise(unit),
            values=values,
            chosen=best,
            predicted_reward=math.nan,
            scalars={"gp_mean": float(rewards.mean() + mu[best]), "gp_std": float(sigma[best])},
        )
        return space.denormalise(unit[best])

    def _observe(self, observation: Observation) -> None:
        if not self.adapt:
            return
        unit = self.task.action_space.normalise(np.array([o.action for o in self.history]))
        if self.feedback == "landing":
            self.landing.set_data(unit, self.history)
            return
        rewards = np.array([o.score.reward for o in self.history])
        self.gp.set_data(unit, rewards - rewards.mean())
