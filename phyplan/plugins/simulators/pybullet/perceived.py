"""A fine simulator whose outcomes are what a camera saw: skill training data from perception (``--perception``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from phyplan.core.errors import PerceptionError
from phyplan.core.factory import make_simulator
from phyplan.core.simulator import Simulator, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome
from phyplan.perception.camera import framing_camera
from phyplan.perception.perceiver import Perceiver


class PerceivedSimulator(Simulator):
    """pybullet rollouts, each filmed and perceived: the piece's and the other bodies' tracks come from the frames.

    Each moving body is filmed by a tracking camera at ``fps`` (:meth:`Perceiver.follow`): ``width`` × ``height``
    pixels over ``view`` metres, re-aimed every frame from the body's last sightings, as a lab films a rig;
    ``depth_noise`` (m) and ``pixel_noise`` are the sensor's, drawn from ``seed``. A body the camera loses is found
    again with a wide camera over the whole rollout. Landing point, event and time are the rollout's own: only the
    tracks are perceived. A body that cannot be tracked at all is left out of ``tracks``; the piece must be.
    """

    id = "pybullet-perceived"
    fidelity = "fine"
    observed = True

    def __init__(
        self,
        perception: str = "color",
        fps: float = 60.0,
        width: int = 160,
        height: int = 120,
        view: float = 0.6,
        depth_noise: float = 0.0,
        pixel_noise: float = 0.0,
        seed: int = 0,
    ):
        if not (math.isfinite(float(fps)) and float(fps) > 0):
            raise ValueError(f"fps must be a positive frame rate, got {fps!r}")
        if not float(view) > 0:
            raise ValueError(f"view must be a positive width in metres, got {view!r}")
        self.perception, self.fps, self.view, self.seed = perception, float(fps), float(view), int(seed)
        self.size, self.noise = (int(width), int(height)), (float(depth_noise), float(pixel_noise))
        self.inner = make_simulator("pybullet")
        self._perceivers: dict[str, Perceiver] = {}
        self._count = 0

    def _perceiver(self, task: Task) -> Perceiver:
        perceiver = self._perceivers.get(task.id)
        if perceiver is None or perceiver.task is not task:
            if perceiver is not None:
                perceiver.close()
            perceiver = self._perceivers[task.id] = Perceiver(task, self.perception, seed=self.seed)
        return perceiver

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        perceiver = self._perceiver(task)
        outcomes = []
        for action, outcome in zip(actions, self.inner.rollout(task, context, actions), strict=True):
            self._count += 1
            points = np.concatenate([outcome.piece.positions, *[t.positions for t in outcome.tracks.values()]])
            wide = framing_camera(task, points, fps=self.fps)
            bodies = {task.spec.piece: outcome.piece, **outcome.tracks}
            seen = {}
            for i, (name, truth) in enumerate(bodies.items()):
                try:
                    seen[name] = perceiver.follow(
                        context, action, outcome, name, start=truth.positions[0], fps=self.fps, wide=wide,
                        view=self.view, size=self.size, noise=self.noise, key=(self._count, i),
                    )  # fmt: skip
                except PerceptionError:
                    if name == task.spec.piece:
                        raise
            piece = seen.pop(task.spec.piece)
            outcomes.append(replace(outcome, piece=piece, tracks=seen))
        return outcomes

    def studio(self, task: Task) -> Studio:
        return self.inner.studio(task)

    def close(self) -> None:
        for perceiver in self._perceivers.values():
            perceiver.close()
        self._perceivers = {}
        self.inner.close()
