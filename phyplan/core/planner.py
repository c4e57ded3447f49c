"""The Planner interface: a contextual bandit that proposes one action per real trial."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from phyplan.core.errors import ActionError
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, PlanReport


class Planner(ABC):
    """Proposes one action per trial for a context and learns from each outcome.

    The runner calls :meth:`start` once per context (the scene is reset between trials), then
    :meth:`propose` and :meth:`observe` once per trial. A planner sees the public context (goal and piece
    positions) and the outcomes, never the latent physical parameters. All randomness must come from the
    generator passed to :meth:`propose`, which the runner derives from (seed, context, trial): this is what
    makes runs deterministic and resumable.
    """

    id: ClassVar[str] = ""

    def __init__(self, task: Task, **options: Any):
        if options:
            raise TypeError(f"planner {self.id!r} takes no options, got {sorted(options)}")
        self.task = task
        self.context: Context | None = None
        self.history: list[Observation] = []
        self.report: PlanReport | None = None  # set by planners that can say what they considered

    def start(self, context: Context) -> None:
        """Begin a new context; forget the previous one."""
        self.context = context.public()
        self.history = []
        self.report = None
        self._start(self.context)

    def propose(self, rng: np.random.Generator) -> np.ndarray:
        """The action for the next real trial, as a vector in the task's action order."""
        if self.context is None:
            raise RuntimeError(f"planner {self.id!r}: call start(context) before propose()")
        action = self.task.check_actions(self._propose(rng), who=f"planner {self.id or type(self).__name__!r} proposed")
        if len(action) != 1:
            raise ActionError(f"planner {self.id!r} proposed {len(action)} actions; expected one")
        return action[0]

    def observe(self, observation: Observation) -> None:
        """Learn from the outcome of a real trial."""
        self.history.append(observation)
        self._observe(observation)

    def _start(self, context: Context) -> None:
        """Override to reset per-context state."""

    @abstractmethod
    def _propose(self, rng: np.random.Generator) -> np.ndarray: ...

    def _observe(self, observation: Observation) -> None:
        """Override to learn from an observation (it is already in ``self.history``)."""

    def close(self) -> None:
        """Release resources. Safe to call twice."""
