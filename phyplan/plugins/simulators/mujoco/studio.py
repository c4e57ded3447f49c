"""A task's scene in MuJoCo for cameras: MuJoCo's offscreen renderer, headless through EGL (``MUJOCO_GL=egl``, which
the package sets unless the environment picks a backend first; OSMesa works too where its library is installed)."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import replace

import mujoco
import numpy as np

from phyplan.core.errors import SimulationError
from phyplan.core.simulator import CameraLike, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context
from phyplan.taskfile.scene import place

from .builders import scene

_CAMERA = "phyplan/camera"


class MujocoStudio(Studio):
    """Built for a context (every object in its declared colour, a goal patch drawn too), posed, filmed."""

    def __init__(self, task: Task):
        self.task = task
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._renderer: mujoco.Renderer | None = None
        self._size: tuple[int, int] = (0, 0)

    def stage(self, context: Context, action: np.ndarray | None = None) -> None:
        placed = place(self.task, context, action, need_latents=False)  # frictions do not show
        # drawn, a goal patch needs geoms; nothing is stepped here, so its collision does not matter
        placed = {
            n: replace(p, spec=p.spec.model_copy(update={"collide": True})) if p.spec.type == "goal" else p
            for n, p in placed.items()
        }
        root = ET.fromstring(scene(self.task, placed).xml())
        world = root.find("worldbody")
        assert world is not None, "scene() writes a worldbody"
        ET.SubElement(world, "camera", name=_CAMERA, pos="0 0 1")
        # the camera's own light only, matte: a face toward the camera shows about its declared colour
        visual = ET.SubElement(root, "visual")
        ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.6 0.6 0.6", specular="0 0 0")
        self.close()
        try:
            self.model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
        except ValueError as exc:
            message = f"simulator 'mujoco': the scene of task {self.task.id!r} does not compile: {exc}"
            raise SimulationError(message) from None
        m = self.model
        for name, p in placed.items():
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            if body >= 0:
                m.geom_rgba[m.geom_bodyid == body] = [*(c / 255 for c in p.spec.color), 1.0]
        self.data = mujoco.MjData(m)  # loose bodies start where the MJCF puts them
        self._placed = placed
        for name, p in placed.items():  # a pendulum at its release angle
            if p.spec.type == "pendulum":
                self.data.qpos[m.jnt_qposadr[m.body(name).jntadr[0]]] = p.angle
        mujoco.mj_forward(m, self.data)

    def pose(self, positions: Mapping[str, np.ndarray]) -> None:
        m, d = self._staged()
        for name, position in positions.items():
            p = self._placed.get(name)
            if p is None or mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) < 0 or not m.body(name).jntnum[0]:
                continue
            q = m.jnt_qposadr[m.body(name).jntadr[0]]
            if p.spec.type == "pendulum":  # by the bob's angle about the pivot, in the swing plane
                d.qpos[q] = p.spec.swing_angle(p.position, p.yaw, position)
            else:
                d.qpos[q : q + 3] = position
        mujoco.mj_kinematics(m, d)

    def capture(self, camera: CameraLike, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        m, d = self._staged()
        if not math.isclose(camera.fx, camera.fy, rel_tol=1e-9):
            raise SimulationError(f"simulator 'mujoco' films square pixels only; camera {camera.name!r} has fx != fy")
        cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, _CAMERA)
        m.cam_pos[cam] = camera.position
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(camera.rotation.T).ravel())  # camera axes in the world
        m.cam_quat[cam] = quat
        m.cam_fovy[cam] = math.degrees(2 * math.atan(camera.height / 2 / camera.fy))
        m.vis.map.znear, m.vis.map.zfar = camera.near / m.stat.extent, camera.far / m.stat.extent
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        renderer = self._renderer_for(camera.width, camera.height)
        renderer.update_scene(d, camera=_CAMERA)
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        renderer.update_scene(d, camera=_CAMERA)
        depth = renderer.render().astype(np.float32)
        renderer.disable_depth_rendering()
        return camera.add_noise(rgb, depth, rng)

    def _renderer_for(self, width: int, height: int) -> mujoco.Renderer:
        m, _ = self._staged()
        if self._renderer is None or self._size != (width, height):
            if self._renderer is not None:
                self._renderer.close()
            m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 640), max(height, 480)
            try:
                self._renderer = mujoco.Renderer(m, height, width)
            except Exception as exc:  # no OpenGL context: no EGL or OSMesa library here
                raise SimulationError(
                    f"simulator 'mujoco' cannot film: MuJoCo's renderer found no headless OpenGL "
                    f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {exc}); set MUJOCO_GL=egl (or osmesa) before "
                    "MuJoCo is first imported, install libegl1 (or libosmesa6), or film with 'pybullet'"
                ) from None
            self._size = (width, height)
        return self._renderer

    def _staged(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        if self.model is None or self.data is None:
            raise SimulationError("simulator 'mujoco': stage() a context before posing or filming it")
        return self.model, self.data

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer, self._size = None, (0, 0)
