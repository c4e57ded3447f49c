"""A fine simulator whose outcomes are what a camera saw: skill training data from perception (``--perception``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome
from phyplan.perception.camera import framing_camera
from phyplan.perception.perceiver import Perceiver


class PerceivedSimulator(Simulator):
    """pybullet rollouts, each filmed and perceived: the piece's and the other bodies' tracks come from the frames.

    Each rollout gets a camera straight above the places its bodies pass through (:func:`framing_camera`), filming
    at ``fps`` (default: every simulated step, a high-speed camera, so that data generators that look at single
    steps still work); ``depth_noise`` (m) and ``pixel_noise`` are the sensor's, drawn from ``seed``. Landing point,
    event and time are the rollout's own: only the tracks are perceived.
    """

    id = "pybullet-perceived"
    fidelity = "fine"

    def __init__(
        self,
        perception: str = "color",
        fps: float | None = None,
        width: int = 320,
        height: int = 240,
        depth_noise: float = 0.0,
        pixel_noise: float = 0.0,
        seed: int = 0,
    ):
        from phyplan.plugins.simulators.pybullet_sim import PybulletSimulator

        if fps is not None and not float(fps) > 0:
            raise ValueError(f"fps must be positive (or None: every simulated step), got {fps!r}")
        self.perception, self.fps, self.seed = perception, (math.inf if fps is None else float(fps)), int(seed)
        self.size, self.noise = (int(width), int(height)), (float(depth_noise), float(pixel_noise))
        self.inner = PybulletSimulator()
        self._perceivers: dict[str, Perceiver] = {}
        self._count = 0

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        perceiver = self._perceivers.get(task.id)
        if perceiver is None or perceiver.task is not task:
            if perceiver is not None:
                perceiver.close()
            perceiver = self._perceivers[task.id] = Perceiver(task, self.perception, seed=self.seed)
        outcomes = []
        for action, outcome in zip(actions, self.inner.rollout(task, context, actions), strict=True):
            points = np.concatenate([outcome.piece.positions, *[t.positions for t in outcome.tracks.values()]])
            fps = self.fps if math.isfinite(self.fps) else 30.0
            camera = framing_camera(task, points, fps=fps, width=self.size[0], height=self.size[1])
            camera = replace(camera, depth_noise=self.noise[0], pixel_noise=self.noise[1])
            self._count += 1
            seen, _ = perceiver.perceive_outcome(
                context, action, outcome, camera=camera, fps=self.fps, key=(self._count,)
            )
            outcomes.append(replace(seen, landing=outcome.landing))
        return outcomes

    def close(self) -> None:
        for perceiver in self._perceivers.values():
            perceiver.close()
        self._perceivers = {}
        self.inner.close()
