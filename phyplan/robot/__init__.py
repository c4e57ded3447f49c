"""Robot execution: simulated Franka Panda arms carry out each real trial's action (``phyplan run --robot``)."""

from phyplan.robot.executor import Execution, Executor

__all__ = ["Execution", "Executor"]
