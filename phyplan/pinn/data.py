"""Helpers for skill data generators: scenes built in code, rolled out in the fine simulator."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from phyplan.core.factory import make_simulator
from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.taskspec import validate_task_dict
from phyplan.core.types import Outcome

PIECE_COLOR = (30, 90, 220)


def scene(
    name: str,
    objects: list[dict[str, Any]],
    piece: str,
    actions: list[dict[str, Any]],
    *,
    latents: Sequence[dict[str, Any]] = (),
    landing: Sequence[str] = (),
    max_time: float = 4.0,
    ignore: Sequence[tuple[str, str]] = (),
) -> Task:
    """A task for data generation: the given objects, a marker goal far away, no context distribution to speak of.

    The piece is drawn in its own colour (unless it has one), so that a camera can tell it apart (``--perception``).
    """
    objects = [{"color": list(PIECE_COLOR), **o} if o["name"] == piece else o for o in objects]
    spec = {
        "name": name,
        "physics": {"max_time": max_time},
        "objects": [*objects, {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.0, "collide": False}],
        "piece": piece,
        "goal": "goal",
        "actions": actions,
        "latents": list(latents),
        "ignore_collisions": [list(p) for p in ignore],
        "context": {"goal": {"polar": {"angle": [0, 1], "distance": [50, 60]}}},
        "scoring": {"landing_surfaces": list(landing)},
    }
    return Task(validate_task_dict(spec, f"<{name} data scene>"))


def rollouts(
    task: Task,
    actions: np.ndarray,
    latents: Sequence[Mapping[str, float]] | None = None,
    simulator: Simulator | None = None,
) -> list[Outcome]:
    """Roll out one action per row, each with its own latent values, in the fine simulator."""
    own = simulator is None
    sim = simulator if simulator is not None else make_simulator("pybullet")
    try:
        base = task.context(0, 0)
        if latents is None:
            return sim.rollout(task, base, actions)
        return [sim.rollout(task, base.with_latents(lat), a)[0] for a, lat in zip(actions, latents, strict=True)]
    finally:
        if own:
            sim.close()


def uniform(
    rng: np.random.Generator, ranges: Mapping[str, tuple[float, float]], names: Sequence[str], n: int
) -> dict[str, np.ndarray]:
    """``n`` uniform draws of each named parameter within its range."""
    return {k: rng.uniform(ranges[k][0], ranges[k][1], n) for k in names}
