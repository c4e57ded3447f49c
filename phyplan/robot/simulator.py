"""The ``pybullet-robot`` fine simulator: the task's arms carry out each action, then pybullet runs the scene."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome
from phyplan.plugins.simulators.pybullet_sim import Engine
from phyplan.robot.executor import Executor


class RobotSimulator(Simulator):
    """Every rollout is executed by the task's Franka Panda arms (``robots:`` in the task file).

    The arms are built once per task and branched per trial; the scene's physics after the release are the
    ``pybullet`` simulator's, started from the state the arms left. Each outcome carries the realised action
    (``Outcome.realised``) and the arms' motion (``Outcome.execution``) for the recording.
    """

    id = "pybullet-robot"
    fidelity = "fine"

    def __init__(self) -> None:
        self._engine: Engine | None = None
        self._executor: Executor | None = None
        self._key = ""

    def executor(self, task: Task) -> Executor:
        """The staging world of ``task``'s arms, built (and checked for reach) the first time."""
        key = task.spec.model_dump_json()
        if self._executor is None or key != self._key:
            if self._executor is not None:
                self._executor.close()
                self._executor = None
            self._executor, self._key = Executor(task), key
        return self._executor

    def prepare(self, task: Task) -> None:
        self.executor(task)

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        executor = self.executor(task)
        if self._engine is None:
            self._engine = Engine()
        outcomes = []
        for action in actions:
            done = executor.execute(context, action)
            outcome = self._engine.rollout(task, context, done.realised, placed=done.placed)
            outcomes.append(replace(outcome, realised=done.realised, execution=done))
        return outcomes

    def close(self) -> None:
        if self._executor is not None:
            self._executor.close()
            self._executor = None
        if self._engine is not None:
            self._engine.close()
            self._engine = None
