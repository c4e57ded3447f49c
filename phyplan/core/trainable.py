"""The Trainable protocol: a plugin whose model is trained offline and shipped as a weights file per task.

``phyplan baselines train ID`` finds the plugin ``ID`` through the registry and, if its class is
:class:`Trainable`, trains it on each task with the budget its ``TrainOptions`` declare and saves the weights where
the plugin loads them from (or ``--out``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

from pydantic import BaseModel

from phyplan.core.task import Task


@runtime_checkable
class Trainable(Protocol):
    """What a plugin class offers to ``phyplan baselines train``: class attributes, so nothing is built."""

    TrainOptions: ClassVar[type[BaseModel]]
    """The training budget (e.g. rollouts, epochs), declared like a plugin's options."""

    @staticmethod
    def weights_path(task_id: str) -> Path:
        """Where the shipped weights for task ``task_id`` are (and where the plugin loads them from by default)."""
        ...

    @staticmethod
    def train(task: str, *, seed: int, progress: bool, **budget: Any) -> tuple[Any, dict[str, Any]]:
        """Train on ``task`` (a plugin id or task file); the model and what it cost (``rollouts``, ``seconds``)."""
        ...

    @staticmethod
    def save(model: Any, path: Path, task: Task, info: Mapping[str, Any]) -> None:
        """Write ``model`` and ``info`` to ``path``, atomically."""
        ...

    @staticmethod
    def load(path: Path, task: Task) -> tuple[Any, dict[str, Any]]:
        """The model in ``path`` for ``task``, and what it was trained on."""
        ...
