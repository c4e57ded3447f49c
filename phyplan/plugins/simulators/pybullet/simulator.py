"""The ``pybullet`` fine simulator plugin: batches of rollouts in an :class:`~.engine.Engine`, optionally spread
over worker processes, each with its own pybullet client."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from pydantic import Field

from phyplan.core.options import PluginOptions
from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome

from .engine import Engine
from .studio import PybulletStudio, render

_WORKER: Engine | None = None


def _worker_engine() -> Engine:
    global _WORKER
    if _WORKER is None:
        _WORKER = Engine()
    return _WORKER


def _worker_rollout(job: tuple[Task, Context, np.ndarray]) -> Outcome:
    return _worker_engine().rollout(*job)


def _worker_landing(job: tuple[Task, Context, np.ndarray]) -> tuple[float, float, float]:
    return _worker_engine().landing(*job).landing


class PybulletSimulator(Simulator):
    """The pybullet fine simulator. ``workers > 1`` spreads each batch over that many processes."""

    id = "pybullet"
    fidelity = "fine"

    class Options(PluginOptions):
        workers: int = Field(1, ge=1, description="processes a batch of rollouts is spread over (spawned on first use)")

    def __init__(self, **options: Any):
        self.workers = self.Options(**options).workers
        self._engine: Engine | None = None
        self._pool: ProcessPoolExecutor | None = None

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        if self.workers > 1 and len(actions) > 1:
            return self._spread(_worker_rollout, task, context, actions)
        return [self._local().rollout(task, context, a) for a in actions]

    def landings(self, task: Task, context: Context, actions: Sequence[float] | np.ndarray) -> np.ndarray:
        """Landing points from one reused scene per (task, latents) (:meth:`.Engine.landing`): about twice as fast
        as full rollouts, equal to them to float rounding (which a chaotic contact chain can amplify) and a function
        of the calls since this simulator was opened or closed."""
        batch = task.check_actions(actions)
        if self.workers > 1 and len(batch) > 1:
            return np.array(self._spread(_worker_landing, task, context, batch))
        return np.array([self._local().landing(task, context, a).landing for a in batch])

    def _spread(self, work: Callable[[Any], Any], task: Task, context: Context, actions: np.ndarray) -> list[Any]:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        jobs = [(task, context, a) for a in actions]
        return list(self._pool.map(work, jobs, chunksize=max(1, len(jobs) // (4 * self.workers))))

    def _local(self) -> Engine:
        if self._engine is None:
            self._engine = Engine()
        return self._engine

    def render(self, task: Task, context: Context, size: int = 64) -> np.ndarray:
        return render(self._local(), task, context, size)

    def studio(self, task: Task) -> PybulletStudio:
        return PybulletStudio(task)

    def close(self) -> None:
        if self._engine is not None:
            self._engine.close()
            self._engine = None
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
