"""The MuJoCo fine simulator backend: task scenes as MJCF (:mod:`.builders`), contact parameters mapped from the task
file's friction and restitution (:mod:`.contact`), rollouts and landing events (:mod:`.simulator`)."""

from .simulator import MujocoSimulator

__all__ = ["MujocoSimulator"]
