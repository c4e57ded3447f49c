"""The MuJoCo fine simulator backend: task scenes as MJCF (:mod:`.builders`), contact parameters mapped from the task
file's friction and restitution (:mod:`.contact`), rollouts and landing events (:mod:`.simulator`)."""

import os

# MuJoCo picks its OpenGL backend when first imported: headless EGL for the Studio's cameras, unless told otherwise
os.environ.setdefault("MUJOCO_GL", "egl")

from .simulator import MujocoSimulator

__all__ = ["MujocoSimulator"]
