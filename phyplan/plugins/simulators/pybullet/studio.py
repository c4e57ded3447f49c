"""The pybullet scene for cameras: built for a context, painted in the declared colours, re-posed from tracks and
filmed (:class:`PybulletStudio`), and the top-down image an image-based planner sees (:func:`render`)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pybullet as pb

from phyplan.core.simulator import CameraLike, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context
from phyplan.taskfile.scene import Placed, extent, place

from .engine import Engine, builder, goal_shape


def paint(client: int, placed: dict[str, Placed], bodies: dict[str, int | None]) -> dict[str, int]:
    """Give every object its declared colour; a goal patch without collision gets a body to be seen by."""
    shown = {}
    for name, body in bodies.items():
        rgba = [c / 255 for c in placed[name].spec.color] + [1.0]
        if body is None:  # a goal patch without collision: draw it anyway
            shape = goal_shape(client, placed[name].spec, visual=True)
            body = pb.createMultiBody(0, -1, shape, basePosition=placed[name].position, physicsClientId=client)
        for link in range(-1, pb.getNumJoints(body, physicsClientId=client)):
            pb.changeVisualShape(body, link, rgbaColor=rgba, textureUniqueId=-1, physicsClientId=client)
        shown[name] = body
    return shown


def render(
    engine: Engine, task: Task, context: Context, size: int = 64, action: np.ndarray | None = None
) -> np.ndarray:
    """A top-down RGB image (size, size, 3) of the scene, uint8, every object in its declared colour.

    The view covers :func:`~phyplan.taskfile.scene.extent`: every goal the task's sampler can draw. Image rows
    run from +y (top) to -y, columns from -x to +x.
    """
    cid = engine.cid
    placed, bodies = engine.build_scene(task, context, action, drawn=True)
    paint(cid, placed, bodies)
    x0, x1, y0, y1 = extent(task)
    cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0) / 2
    height = 20.0  # far above with a narrow field of view: nearly orthographic
    view = pb.computeViewMatrix([cx, cy, height], [cx, cy, 0.0], [0, 1, 0], physicsClientId=cid)
    fov = math.degrees(2 * math.atan(half / (height - 0.5)))
    proj = pb.computeProjectionMatrixFOV(fov, 1.0, height - 3.0, height + 1.0, physicsClientId=cid)
    _, _, pixels, _, _ = pb.getCameraImage(size, size, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=cid)
    return np.asarray(pixels, dtype=np.uint8).reshape(size, size, 4)[:, :, :3].copy()


def capture(client: int, camera: CameraLike, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The current world of ``client`` through ``camera``: RGB (H, W, 3) uint8 and depth (H, W) float32 metres, with
    the camera's noise drawn from ``rng``. No segmentation is rendered."""
    w, h = camera.width, camera.height
    _, _, pixels, buffer, _ = pb.getCameraImage(
        w,
        h,
        camera.view_matrix(),
        camera.projection_matrix(),
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
    )
    rgb = np.asarray(pixels, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
    return camera.add_noise(rgb, camera.depth_from_buffer(np.asarray(buffer).reshape(h, w)), rng)


class PybulletStudio(Studio):
    """A task's scene in its own pybullet client, for cameras: built, painted in the declared colours, re-posed."""

    def __init__(self, task: Task):
        self.task = task
        self.engine = Engine()
        self._placed: dict[str, Placed] = {}
        self._bodies: dict[str, int] = {}

    def stage(self, context: Context, action: np.ndarray | None = None) -> None:
        placed = place(self.task, context, action, need_latents=False)  # frictions do not show
        placed, bodies = self.engine.build_scene(self.task, context, action, placed, drawn=True)
        self._placed, self._bodies = placed, paint(self.engine.cid, placed, bodies)

    def pose(self, positions: Mapping[str, np.ndarray]) -> None:
        for name, position in positions.items():
            if name in self._bodies:
                placed = self._placed[name]
                builder(placed.spec).pose(self.engine.cid, self._bodies[name], placed, position)

    def capture(self, camera: CameraLike, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        return capture(self.engine.cid, camera, rng)

    def close(self) -> None:
        self.engine.close()
