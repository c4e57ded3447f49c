"""Tasks from task files: :func:`load_task` by a task plugin's id or a file's path, and where a task file's own skill
weights live."""

from __future__ import annotations

from pathlib import Path

from phyplan.core.errors import SimulationError
from phyplan.core.registry import Registry, get_registry
from phyplan.core.task import Task
from phyplan.taskfile.schema import load_task_spec


def load_task(name_or_path: str | Path, registry: Registry | None = None) -> Task:
    """A task by plugin id (``bridge``) or by the path of a task file (``my_task.yaml``), validated."""
    text = str(name_or_path)
    if not (text.endswith((".yaml", ".yml")) or Path(text).is_file()):
        text = str((registry or get_registry()).load("task", text))
    return Task(load_task_spec(text), text)


def weights_folder(task: Task) -> Path | None:
    """Where a task's own skill weights live: its file's ``skill_weights`` folder, else ``<file stem>.skills`` beside
    the task file (None for a task not read from a file)."""
    source = Path(task.source)
    if not source.is_file():
        return None
    return source.parent / (task.spec.skill_weights or f"{source.stem}.skills")


def task_weights(task: Task, skill_id: str, variant: str) -> Path | None:
    """The weights file of ``skill_id`` in the task's weights folder, if it holds one (the search path of
    ``phyplan skills train --cover``); a ``skill_weights`` folder the file names must exist."""
    folder = weights_folder(task)
    if folder is None:
        return None
    if task.spec.skill_weights and not folder.is_dir():
        raise SimulationError(f"{task.source}: skill_weights: no folder {folder}")
    path = folder / f"{skill_id}-{variant}.pt"
    return path if path.is_file() else None
