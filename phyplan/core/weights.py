"""Weights files: a tensor file (``torch.save`` of a state_dict) and a JSON sidecar, both written atomically
and read back with ``weights_only=True``. Every failure names the file and what was wrong."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phyplan.core.errors import SimulationError, WeightsError
from phyplan.run.provenance import note_weights

if TYPE_CHECKING:
    import torch

    from phyplan.core.task import Task


def atomic_write(path: Path, write: Any) -> None:
    """Write a file through a temporary sibling and rename it, so a crash never leaves half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def meta_path(path: Path) -> Path:
    """The JSON sidecar of a tensor file: ``name.pt`` -> ``name.pt.json``."""
    return path.with_suffix(path.suffix + ".json")


def save_weights(path: str | Path, meta: Mapping[str, Any], state: Mapping[str, torch.Tensor]) -> None:
    """Write ``path`` (tensors) and ``path.json`` (``meta``), each atomically."""
    import torch

    path = Path(path)
    atomic_write(path, lambda fh: torch.save(dict(state), fh))
    atomic_write(meta_path(path), lambda fh: fh.write(json.dumps(meta, indent=2, sort_keys=True).encode()))


def load_weights(
    path: str | Path, expect: Mapping[str, Any] | None = None, *, hint: str | None = None
) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """The (meta, state) that :func:`save_weights` wrote; each ``expect`` key must match in the meta. ``hint`` says
    how to make a missing file."""
    import torch

    path = Path(path)
    sidecar = meta_path(path)
    for p in (path, sidecar):
        if not p.is_file():
            raise WeightsError(f"{p}: weights file not found ({hint or 'regenerate it or check the path'})")
    try:
        meta = json.loads(sidecar.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise WeightsError(f"{sidecar}: corrupt weights config ({exc})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("config", {}), dict):
        raise WeightsError(f"{sidecar}: corrupt weights config (expected a JSON object with a 'config' object)")
    for key, want in (expect or {}).items():
        if meta.get(key) != want:
            raise WeightsError(f"{sidecar}: {key} is {meta.get(key)!r}, but this code expects {want!r}")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:
        raise WeightsError(f"{path}: corrupt weights file ({type(exc).__name__}: {exc})") from None
    if not isinstance(state, dict):
        raise WeightsError(f"{path}: corrupt weights file (expected a state_dict, found {type(state).__name__})")
    note_weights(path)
    return meta, state


def restore(module: torch.nn.Module, state: Mapping[str, torch.Tensor], path: str | Path, what: str) -> Any:
    """``module`` with ``state`` loaded, in eval mode; a state that does not fit names the file and ``what``."""
    try:
        module.load_state_dict(state)
    except RuntimeError as exc:
        raise WeightsError(f"{path}: weights do not match {what} ({exc})") from None
    return module.eval()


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
