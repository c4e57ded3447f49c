"""The pybullet backend: the engine and its builder table (:mod:`.engine`), the ``pybullet`` fine simulator
(:mod:`.simulator`), the camera studio (:mod:`.studio`) and the ``pybullet-perceived`` simulator (:mod:`.perceived`).

Plugins are registered by string target (``phyplan.plugins.builtin``), so importing this package imports pybullet
but not the perceived simulator's perception stack."""

from .engine import BUILDERS, Builder, Engine, build, build_scene, make_body, set_dynamics
from .simulator import PybulletSimulator
from .studio import PybulletStudio

__all__ = [
    "BUILDERS",
    "Builder",
    "Engine",
    "PybulletSimulator",
    "PybulletStudio",
    "build",
    "build_scene",
    "make_body",
    "set_dynamics",
]
