"""The fine simulator: any task's scene in pybullet (DIRECT mode), built from its spec, one builder per object type.

Every rollout resets the world and rebuilds the scene, so an outcome depends on (task, context, action) alone:
the same inputs give bitwise identical outcomes in any process and in any order. Batches can run on worker
processes, each with its own pybullet client.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from typing import TYPE_CHECKING, Any

import numpy as np
import pybullet as pb
from pydantic import Field

from phyplan.core.options import PluginOptions
from phyplan.core.simulator import Simulator, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track
from phyplan.taskfile.scene import WEDGE_TRIANGLES, Placed, extent, goal_boxes, place, wedge_vertices, yaw_quaternion

if TYPE_CHECKING:
    from phyplan.core.camera import Camera


class Engine:
    """One pybullet client and the code that builds scenes and runs rollouts in it."""

    def __init__(self) -> None:
        self.cid = pb.connect(pb.DIRECT)

    def close(self) -> None:
        if self.cid >= 0:
            pb.disconnect(physicsClientId=self.cid)
            self.cid = -1

    # -- building -------------------------------------------------------------------------------------
    def _dynamics(self, body: int, link: int, spec: Any) -> None:
        pb.changeDynamics(
            body,
            link,
            lateralFriction=spec.friction,
            restitution=spec.restitution,
            rollingFriction=0.0,
            spinningFriction=0.0,
            linearDamping=0.0,
            angularDamping=0.0,
            physicsClientId=self.cid,
        )

    def _body(self, placed: Placed, shape: int, mass: float, visual: int = -1) -> int:
        spec, cid = placed.spec, self.cid
        body = pb.createMultiBody(
            baseMass=mass,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=placed.position,
            baseOrientation=yaw_quaternion(placed.yaw),
            physicsClientId=cid,
        )
        self._dynamics(body, -1, spec)
        if getattr(spec, "inertia", None) is not None and mass > 0:
            pb.changeDynamics(body, -1, localInertiaDiagonal=list(spec.inertia), physicsClientId=cid)
        if mass > 0 and any(placed.velocity):
            pb.resetBaseVelocity(body, list(placed.velocity), [0, 0, 0], physicsClientId=cid)
        return body

    def build(self, placed: Placed, *, drawn: bool = False) -> int | None:
        """Create one object's body; None for an object without collision (a marked goal patch).

        ``drawn``: the scene is for a camera, so shapes the renderer cannot draw from collision alone get a visual
        mesh (rollouts skip that cost)."""
        spec, cid = placed.spec, self.cid
        kind = spec.type
        if kind == "plane":
            shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
            return self._body(placed, shape, 0.0)
        if kind == "pendulum":
            return self._pendulum(placed)
        if kind == "goal":
            if not spec.collide:
                return None
            return self._body(placed, self._goal_shape(spec, visual=False), 0.0)
        if kind == "sphere":
            shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=spec.radius, physicsClientId=cid)
        elif kind == "cylinder":
            shape = pb.createCollisionShape(
                pb.GEOM_CYLINDER, radius=spec.radius, height=spec.height, physicsClientId=cid
            )
        elif kind == "box":
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in spec.size], physicsClientId=cid)
        elif kind == "wedge":
            corners = wedge_vertices(spec.size, spec.incline)
            shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=corners.tolist(), physicsClientId=cid)
            mass = 0.0 if spec.fixed else float(spec.mass)
            if not drawn:
                return self._body(placed, shape, mass)
            # the renderer draws a convex hull only from a visual mesh: flat faces, each with its own normal
            faces = corners[np.array(WEDGE_TRIANGLES)]
            normals = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
            normals = np.repeat(normals / np.linalg.norm(normals, axis=1, keepdims=True), 3, axis=0)
            visual = pb.createVisualShape(
                pb.GEOM_MESH, vertices=faces.reshape(-1, 3).tolist(), indices=list(range(3 * len(faces))),
                normals=normals.tolist(), physicsClientId=cid,
            )  # fmt: skip
            return self._body(placed, shape, mass, visual)
        else:  # the task-file schema admits no other type
            raise ValueError(f"no pybullet builder for object type {kind!r}")
        return self._body(placed, shape, 0.0 if spec.fixed else float(spec.mass))

    def _goal_shape(self, spec: Any, *, visual: bool) -> int:
        """The goal's plate and walls as one compound shape, for collision or (a patch) for drawing only."""
        boxes = goal_boxes(spec.size, spec.thickness, spec.wall_height)
        halves, centres = [list(h) for _, h in boxes], [list(c) for c, _ in boxes]
        if visual:
            return pb.createVisualShapeArray(
                [pb.GEOM_BOX] * len(boxes), halfExtents=halves, visualFramePositions=centres, physicsClientId=self.cid
            )
        return pb.createCollisionShapeArray(
            [pb.GEOM_BOX] * len(boxes), halfExtents=halves, collisionFramePositions=centres, physicsClientId=self.cid
        )

    def _pendulum(self, placed: Placed) -> int:
        """A fixed base at the pivot and one revolute link carrying the bob, motor off, no damping."""
        spec, cid = placed.spec, self.cid
        half = spec.bob_size / 2
        bob = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[half] * 3, collisionFramePosition=[0, 0, -spec.length], physicsClientId=cid
        )
        body = pb.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=-1,
            basePosition=placed.position,
            baseOrientation=yaw_quaternion(placed.yaw),
            linkMasses=[spec.bob_mass],
            linkCollisionShapeIndices=[bob],
            linkVisualShapeIndices=[-1],
            linkPositions=[[0, 0, 0]],
            linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0, -spec.length]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0],
            linkJointTypes=[pb.JOINT_REVOLUTE],
            linkJointAxis=[[0, -1, 0]],
            physicsClientId=cid,
        )
        # -y axis: a positive angle puts the bob on the +x side of its plane, so it swings toward -x
        pb.setJointMotorControl2(body, 0, pb.VELOCITY_CONTROL, force=0, physicsClientId=cid)
        pb.changeDynamics(body, 0, jointDamping=0.0, physicsClientId=cid)
        self._dynamics(body, 0, spec)
        pb.resetJointState(body, 0, placed.angle, placed.spin, physicsClientId=cid)
        return body

    def build_scene(
        self,
        task: Task,
        context: Context,
        action: np.ndarray | None,
        placed: dict[str, Placed] | None = None,
        *,
        drawn: bool = False,
    ) -> tuple[dict, dict]:
        """Reset the world and build the task's scene for one action (None: as the task file places it).

        ``placed`` replaces the placement computed from the action: the state a robot left the scene in; ``drawn``
        builds it for a camera (see :meth:`build`).
        """
        cid, spec = self.cid, task.spec
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0, 0, -spec.physics.gravity, physicsClientId=cid)
        pb.setTimeStep(spec.physics.timestep, physicsClientId=cid)
        if placed is None:
            placed = place(task, context, action, need_latents=action is not None)
        bodies = {name: self.build(p, drawn=drawn) for name, p in placed.items()}
        for a, b in spec.ignore_collisions:
            if bodies[a] is not None and bodies[b] is not None:
                for link_a in range(-1, pb.getNumJoints(bodies[a], physicsClientId=cid)):
                    for link_b in range(-1, pb.getNumJoints(bodies[b], physicsClientId=cid)):
                        pb.setCollisionFilterPair(bodies[a], bodies[b], link_a, link_b, 0, physicsClientId=cid)
        return placed, bodies

    # -- rendering ------------------------------------------------------------------------------------
    def paint(self, placed: dict[str, Placed], bodies: dict[str, int | None]) -> dict[str, int]:
        """Give every object its declared colour; a goal patch without collision gets a body to be seen by."""
        cid, shown = self.cid, {}
        for name, body in bodies.items():
            rgba = [c / 255 for c in placed[name].spec.color] + [1.0]
            if body is None:  # a goal patch without collision: draw it anyway
                shape = self._goal_shape(placed[name].spec, visual=True)
                body = pb.createMultiBody(0, -1, shape, basePosition=placed[name].position, physicsClientId=cid)
            for link in range(-1, pb.getNumJoints(body, physicsClientId=cid)):
                pb.changeVisualShape(body, link, rgbaColor=rgba, textureUniqueId=-1, physicsClientId=cid)
            shown[name] = body
        return shown

    def render(self, task: Task, context: Context, size: int = 64, action: np.ndarray | None = None) -> np.ndarray:
        """A top-down RGB image (size, size, 3) of the scene, uint8, every object in its declared colour.

        The view covers :func:`~phyplan.taskfile.scene.extent`: every goal the task's sampler can draw. Image rows
        run from +y (top) to -y, columns from -x to +x.
        """
        cid = self.cid
        placed, bodies = self.build_scene(task, context, action, drawn=True)
        self.paint(placed, bodies)
        x0, x1, y0, y1 = extent(task)
        cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0) / 2
        height = 20.0  # far above with a narrow field of view: nearly orthographic
        view = pb.computeViewMatrix([cx, cy, height], [cx, cy, 0.0], [0, 1, 0], physicsClientId=cid)
        fov = math.degrees(2 * math.atan(half / (height - 0.5)))
        proj = pb.computeProjectionMatrixFOV(fov, 1.0, height - 3.0, height + 1.0, physicsClientId=cid)
        _, _, pixels, _, _ = pb.getCameraImage(
            size, size, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=cid
        )
        return np.asarray(pixels, dtype=np.uint8).reshape(size, size, 4)[:, :, :3].copy()

    def capture(self, camera: Camera, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The current world through ``camera``: RGB (H, W, 3) uint8 and depth (H, W) float32 metres, with the
        camera's noise drawn from ``rng``. No segmentation is rendered."""
        w, h = camera.width, camera.height
        _, _, pixels, buffer, _ = pb.getCameraImage(
            w,
            h,
            camera.view_matrix(),
            camera.projection_matrix(),
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.cid,
        )
        rgb = np.asarray(pixels, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        return camera.add_noise(rgb, camera.depth_from_buffer(np.asarray(buffer).reshape(h, w)), rng)

    # -- running --------------------------------------------------------------------------------------
    def rollout(
        self, task: Task, context: Context, action: np.ndarray, placed: dict[str, Placed] | None = None
    ) -> Outcome:
        """Reset the world, build the scene for this action, and step until the piece lands.

        ``placed`` replaces the placement computed from the action: the state a robot left the scene in.
        """
        placed, bodies = self.build_scene(task, context, action, placed)
        return self.simulate(task, placed, bodies)

    def simulate(
        self,
        task: Task,
        placed: Mapping[str, Placed],
        bodies: Mapping[str, int | None],
        on_step: Callable[[], None] | None = None,
    ) -> Outcome:
        """Step the built scene (``bodies``, as ``placed``) from its current state until the piece lands.

        ``on_step`` runs after every physics step: a robot acting in the same world (its times start here).
        """
        cid, spec = self.cid, task.spec
        phys, scoring = spec.physics, spec.scoring
        piece = bodies[spec.piece]
        surfaces = [(name, bodies[name]) for name in scoring.landing_surfaces if bodies[name] is not None]
        movers = {
            name: b
            for name, b in bodies.items()
            if b is not None
            and name != spec.piece
            and (placed[name].spec.type == "pendulum" or not getattr(placed[name].spec, "fixed", True))
        }

        n_max = round(phys.max_time / phys.timestep)
        pos = np.empty((n_max + 1, 3))
        vel = np.empty((n_max + 1, 3))
        tracks = {name: (np.empty((n_max + 1, 3)), np.empty((n_max + 1, 3))) for name in movers}

        def record(k: int) -> None:
            pos[k] = pb.getBasePositionAndOrientation(piece, physicsClientId=cid)[0]
            vel[k] = pb.getBaseVelocity(piece, physicsClientId=cid)[0]
            for name, body in movers.items():
                if placed[name].spec.type == "pendulum":
                    state = pb.getLinkState(body, 0, computeLinkVelocity=1, physicsClientId=cid)
                    tracks[name][0][k], tracks[name][1][k] = state[0], state[6]
                else:
                    tracks[name][0][k] = pb.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
                    tracks[name][1][k] = pb.getBaseVelocity(body, physicsClientId=cid)[0]

        record(0)
        need_rest = max(1, math.ceil(scoring.rest_time / phys.timestep))
        moved, still, event, surface, k = False, 0, LandingEvent.TIMEOUT, None, n_max
        for step in range(1, n_max + 1):
            pb.stepSimulation(physicsClientId=cid)
            if on_step is not None:
                on_step()
            record(step)
            hit = next(
                (name for name, b in surfaces if pb.getContactPoints(bodyA=piece, bodyB=b, physicsClientId=cid)), None
            )
            if hit is not None:
                event, surface, k = LandingEvent.CONTACT, hit, step
                break
            speed = float(np.linalg.norm(vel[step]))
            if speed > scoring.rest_speed:
                moved, still = True, 0
            elif moved:
                still += 1
                if still >= need_rest:
                    event, k = LandingEvent.REST, step
                    break

        times = np.arange(k + 1) * phys.timestep
        return Outcome(
            piece=Track(times, pos[: k + 1].copy(), vel[: k + 1].copy()),
            landing=tuple(float(v) for v in pos[k]),  # type: ignore[arg-type]
            event=event,
            time=float(times[-1]),
            surface=surface,
            tracks={name: Track(times, p[: k + 1].copy(), v[: k + 1].copy()) for name, (p, v) in tracks.items()},
        )


_WORKER: Engine | None = None


def _worker_rollout(job: tuple[Task, Context, np.ndarray]) -> Outcome:
    global _WORKER
    if _WORKER is None:
        _WORKER = Engine()
    return _WORKER.rollout(*job)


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
        self._placed, self._bodies = placed, self.engine.paint(placed, bodies)

    def pose(self, positions: Mapping[str, np.ndarray]) -> None:
        cid = self.engine.cid
        for name, position in positions.items():
            if name not in self._bodies:
                continue
            placed, body = self._placed[name], self._bodies[name]
            if placed.spec.type == "pendulum":  # by the bob's angle about the pivot, in the swing plane
                pivot = np.asarray(placed.position)
                axis = np.array([math.cos(placed.yaw), math.sin(placed.yaw)])
                dx = float((np.asarray(position[:2]) - pivot[:2]) @ axis)
                angle = math.atan2(dx, -(float(position[2]) - pivot[2]))
                pb.resetJointState(body, 0, angle, 0.0, physicsClientId=cid)
            else:
                pb.resetBasePositionAndOrientation(
                    body, list(position), yaw_quaternion(placed.yaw), physicsClientId=cid
                )

    def capture(self, camera: Camera, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self.engine.capture(camera, rng)

    def close(self) -> None:
        self.engine.close()


class PybulletSimulator(Simulator):
    """The pybullet fine simulator. ``workers > 1`` spreads each batch over that many processes."""

    id = "pybullet"
    fidelity = "fine"

    class Options(PluginOptions):
        workers: int = Field(1, ge=1, description="processes a batch of rollouts is spread over (spawned on first use)")

    def __init__(self, **options: Any):
        self.workers = self.Options(**options).workers
        self._engine: Engine | None = None
        self._pool: ProcessPoolExecutor | None = None

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        if self.workers > 1 and len(actions) > 1:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
            jobs = [(task, context, a) for a in actions]
            return list(self._pool.map(_worker_rollout, jobs, chunksize=max(1, len(jobs) // (4 * self.workers))))
        return [self._local().rollout(task, context, a) for a in actions]

    def _local(self) -> Engine:
        if self._engine is None:
            self._engine = Engine()
        return self._engine

    def render(self, task: Task, context: Context, size: int = 64) -> np.ndarray:
        return self._local().render(task, context, size)

    def studio(self, task: Task) -> PybulletStudio:
        return PybulletStudio(task)

    def close(self) -> None:
        if self._engine is not None:
            self._engine.close()
            self._engine = None
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
