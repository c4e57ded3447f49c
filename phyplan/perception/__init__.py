"""Perception: simulated RGB-D cameras and the perception step for planners and skill data (the built-in colour
detector is the ``color`` plugin). The perception plugins' interface
(:class:`~phyplan.perception.detection.Perception`) lives in :mod:`phyplan.perception.detection`."""

from phyplan.perception.calibration import Camera
from phyplan.perception.camera import default_camera, following_camera, framing_camera
from phyplan.perception.detection import Appearance, Detection, Frame, Perception, appearances
from phyplan.perception.perceiver import Perceiver, Seen

__all__ = [
    "Appearance",
    "Camera",
    "Detection",
    "Frame",
    "Perceiver",
    "Perception",
    "Seen",
    "appearances",
    "default_camera",
    "following_camera",
    "framing_camera",
]
