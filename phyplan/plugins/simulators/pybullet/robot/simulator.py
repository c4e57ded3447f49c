"""The ``pybullet-robot`` fine simulator: the task's arms carry out each action in the scene's pybullet world."""

from __future__ import annotations

import numpy as np

from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome
from phyplan.plugins.simulators.pybullet.robot.executor import Executor


class RobotSimulator(Simulator):
    """Every rollout is executed by the task's Franka Panda arms (``robots:`` in the task file).

    The arms and the scene share one pybullet world with contacts, built once per task and branched per trial;
    after the release the scene runs on with the arms in it. Each outcome carries the realised action
    (``Outcome.realised``) and the arms' motion and clearances (``Outcome.execution``) for the record.
    """

    id = "pybullet-robot"
    fidelity = "fine"

    def __init__(self) -> None:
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
        return [executor.trial(context, action) for action in actions]

    def close(self) -> None:
        if self._executor is not None:
            self._executor.close()
            self._executor = None
