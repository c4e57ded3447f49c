"""Where a run's numbers came from: versions, commit, resolved options, weight hashes, start time, machine.

``run.json`` and every line of a sweep's ``sweeps.jsonl`` carry one :func:`provenance` object, so a report prints
the environment its results were made in, not the one it is read in.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import logging
import os
import platform
import subprocess
import time
from collections.abc import Iterable, Iterator, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "phyplan", "torch", "pybullet", "gpytorch", "numpy", "pydantic", "pluggy", "rerun-sdk", "gymnasium",
    "stable-baselines3", "matplotlib", "ray",
)  # fmt: skip
_PACKAGE_DIR = Path(__file__).resolve().parents[1]

# open collections of the weight files read (path -> sha256), filled by phyplan.core.weights.load_weights
_collectors: list[dict[str, str]] = []


@contextlib.contextmanager
def collect_weights() -> Iterator[dict[str, str]]:
    """Within the block, the returned dict fills with every weight file read (path -> sha256 of what was read)."""
    found: dict[str, str] = {}
    _collectors.append(found)
    try:
        yield found
    finally:
        _collectors.remove(found)


def note_weights(path: str | Path) -> None:
    """Record the sha256 of a weight file just read (by its path inside the package where it is one)."""
    path = Path(path).resolve()
    key = str(path.relative_to(_PACKAGE_DIR)) if path.is_relative_to(_PACKAGE_DIR) else str(path)
    digest = sha256(path)
    for found in _collectors:
        found[key] = digest
    logging.getLogger(__name__).debug("read weights %s (sha256 %s)", key, digest[:12])


def version() -> str:
    """PhyPlan's version, from the installed distribution's metadata (pyproject.toml is the one source)."""
    try:
        return metadata.version("phyplan")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def git_commit(where: Path = _PACKAGE_DIR) -> str | None:
    """The commit of the checkout ``where`` lies in (``+dirty`` with local changes), or None outside one."""
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def package_versions(names: Iterable[str] = PACKAGES) -> dict[str, str]:
    """Installed versions of ``names``; packages that are not installed are left out."""
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return found


def machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
    }


def _jsonable(value: Any) -> Any:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return repr(value)
    return value


def resolved_options(kind: str, id: str, options: Mapping[str, Any], registry: Any = None) -> dict[str, Any]:
    """A plugin's constructor options as it is built: its signature's defaults, then a preset's, then ``options``."""
    from phyplan.core.registry import get_registry

    reg = registry or get_registry()
    try:
        cls = reg.load(kind, id)
        preset = dict(reg.get(kind, id).options)
        params = inspect.signature(cls).parameters.values()
    except Exception:  # an unloadable plugin fails later with its own error; provenance keeps what it was given
        return {k: _jsonable(v) for k, v in options.items()}
    defaults = {
        p.name: p.default
        for p in params
        if p.default is not inspect.Parameter.empty and p.kind is not inspect.Parameter.VAR_KEYWORD
    }
    return {k: _jsonable(v) for k, v in {**defaults, **preset, **options}.items()}


def shipped_weights() -> dict[str, str]:
    """sha256 of every weight file shipped in the package, by path relative to it."""
    return {
        str(p.relative_to(_PACKAGE_DIR)): sha256(p) for p in sorted(_PACKAGE_DIR.glob("plugins/**/weights/**/*.pt"))
    }


def provenance(
    *,
    planners: Mapping[str, dict[str, Any]] | None = None,
    simulator: dict[str, Any] | None = None,
    weights: Mapping[str, str] | None = None,
    started: float | None = None,
) -> dict[str, Any]:
    """The provenance object written with results.

    ``planners``: label -> resolved options; ``simulator``: ``{"id": ..., "options": ...}``; ``weights``: weight
    file -> sha256 (from :func:`collect_weights` or :func:`shipped_weights`).
    """
    return {
        "phyplan": version(),
        "commit": git_commit(),
        "packages": package_versions(),
        "planners": dict(planners or {}),
        "simulator": simulator or {},
        "weights": dict(weights or {}),
        "started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "machine": machine(),
    }


def describe(prov: Mapping[str, Any]) -> list[str]:
    """Markdown bullet lines of a provenance object, for reports."""
    packages = ", ".join(f"{k} {v}" for k, v in prov.get("packages", {}).items())
    m = prov.get("machine", {})
    lines = [
        f"- phyplan {prov.get('phyplan', '?')}, commit {prov.get('commit') or 'not a git checkout'}, "
        f"started {prov.get('started_at', '?')}",
        f"- packages: {packages}",
        f"- machine: {m.get('platform', '?')}, Python {m.get('python', '?')}, {m.get('cpus', '?')} CPU cores",
    ]
    sim = prov.get("simulator") or {}
    if sim:
        lines.append(f"- simulator {sim.get('id')}: {json.dumps(sim.get('options', {}), sort_keys=True)}")
    for label, options in (prov.get("planners") or {}).items():
        lines.append(f"- planner {label}: {json.dumps(options, sort_keys=True)}")
    weights = prov.get("weights") or {}
    if weights:
        lines.append(
            f"- weights ({len(weights)} files): "
            + ", ".join(f"`{Path(k).name}` {v[:12]}" for k, v in sorted(weights.items()))
        )
    return lines
