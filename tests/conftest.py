"""Shared fixtures: the built-in tasks, one pybullet simulator per session, and fake plugin distributions."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from phyplan.taskfile.task import load_task

from phyplan.core import Task, make_simulator

BUILTIN_TASKS = ("launch", "slide", "bounce", "bridge")


@pytest.fixture(scope="session")
def tasks() -> dict[str, Task]:
    return {name: load_task(name) for name in BUILTIN_TASKS}


@pytest.fixture(scope="session")
def sim():
    simulator = make_simulator("pybullet")
    yield simulator
    simulator.close()


def write_task(tmp_path: Path, text: str, name: str = "task.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def fake_distribution(site: Path, dist: str, modules: dict[str, str], entry_points: dict[str, str]) -> None:
    """Lay out an installed distribution (dist-info + modules) under ``site`` without pip."""
    info = site / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    eps = "\n".join(f"{name} = {target}" for name, target in entry_points.items())
    (info / "entry_points.txt").write_text(f"[phyplan]\n{eps}\n")
    for module, source in modules.items():
        (site / f"{module}.py").write_text(textwrap.dedent(source))
