"""The Perception interface: object positions from RGB-D frames and the camera's calibration, nothing else.

A perception plugin never sees the simulator: it gets :class:`Frame` objects (pixels, metric depth, calibration,
time) and the :class:`Appearance` of the scene's objects as the task file declares them (colour, size), and returns
:class:`Detection` objects. Tracks over a rollout follow from the detections by numerical differentiation.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from phyplan.core.errors import PerceptionError
from phyplan.core.factory import make_plugin
from phyplan.core.registry import Registry
from phyplan.core.types import Track

if TYPE_CHECKING:
    from phyplan.core.task import Task
    from phyplan.perception.calibration import Camera


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB-D image: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) metres along the optical axis, at ``time`` (s)."""

    camera: Camera
    rgb: np.ndarray
    depth: np.ndarray
    time: float = 0.0


@dataclass(frozen=True, slots=True)
class Appearance:
    """What the task file says an object looks like: its colour, and how far its reference point lies behind the
    mean of its visible surface along the viewing ray (a sphere: 2r/3; a box or puck seen from above: half its
    height; a goal: its plate). A wedge is found where the centroid of its slope is, half its height straight above
    its position (the footprint's centre), whatever its yaw."""

    name: str
    color: tuple[int, int, int]
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Detection:
    """A located object: its position (world, m), its pixel count, mask and box (u0, v0, u1, v1 in pixels)."""

    name: str
    position: np.ndarray
    pixels: int
    box: tuple[int, int, int, int]
    mask: np.ndarray


def appearances(task: Task) -> list[Appearance]:
    """Every object of the task, as a camera would know it from the task file (never from a simulator)."""
    return [Appearance(obj.name, obj.color, float(obj.look_offset)) for obj in task.spec.objects]


def differentiate(times: np.ndarray, points: np.ndarray) -> Track:
    """A track from positions seen at ``times`` (n >= 2): velocities by central differences (one-sided at the ends)."""
    return Track(times, points, np.gradient(points, times, axis=0))


class Perception(ABC):
    """Locates named objects in RGB-D frames. Subclasses implement :meth:`detect`."""

    id: ClassVar[str] = ""

    @abstractmethod
    def detect(self, frame: Frame, scene: Sequence[Appearance], names: Sequence[str]) -> dict[str, Detection]:
        """Detections of the objects ``names`` (all of the scene's objects are listed in ``scene``); an object that
        cannot be seen is left out."""

    def locate(self, frame: Frame, scene: Sequence[Appearance], names: Sequence[str]) -> dict[str, Detection]:
        """Like :meth:`detect`, but an object that cannot be seen raises PerceptionError naming camera and object."""
        found = self.detect(frame, scene, names)
        missing = [n for n in names if n not in found]
        if missing:
            cam = frame.camera
            raise PerceptionError(
                f"camera {cam.name!r} (at {np.round(cam.position, 3).tolist()}, {cam.width}x{cam.height}) cannot see "
                f"{', '.join(repr(m) for m in missing)} at t={frame.time:.3f} s; move the camera (`cameras:` in the "
                "task file) so that it views the object unoccluded, or give the object a colour no other object has"
            )
        return found

    def track(self, frames: Sequence[Frame], scene: Sequence[Appearance], name: str) -> Track:
        """The object's positions over the frames where it is seen, velocities by central differences."""
        times, points = [], []
        for frame in frames:
            found = self.detect(frame, scene, [name])
            if name in found:
                times.append(frame.time)
                points.append(found[name].position)
        if len(points) < 2:
            cam = frames[0].camera if frames else None
            where = f"camera {cam.name!r}" if cam is not None else "no camera"
            raise PerceptionError(
                f"{where} saw {name!r} in {len(points)} of {len(frames)} frames; a track needs at least 2"
            )
        return differentiate(np.array(times), np.array(points))

    def close(self) -> None:
        """Release resources. Safe to call twice."""


def make_perception(id: str, registry: Registry | None = None, **options: Any) -> Perception:
    """The perception plugin ``id`` built with its checked ``options``."""
    return make_plugin("perception", Perception, id, registry, **options)
