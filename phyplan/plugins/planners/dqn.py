"""The DQN baseline, PHYRE-style: a small CNN scores (top-down image of the context, action) -> expected reward.

The image is the fine simulator's 64×64 top-down render of the scene before the robot acts, so the network sees
the goal's placement as the paper's baseline did (it cannot see hidden frictions). Training data are random
contexts × random actions, each labelled by a fine-simulator rollout; the contexts come from a training seed
that no evaluation uses. At each trial the planner scores ``samples`` uniform actions and executes the best.
``dqn`` adds the same GP discrepancy correction as PhyPlan (η = r_real − r_dqn, over normalised actions) with a
sqrt(β)·σ exploration bonus; ``dqn-noadapt`` does not adapt. With ``feedback="landing"`` (``dqn-landing``) it
adapts on the signal PhyPlan adapts on instead: a GP of the real landing points (:class:`LandingGP`) gives each
candidate a reward with a spread, fused with the network's by precision (the network's variance being its validation
MSE); value = fused mean + sqrt(β)·fused std.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import Field
from torch import nn

from phyplan.core.errors import SimulationError, WeightsError
from phyplan.core.factory import make_simulator
from phyplan.core.options import PluginOptions
from phyplan.core.planner import Planner
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, PlanReport
from phyplan.core.weights import load_weights, save_weights
from phyplan.gp import DiscrepancyGP
from phyplan.plugins.planners.feedback import BaselineOptions, LandingGP, restore

IMAGE = 64
TRAIN_SEED = 7919  # contexts for training data; evaluations use other seeds
VERSION = 1
WEIGHTS = Path(__file__).parent / "weights"
_DATA_STREAM = 0xD9


class ScoreNet(nn.Module):
    """A CNN over the image whose feature maps end in a spatial soft-argmax (where each feature is, in image
    coordinates: the goal's position is what matters), concatenated with an MLP embedding of the action."""

    def __init__(self, action_dim: int, image: int = IMAGE, width: int = 32):
        super().__init__()
        self.action_dim, self.image, self.width = action_dim, image, width
        self.encoder = nn.Sequential(
            nn.Conv2d(3, 16, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, width, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=1),
        )
        self.log_temperature = nn.Parameter(torch.zeros(()))
        self.features = nn.Sequential(nn.Linear(3 * width, 128), nn.ReLU())
        self.action = nn.Sequential(nn.Linear(action_dim, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(128 + 64, 128), nn.ReLU(), nn.Linear(128, 1))

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 images -> (B, 128) features."""
        maps = self.encoder(images.permute(0, 3, 1, 2).float() / 255.0)
        b, c, h, w = maps.shape
        flat = maps.reshape(b, c, h * w)
        weights = torch.softmax(flat * torch.exp(self.log_temperature), dim=-1).reshape(b, c, h, w)
        ys = torch.linspace(-1.0, 1.0, h)
        xs = torch.linspace(-1.0, 1.0, w)
        expected_y = (weights.sum(dim=3) * ys).sum(dim=2)
        expected_x = (weights.sum(dim=2) * xs).sum(dim=2)
        strength = flat.amax(dim=-1)
        return self.features(torch.cat([expected_x, expected_y, strength], dim=1))

    def score(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Features (B, 128) and normalised actions (B, K, dim) -> predicted rewards (B, K)."""
        a = self.action(actions)
        f = features[:, None, :].expand(-1, a.shape[1], -1)
        return self.head(torch.cat([f, a], dim=-1)).squeeze(-1)


# -- data -----------------------------------------------------------------------------------------------
@dataclass
class Data:
    """Training data: one image per context and ``actions`` labelled actions per context."""

    images: np.ndarray  # (C, H, W, 3) uint8
    actions: np.ndarray  # (C, K, dim) normalised
    rewards: np.ndarray  # (C, K)
    seconds: float = 0.0

    @property
    def rollouts(self) -> int:
        return int(self.rewards.size)


_SIMULATOR: Any = None


def _context_data(job: tuple[Task, int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render one context and label ``n`` random actions by fine-simulator rollouts (runs in a worker)."""
    global _SIMULATOR
    if _SIMULATOR is None:
        _SIMULATOR = make_simulator("pybullet")
    task, seed, index, n = job
    context = task.context(seed, index)
    unit = np.random.default_rng([_DATA_STREAM, seed, index]).random((n, task.action_space.dim))
    image = _SIMULATOR.render(task, context.public(), IMAGE)
    outcomes = _SIMULATOR.rollout(task, context, task.action_space.denormalise(unit))
    return image, unit, np.array([task.score(context, o).reward for o in outcomes])


def generate(
    task: Task, contexts: int = 800, actions: int = 20, *, seed: int = TRAIN_SEED, workers: int = 1, progress=None
) -> Data:
    """Label ``contexts`` × ``actions`` random actions with the fine simulator, in ``workers`` processes.

    ``progress`` wraps the iterator of finished contexts (e.g. ``tqdm`` with ``total=contexts``).
    """
    start = time.perf_counter()
    jobs = [(task, seed, i, actions) for i in range(contexts)]
    wrap = progress or (lambda it: it)
    if workers > 1:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = list(wrap(pool.map(_context_data, jobs, chunksize=4)))
    else:
        rows = [_context_data(job) for job in wrap(jobs)]
    images, units, rewards = (np.stack(col) for col in zip(*rows, strict=True))
    return Data(images, units, rewards, time.perf_counter() - start)


# -- training -------------------------------------------------------------------------------------------
def fit(
    data: Data, *, epochs: int = 60, batch: int = 32, lr: float = 1e-3, seed: int = 0, val_fraction: float = 0.1
) -> tuple[ScoreNet, dict[str, Any]]:
    """Train a :class:`ScoreNet` on rewards clipped to [-1, 1] (MSE), holding out ``val_fraction`` of the contexts.

    Batches are contexts, so each image is encoded once per step for all its actions. Returns the network and
    a history with per-epoch training and validation losses.
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    c = len(data.images)
    order = rng.permutation(c)
    n_val = max(1, round(val_fraction * c)) if c > 1 else 0
    val, train = order[:n_val], order[n_val:]
    images = torch.from_numpy(data.images)
    actions = torch.from_numpy(data.actions).float()
    targets = torch.from_numpy(np.clip(data.rewards, -1.0, 1.0)).float()
    net = ScoreNet(data.actions.shape[-1], data.images.shape[1])
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(1, epochs))
    history: dict[str, Any] = {"train_loss": [], "val_loss": []}

    def loss_of(idx: np.ndarray) -> torch.Tensor:
        i = torch.from_numpy(idx)
        return ((net.score(net.encode(images[i]), actions[i]) - targets[i]) ** 2).mean()

    start = time.perf_counter()
    for _ in range(epochs):
        net.train()
        total = 0.0
        shuffled = train[rng.permutation(len(train))]
        for k in range(0, len(shuffled), batch):
            idx = shuffled[k : k + batch]
            loss = loss_of(idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        history["train_loss"].append(total / max(1, len(train)))
        net.eval()
        with torch.no_grad():
            history["val_loss"].append(float(loss_of(val)) if len(val) else math.nan)
    history["seconds"] = time.perf_counter() - start
    net.eval()
    return net, history


def train(
    task: str,
    contexts: int = 800,
    actions: int = 20,
    *,
    epochs: int = 60,
    seed: int = 0,
    workers: int = 1,
    progress: bool = False,
) -> tuple[ScoreNet, dict[str, Any]]:
    """Generate data for ``task`` (a plugin id or task file) and fit the network; returns it and its costs."""
    from tqdm import tqdm

    from phyplan.taskfile.task import load_task

    spec = load_task(task)
    bar = (lambda it: tqdm(it, total=contexts, desc=f"dqn {spec.id} data", unit="context")) if progress else None
    data = generate(spec, contexts, actions, workers=workers, progress=bar)
    net, history = fit(data, epochs=epochs, seed=seed)
    info = {
        "contexts": contexts,
        "actions_per_context": actions,
        "rollouts": data.rollouts,
        "data_seconds": data.seconds,
        "seconds": data.seconds + history["seconds"],
        "epochs": epochs,
        "train_loss": history["train_loss"][-1],
        "val_loss": history["val_loss"][-1],
        "train_seed": TRAIN_SEED,
    }
    return net, info


def weights_path(task_id: str) -> Path:
    return WEIGHTS / f"dqn-{task_id}.pt"


def save(net: ScoreNet, path: Path, task: Task, info: dict[str, Any]) -> None:
    """Write the network and what it was trained on (task, data size, losses, seconds)."""
    config = {"action_dim": net.action_dim, "image": net.image}
    save_weights(
        path, {"model": "dqn", "version": VERSION, "task": task.id, "config": config, **info}, net.state_dict()
    )


def load(path: Path, task: Task) -> tuple[ScoreNet, dict[str, Any]]:
    """The network in ``path`` for ``task``; errors name the file and the command that regenerates it."""
    hint = f"train it with `phyplan baselines train dqn --task {task.id}`"
    meta, state = load_weights(path, {"model": "dqn", "version": VERSION, "task": task.id}, hint=hint)
    config = meta["config"]
    if config.get("action_dim") != task.action_space.dim:
        raise WeightsError(
            f"{path}: trained for {config.get('action_dim')} action parameters, task has {task.action_space.dim}"
        )
    return restore(ScoreNet(int(config["action_dim"]), int(config["image"])), state, path, "the DQN network"), meta


# -- the planner ----------------------------------------------------------------------------------------
class DQNPlanner(Planner):
    """Scores ``samples`` uniform actions with the trained network (plus the GP correction if ``adapt``)."""

    id = "dqn"

    class Options(BaselineOptions):
        samples: int = Field(1000, ge=1, description="candidate actions scored at each trial")

    class TrainOptions(PluginOptions):
        contexts: int = Field(800, ge=1, description="training contexts (goal placements)")
        actions: int = Field(20, ge=1, description="random actions labelled by a fine rollout per context")
        epochs: int = Field(60, ge=1, description="passes over the data")
        workers: int = Field(
            default_factory=lambda: os.cpu_count() or 1, ge=1, description="data processes (default: the cores)"
        )

    # Trainable (phyplan.core.trainable): how `phyplan baselines train dqn` trains, saves and finds the weights
    train = staticmethod(train)
    save = staticmethod(save)
    load = staticmethod(load)
    weights_path = staticmethod(weights_path)

    def __init__(self, task: Task, **options: Any):
        super().__init__(task)
        o = self.options = self.Options(**options)
        self.samples, self.adapt, self.beta, self.feedback = o.samples, o.adapt, o.beta, o.feedback
        self.weights = Path(o.weights) if o.weights else weights_path(task.id)
        self.net, self.meta = load(self.weights, task)
        self.gp = DiscrepancyGP(task.action_space.dim)
        self.landing = LandingGP(task.action_space.dim)
        self._variance = float(self.meta.get("val_loss", 0.05))  # the network's error on held-out contexts
        self._features: torch.Tensor | None = None
        self._image = np.zeros((self.net.image, self.net.image, 3), dtype=np.uint8)
        self._renderer: Any = None  # the fine simulator draws the scene the network looks at

    def _start(self, context: Context) -> None:
        if self._renderer is None:
            self._renderer = make_simulator("pybullet")
        self._image = self._renderer.render(self.task, context, self.net.image)
        with torch.no_grad():
            self._features = self.net.encode(torch.from_numpy(self._image)[None])
        self.gp.reset()
        self.landing.reset()

    def _predict(self, unit: np.ndarray) -> np.ndarray:
        assert self._features is not None
        with torch.no_grad():
            predicted = self.net.score(self._features, torch.from_numpy(unit).float()[None])[0].double().numpy()
        if not np.isfinite(predicted).all():
            row = int(np.flatnonzero(~np.isfinite(predicted))[0])
            raise SimulationError(
                f"planner {self.id!r}: the network in {self.weights} predicted a non-finite "
                f"reward for action {self.task.action_space.to_dict(self.task.action_space.denormalise(unit[row]))}"
            )
        return predicted

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        space = self.task.action_space
        unit = rng.random((self.samples, space.dim))
        predicted = self._predict(unit)
        if self.adapt and self.feedback == "landing" and len(self.landing):
            assert self.context is not None
            fused, std = self.landing.fuse(unit, self.context, predicted, self._variance)
            mean = fused - predicted
        else:
            mean, std = self.gp.predict(unit) if self.adapt else (np.zeros(len(unit)), np.zeros(len(unit)))
        values = predicted + mean + math.sqrt(self.beta) * std
        best = int(np.argmax(values))
        self.report = PlanReport(
            candidates=space.denormalise(unit),
            values=values,
            chosen=best,
            predicted_reward=float(predicted[best]),
            scalars={"gp_mean": float(mean[best]), "gp_std": float(std[best])},
            images={"scene": self._image},
        )
        return space.denormalise(unit[best])

    def _observe(self, observation: Observation) -> None:
        if not self.adapt:
            return
        unit = self.task.action_space.normalise(np.array([o.action for o in self.history]))
        if self.feedback == "landing":
            self.landing.set_data(unit, self.history)
            return
        real = np.array([o.score.reward for o in self.history])
        self.gp.set_data(unit, real - self._predict(unit))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
