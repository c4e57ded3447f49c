"""Pinhole camera calibration: intrinsics, extrinsics, projection and back-projection.

Conventions (OpenGL's, which every :class:`~phyplan.core.simulator.Studio` follows): the camera looks down its -z
axis, x to the right, y up; image coordinates (u, v) grow to the right and downward from the top-left corner; depth is
the distance along the optical axis in metres. Pixel (row i, column j) shows the image point u = j, v = i + 1, as
pybullet's TinyRenderer samples a bottom-up image at integer coordinates (measured: the usual pixel centre, +0.5,
biases positions by half a pixel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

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

    def add_noise(
        self, rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A rendered frame with this camera's sensor noise drawn from ``rng`` (none without one): RGB (H, W, 3)
        uint8 and depth (H, W) float32 metres."""
        if rng is not None and self.pixel_noise > 0:
            noisy = rgb.astype(np.float32) + rng.normal(0.0, self.pixel_noise, rgb.shape).astype(np.float32)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        else:
            rgb = rgb.copy()
        if rng is not None and self.depth_noise > 0:
            depth = depth + rng.normal(0.0, self.depth_noise, depth.shape).astype(np.float32)
        return rgb, depth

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
