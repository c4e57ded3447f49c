"""A fine simulator whose outcomes are what a camera saw: skill training data from perception (``--perception``)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from pydantic import Field

from phyplan.core.errors import PerceptionError
from phyplan.core.factory import make_simulator
from phyplan.core.options import PluginOptions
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

    class Options(PluginOptions):
        perception: str = Field("color", description="the perception plugin that finds the objects in a frame")
        fps: float = Field(60.0, gt=0, description="frames per second of the tracking camera")
        width: int = Field(160, ge=1, description="frame width (pixels)")
        height: int = Field(120, ge=1, description="frame height (pixels)")
        view: float = Field(0.6, gt=0, description="width of the tracking camera's view (m)")
        depth_noise: float = Field(0.0, ge=0, description="the sensor's depth noise (std, m)")
        pixel_noise: float = Field(0.0, ge=0, description="the sensor's pixel noise (std)")
        seed: int = Field(0, ge=0, description="seed of the noise")

    def __init__(self, **options: Any):
        o = self.Options(**options)
        self.perception, self.fps, self.view, self.seed = o.perception, o.fps, o.view, o.seed
        self.size, self.noise = (o.width, o.height), (o.depth_noise, o.pixel_noise)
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
