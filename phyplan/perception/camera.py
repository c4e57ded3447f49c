"""Where cameras go: a task's default camera, one framing a rollout, and a tracking camera's frame. The calibration
itself is :class:`phyplan.perception.calibration.Camera`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from phyplan.core.task import Task
from phyplan.perception.calibration import Camera
from phyplan.taskfile.scene import extent
from phyplan.taskfile.schema import CameraSpec


def camera_from_spec(spec: CameraSpec) -> Camera:
    """The camera a task file declares."""
    return Camera.look_at(
        spec.name, spec.position, spec.target, spec.up, width=spec.width, height=spec.height, fov=spec.fov,
        fx=spec.fx, fy=spec.fy, near=spec.near, far=spec.far, fps=spec.fps, depth_noise=spec.noise.depth,
        pixel_noise=spec.noise.pixel,
    )  # fmt: skip


def _top_down(
    name: str, box: tuple[float, float, float, float], floor: float, top: float, fps: float, width: int, height: int
) -> Camera:
    """A camera straight above the centre of ``box`` (x0, x1, y0, y1), high enough to see all of it at ``floor``
    and to stay clear of everything below ``top``."""
    fov = 60.0
    x0, x1, y0, y1 = box
    tan_v = math.tan(math.radians(fov) / 2)
    tan_h = tan_v * width / height
    above = max((x1 - x0) / 2 / tan_h, (y1 - y0) / 2 / tan_v)
    z = max(floor + above, top + 0.5)
    centre = ((x0 + x1) / 2, (y0 + y1) / 2)
    return Camera.look_at(
        name, (*centre, z), (*centre, floor), (0.0, 1.0, 0.0), width=width, height=height, fov=fov, near=0.05,
        far=z - floor + 1.0, fps=fps,
    )  # fmt: skip


def following_camera(
    at: Any, *, floor: float, fps: float, view: float = 0.6, standoff: float = 1.0, width: int = 160, height: int = 120
) -> Camera:
    """A camera ``standoff`` metres straight above ``at`` whose image spans ``view`` metres across at that depth:
    one frame of a tracking camera that is re-aimed at where a moving body is expected next."""
    at = np.asarray(at, dtype=np.float64)
    fov = 2 * math.degrees(math.atan(view * height / width / 2 / standoff))
    return Camera.look_at(
        "following", at + np.array([0.0, 0.0, standoff]), at, (0.0, 1.0, 0.0), width=width, height=height, fov=fov,
        near=0.05, far=standoff + max(float(at[2]) - floor, 0.0) + 1.0, fps=fps,
    )  # fmt: skip


def floor_and_top(task: Task) -> tuple[float, float]:
    spec = task.spec
    floors = [o.anchor[2] for o in spec.objects if o.ground]
    floor = min(floors) if floors else 0.0
    tops = [floor] + [obj.anchor[2] for obj in spec.objects if obj.framed]
    tops += [a.high for a in spec.actions if a.mode == "z"]
    return floor, max(tops)


def default_camera(task: Task, *, width: int = 320, height: int = 240, fps: float = 30.0) -> Camera:
    """The task's first declared camera, or one straight above that sees every goal the task can draw and every
    object (the region of :func:`~phyplan.taskfile.scene.extent`, with a margin)."""
    if task.spec.cameras:
        return camera_from_spec(task.spec.cameras[0])
    floor, top = floor_and_top(task)
    return _top_down("overhead", extent(task, margin=0.25), floor, top, fps, width, height)


def framing_camera(
    task: Task, points: np.ndarray, *, fps: float, width: int = 320, height: int = 240, margin: float = 0.15
) -> Camera:
    """A camera straight above ``points`` (n, 3), the places a rollout is to be filmed at.

    It is how an experimenter points a camera at a rig: aimed with the extent of the motion, measuring nothing.
    """
    floor, _ = floor_and_top(task)
    lo, hi = points.min(axis=0), points.max(axis=0)
    box = (lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin)
    return _top_down("framing", box, min(floor, float(lo[2])), float(hi[2]), fps, width, height)
