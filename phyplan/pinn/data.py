"""Helpers for skill data generators: scenes built in code, rolled out in the fine simulator."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from phyplan.core.errors import PerceptionError
from phyplan.core.factory import make_simulator
from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Outcome
from phyplan.taskfile.schema import validate_task_dict

PIECE_COLOR = (30, 90, 220)


def data_task(
    name: str,
    objects: list[dict[str, Any]],
    piece: str,
    actions: list[dict[str, Any]],
    *,
    latents: Sequence[dict[str, Any]] = (),
    landing: Sequence[str] = (),
    max_time: float = 4.0,
    ignore: Sequence[tuple[str, str]] = (),
    physics: Mapping[str, Any] | None = None,
) -> Task:
    """A task for data generation: the given objects, a marker goal far away, no context distribution to speak of.

    ``physics`` sets more of the physics block (it overrides ``max_time``). The piece is drawn in its own colour
    (unless it has one), so that a camera can tell it apart (``--perception``).
    """
    objects = [{"color": list(PIECE_COLOR), **o} if o["name"] == piece else o for o in objects]
    spec = {
        "name": name,
        "physics": {"max_time": max_time, **(physics or {})},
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
) -> list[Outcome | None]:
    """Roll out one action per row, each with its own latent values, in the fine simulator.

    With a simulator whose tracks a camera observed, a rollout whose piece the camera could not follow is None (a
    lost measurement, to be skipped), not an error that ends the data generation."""
    own = simulator is None
    sim = simulator if simulator is not None else make_simulator("pybullet")
    try:
        base = task.context(0, 0)
        contexts = [base] * len(actions) if latents is None else [base.with_latents(lat) for lat in latents]
        if len(contexts) != len(actions):
            raise ValueError(f"{len(actions)} actions but {len(contexts)} latent settings")
        if not sim.observed:
            if latents is None:
                return list(sim.rollout(task, base, actions))
            return [sim.rollout(task, c, a)[0] for a, c in zip(actions, contexts, strict=True)]
        seen: list[Outcome | None] = []
        for a, c in zip(actions, contexts, strict=True):
            try:
                seen.append(sim.rollout(task, c, a[None])[0])
            except PerceptionError:
                seen.append(None)
        return seen
    finally:
        if own:
            sim.close()


def uniform(
    rng: np.random.Generator, ranges: Mapping[str, tuple[float, float]], names: Sequence[str], n: int
) -> dict[str, np.ndarray]:
    """``n`` uniform draws of each named parameter within its range."""
    return {k: rng.uniform(ranges[k][0], ranges[k][1], n) for k in names}


def observed(simulator: Simulator | None) -> bool:
    """Whether ``simulator``'s tracks are a camera's observations (see :attr:`Simulator.observed`)."""
    return bool(simulator is not None and simulator.observed)


def free_flight(
    times: np.ndarray, positions: np.ndarray, at: float, gravity: float = 9.8
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity at ``at`` of the free flight (x, y uniform, z under ``gravity``) that fits the
    positions (n >= 2) seen at ``times`` best in least squares."""
    t = np.asarray(times, dtype=np.float64) - at
    lhs = np.stack([np.ones_like(t), t], axis=1)
    rhs = np.array(positions, dtype=np.float64)
    rhs[:, 2] += 0.5 * gravity * t**2
    (p, v), *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return p, v


def first_impact(
    times: np.ndarray,
    positions: np.ndarray,
    *,
    gravity: float = 9.8,
    tolerance: float = 0.005,
    after: float = 0.1,
    least: int = 3,
) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The first impact in a track seen by a camera: its time and the velocities just before and just after it.

    The impact lies before the first of two frames in a row that depart from the free flight fitted to all frames
    before them, by more than ``tolerance`` (m) or three standard errors of the fit's prediction of that frame
    (the noise estimated from the fit's residual), whichever is larger, so that noisy frames do not fake an
    impact. The frame before the departure may straddle the impact and is left out; a free flight is fitted to the
    frames before it (at least ``least``, >= 3) and one to the frames after, up to ``after`` seconds on (at least
    2). The impact is where the two flights meet, and each flight's velocity there is the measurement. None when
    the track shows no impact or too few frames either side.
    """
    least = max(int(least), 3)
    times, positions = np.asarray(times, dtype=np.float64), np.asarray(positions, dtype=np.float64)
    for k in range(least + 1, len(times) - 1):
        p, v = free_flight(times[:k], positions[:k], times[k], gravity)
        fitted = _flight(p, v, times[:k] - times[k], gravity)
        # three standard errors of predicting each frame from the fit (noise estimated from its residual)
        noise = np.sum((positions[:k] - fitted) ** 2) / (k - 2)  # per frame, all three axes
        t, mean = times[k : k + 2], times[:k].mean()
        spread = 3 * np.sqrt(noise * (1 + 1 / k + (t - mean) ** 2 / np.sum((times[:k] - mean) ** 2)))
        ahead = _flight(p, v, t - times[k], gravity)
        if (np.linalg.norm(positions[k : k + 2] - ahead, axis=1) > np.maximum(tolerance, spread)).all():
            break
    else:
        return None
    before = np.arange(k - 1)
    post = np.arange(k, len(times))[times[k:] <= times[k] + after]
    if len(before) < least or len(post) < 2:
        return None
    candidates = np.linspace(times[k - 2], times[k], 81)
    gaps = [
        np.linalg.norm(
            free_flight(times[before], positions[before], t, gravity)[0]
            - free_flight(times[post], positions[post], t, gravity)[0]
        )
        for t in candidates
    ]
    t_hit = float(candidates[int(np.argmin(gaps))])
    _, v_before = free_flight(times[before], positions[before], t_hit, gravity)
    _, v_after = free_flight(times[post], positions[post], t_hit, gravity)
    return t_hit, v_before, v_after


def _flight(p: np.ndarray, v: np.ndarray, dt: np.ndarray, gravity: float) -> np.ndarray:
    """Positions (n, 3) of the free flight through ``p`` with velocity ``v``, ``dt`` seconds on."""
    out = p + np.outer(dt, v)
    out[:, 2] -= 0.5 * gravity * dt**2
    return out
