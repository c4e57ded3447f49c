"""Hill climbing: the first trial is random; later ones perturb the best action so far."""

from __future__ import annotations

import numpy as np

from phyplan.core import Planner


class HillClimb(Planner):
    id = "hill-climb"

    def __init__(self, task, step: float = 0.2, shrink: float = 0.6):
        super().__init__(task)
        self.step, self.shrink = float(step), float(shrink)

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        space = self.task.action_space
        if not self.history:
            return space.sample(rng)
        best = max(self.history, key=lambda o: o.score.reward)
        sigma = self.step * self.shrink ** (len(self.history) - 1)
        unit = space.normalise(best.action) + rng.normal(0.0, sigma, space.dim)
        return space.denormalise(np.clip(unit, 0.0, 1.0))
