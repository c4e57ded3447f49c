"""The high-fidelity planner: PhyPlan's search, with every rollout in the fine simulator (pybullet) instead of the
composed skills, so it shows what the skills cost in accuracy and save in time.

The fine simulator is conditioned on latent parameters like the skills are: nominal ones (``hifi-mcts-nominal``)
or, with ``infer_latents`` (``hifi-mcts``), PhyPlan's own point estimates from each observed track (the skill
chain's :meth:`~phyplan.core.Simulator.infer_latents`; PhyPlan's ``belief="point"``, since scoring candidates over
a posterior would multiply the fine model's cost), so it differs from ``phyplan`` with ``belief="point"`` in the
model of the search alone. On a task without latent parameters the two variants are the same planner.

The search's rollouts go through the fine simulator's ``landings`` (pybullet: one reused scene per context and
latent setting, see :meth:`phyplan.plugins.simulators.pybullet.engine.Engine.landing`); the fine model is closed at
the start of each context, so an episode's rollouts depend on its own calls alone (the same in a sweep's worker
and in a run of many contexts).

Search budget: ``samples`` (D) is 10 here, half of PhyPlan's 20, so that both variants run on all 50 contexts of
the four tasks on a shared 2-core machine (about half the fine rollouts); everything else is PhyPlan's
(``iterations`` 20, ``ucb``, ``beta``, ``refine``). ``--option samples=20`` gives PhyPlan's budget.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from pydantic import Field

from phyplan.core.factory import make_simulator
from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome
from phyplan.plugins.planners.phyplan_planner import PhyPlanPlanner


class _EstimatedBy:
    """A simulator whose latent estimates come from another one; everything else is the first one's."""

    def __init__(self, model: Simulator, estimator: Simulator):
        self._model, self._estimator = model, estimator

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def infer_latents(self, task: Task, context: Context, action: np.ndarray, outcome: Outcome) -> dict[str, float]:
        return self._estimator.infer_latents(task, context, action, outcome)

    def close(self) -> None:
        self._model.close()
        self._estimator.close()


class HifiMCTSPlanner(PhyPlanPlanner):
    """PhyPlan's tree search, GP correction and latent estimates over the fine simulator."""

    id = "hifi-mcts"

    class Options(PhyPlanPlanner.Options):
        simulator: str = Field("pybullet", description="the fine simulator the search scores actions with")
        samples: int = Field(10, ge=2, description="values drawn per tree level (D): half PhyPlan's, for time")

    def __init__(self, task: Task, **options: Any):
        super().__init__(task, **options)
        self._fine = self.model
        if self.options.infer_latents and task.spec.latents:  # without latents there is nothing to estimate
            coarse: dict[str, Any] = {"variant": self.options.skills, "data": self.options.skill_data or "truth"}
            self.model = cast(Simulator, _EstimatedBy(self.model, make_simulator("skills", **coarse)))

    def _start(self, context: Context) -> None:
        self._fine.close()  # a fresh fine model per context: its reused scene remembers the calls before
        super()._start(context)
