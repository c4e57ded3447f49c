"""Pinhole camera calibration: intrinsics, extrinsics, projection and back-projection, and the default cameras.

Conventions (OpenGL, as pybullet renders): the camera looks down its -z axis, x to the right, y up; image
coordinates (u, v) grow to the right and downward from the top-left corner; depth is the distance along the optical
axis in metres. pybullet's TinyRenderer samples a bottom-up image at integer coordinates, so pixel (row i, column j)
shows the image point u = j, v = i + 1 (measured: the usual pixel centre, +0.5, biases positions by half a pixel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from phyplan.core.scene import extent
from phyplan.core.task import Task
from phyplan.core.taskspec import CameraSpec

_U0, _V0 = 0.0, 1.0  # where pixel (0, 0) samples the image plane


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera: what a detector may know besides the pixels."""

    name: str
    width: int
    height: int
    fx: float
    fy: float
    near: float
    far: float
    fps: float
    rotation: np.ndarray  # (3, 3) world -> camera
    position: np.ndarray  # (3,) the optical centre in the world
    depth_noise: float = 0.0
    pixel_noise: float = 0.0

    @property
    def cx(self) -> float:
        return self.width / 2

    @property
    def cy(self) -> float:
        return self.height / 2

    @classmethod
    def look_at(
        cls,
        name: str,
        position: Any,
        target: Any,
        up: Any = (0.0, 1.0, 0.0),
        *,
        width: int = 320,
        height: int = 240,
        fov: float | None = 60.0,
        fx: float | None = None,
        fy: float | None = None,
        near: float = 0.05,
        far: float = 20.0,
        fps: float = 30.0,
        depth_noise: float = 0.0,
        pixel_noise: float = 0.0,
    ) -> Camera:
        """A camera at ``position`` looking at ``target``; intrinsics from ``fov`` (vertical, degrees) or fx/fy."""
        eye, at, up_v = (np.asarray(v, dtype=np.float64) for v in (position, target, up))
        forward = (at - eye) / np.linalg.norm(at - eye)
        side = np.cross(forward, up_v)
        side /= np.linalg.norm(side)
        true_up = np.cross(side, forward)
        if fx is None or fy is None:
            assert fov is not None
            fy = height / 2 / math.tan(math.radians(fov) / 2)
            fx = fy
        return cls(
            name, width, height, float(fx), float(fy), near, far, fps, np.stack([side, true_up, -forward]), eye,
            depth_noise, pixel_noise,
        )  # fmt: skip

    @classmethod
    def from_spec(cls, spec: CameraSpec) -> Camera:
        """The camera a task file declares."""
        return cls.look_at(
            spec.name, spec.position, spec.target, spec.up, width=spec.width, height=spec.height, fov=spec.fov,
            fx=spec.fx, fy=spec.fy, near=spec.near, far=spec.far, fps=spec.fps, depth_noise=spec.noise.depth,
            pixel_noise=spec.noise.pixel,
        )  # fmt: skip

    # -- matrices for the renderer (column-major 4x4, as OpenGL and pybullet take them) -------------------------
    def view_matrix(self) -> list[float]:
        view = np.eye(4)
        view[:3, :3] = self.rotation
        view[:3, 3] = -self.rotation @ self.position
        return view.T.reshape(-1).tolist()

    def projection_matrix(self) -> list[float]:
        n, f = self.near, self.far
        proj = np.zeros((4, 4))
        proj[0, 0] = 2 * self.fx / self.width
        proj[1, 1] = 2 * self.fy / self.height
        proj[2, 2] = -(f + n) / (f - n)
        proj[2, 3] = -2 * f * n / (f - n)
        proj[3, 2] = -1.0
        return proj.T.reshape(-1).tolist()

    def depth_from_buffer(self, buffer: np.ndarray) -> np.ndarray:
        """Metric depth along the optical axis from the renderer's [0, 1] depth buffer."""
        n, f = self.near, self.far
        return (f * n / (f - (f - n) * np.asarray(buffer, dtype=np.float64))).astype(np.float32)

    # -- geometry ----------------------------------------------------------------------------------------------
    def project(self, points: Any) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (n, 2) as (u, v) and depths (n,) of world points (n, 3)."""
        pc = (np.atleast_2d(np.asarray(points, dtype=np.float64)) - self.position) @ self.rotation.T
        depth = -pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + self.fx * pc[:, 0] / depth
            v = self.cy - self.fy * pc[:, 1] / depth
        return np.stack([u, v], axis=1), depth

    def sees(self, points: Any) -> np.ndarray:
        """Whether each world point lies inside the image and the depth range (occlusion aside)."""
        uv, depth = self.project(points)
        return (
            (depth > self.near) & (depth < self.far)
            & (uv[:, 0] >= 0) & (uv[:, 0] < self.width) & (uv[:, 1] >= 0) & (uv[:, 1] < self.height)
        )  # fmt: skip

    def backproject(self, rows: np.ndarray, cols: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """World points (n, 3) of pixels (row, column) at their depths."""
        d = np.asarray(depth, dtype=np.float64)
        xc = (np.asarray(cols) + _U0 - self.cx) * d / self.fx
        yc = -(np.asarray(rows) + _V0 - self.cy) * d / self.fy
        pc = np.stack([xc, yc, -d], axis=1)
        return pc @ self.rotation + self.position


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
    floors = [o.height for o in spec.objects if o.type == "plane"]
    floor = min(floors) if floors else 0.0
    tops = [floor]
    for obj in spec.objects:
        if obj.type == "pendulum":
            tops.append(obj.pivot[2])
        elif obj.type not in ("plane", "goal"):
            tops.append(obj.position[2])
    tops += [a.high for a in spec.actions if a.mode == "z"]
    return floor, max(tops)


def default_camera(task: Task, *, width: int = 320, height: int = 240, fps: float = 30.0) -> Camera:
    """The task's first declared camera, or one straight above that sees every goal the task can draw and every
    object (the region of :func:`~phyplan.core.scene.extent`, with a margin)."""
    if task.spec.cameras:
        return Camera.from_spec(task.spec.cameras[0])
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
