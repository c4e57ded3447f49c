"""Robot execution: simulated Franka Panda arms carry out each real trial's action (``phyplan run --robot``).

This package extends the pybullet backend (the ``pybullet-robot`` simulator plugin builds its scenes with the
``pybullet`` plugin's :class:`~phyplan.plugins.simulators.pybullet.engine.Engine` and drives the arms in the same
client), so it depends on that plugin's internals by design; everything else reaches pybullet only through
:mod:`phyplan.core` (``make_simulator``, :class:`~phyplan.core.simulator.Studio`)."""

from phyplan.plugins.simulators.pybullet.robot.execution import Execution
from phyplan.plugins.simulators.pybullet.robot.executor import Executor

__all__ = ["Execution", "Executor"]
