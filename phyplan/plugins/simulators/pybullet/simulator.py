"""The ``pybullet`` fine simulator plugin: batches of rollouts in an :class:`~.engine.Engine`, optionally spread
over worker processes, each with its own pybullet client."""

from __future__ import annotations

import multiprocessing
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


def _worker_rollout(job: tuple[Task, Context, np.ndarray]) -> Outcome:
    global _WORKER
    if _WORKER is None:
        _WORKER = Engine()
    return _WORKER.rollout(*job)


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
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
            jobs = [(task, context, a) for a in actions]
            return list(self._pool.map(_worker_rollout, jobs, chunksize=max(1, len(jobs) // (4 * self.workers))))
        return [self._local().rollout(task, context, a) for a in actions]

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
