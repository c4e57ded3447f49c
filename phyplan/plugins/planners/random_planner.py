"""The random baseline: each trial an action drawn uniformly within the bounds."""

from __future__ import annotations

import numpy as np

from phyplan.core.planner import Planner


class RandomPlanner(Planner):
    """Uniform in bounds; seeded through the generator the runner passes."""

    id = "random"

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        return self.task.action_space.sample(rng)
