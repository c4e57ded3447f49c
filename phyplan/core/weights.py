"""Weights files: a tensor file (``torch.save`` of a state_dict) and a JSON sidecar, both written atomically
and read back with ``weights_only=True``. Every failure names the file and what was wrong."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phyplan.core.errors import WeightsError

if TYPE_CHECKING:
    import torch

#: called with the path of every weights file :func:`load_weights` reads (:mod:`phyplan.run.provenance` hashes them)
on_read: list[Callable[[Path], None]] = []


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
        raise WeightsError(f"{path}: corrupt weights file ({type(exc).__name__}; {hint or 'regenerate it'})") from None
    if not isinstance(state, dict):
        raise WeightsError(f"{path}: corrupt weights file (expected a state_dict, found {type(state).__name__})")
    for hook in on_read:
        hook(path)
    return meta, state
