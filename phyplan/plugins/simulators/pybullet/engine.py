"""The fine simulator's engine: any task's scene in a pybullet client, built from its spec by one builder per object
type (:data:`BUILDERS`), and rollouts stepped until the piece lands.

Every rollout resets the world and rebuilds the scene, so an outcome depends on (task, context, action) alone:
the same inputs give bitwise identical outcomes in any process and in any order. :meth:`Engine.landing`, a
planner's inner loop, reuses one scene per (task, latents): it builds the scene as the task file places it, saves
that state, and for each action restores it and puts the bodies where the action places them. The contacts are
solved in a fixed order (:data:`CONTACT_ENGINE`), so its landings do not depend on the calls before and differ from
:meth:`Engine.rollout`'s only in the last bits (``tests/test_feedback.py``).

The builders take the pybullet client to build in, so anything that owns a client (the robot's worlds, a camera's
studio) builds the same bodies with :func:`build` or :func:`build_scene`, or wraps its client in
``Engine(client=cid)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as pb

from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track
from phyplan.taskfile.scene import WEDGE_TRIANGLES, Placed, goal_boxes, place, wedge_vertices, yaw_quaternion

Vec = tuple[float, float, float]


PYBULLET_ANGULAR_CAP = 100.0  # rad/s: pybullet's own default; a task that keeps it is built untouched

#: The contact model of every scene (docs/explanation/tasks.md, departures). With pybullet's defaults an impact's
#: outcome depends on where within the time step the contact begins: contacts are processed while the bodies are
#: still apart (``contactProcessingThreshold``, a speculative margin that takes the gap off the rebound) and a
#: penetration is pushed out by adding velocity (``contactERP``), so a struck piece left at 1.79-2.09x the bob's
#: speed and a ball left a wedge 2-5% faster than it arrived. Contacts processed only once the bodies touch, and
#: penetration left to the velocity solve, make impacts restitution-only: a ball struck off a pillar leaves at
#: 2.000-2.005x the bob's speed (ideal 2.000), whatever the phase (``benchmarks/contact_phase.py``).
#: The contacts are solved in an order that does not depend on which bodies met before
#: (``deterministicOverlappingPairs``): with the broadphase's own order a scene reused across calls and a scene
#: built afresh landed apart (1.5 cm on Bridge, where a puck, a plank and a table meet at once:
#: ``benchmarks/contact_order.py``), and so did the robot's world, which is branched per trial and needs the fixed
#: order.
CONTACT_ENGINE = {"contactERP": 0.0, "deterministicOverlappingPairs": 1}
CONTACT_BODY = {"contactProcessingThreshold": 1e-5}


# -- the pieces every builder uses ------------------------------------------------------------------------------
def set_dynamics(client: int, body: int, link: int, spec: Any) -> None:
    """The spec's sliding, rolling and spinning friction and its restitution on one link; no damping."""
    pb.changeDynamics(
        body,
        link,
        lateralFriction=spec.friction,
        restitution=spec.restitution,
        rollingFriction=getattr(spec, "rolling_friction", 0.0),
        spinningFriction=getattr(spec, "spinning_friction", 0.0),
        linearDamping=0.0,
        angularDamping=0.0,
        physicsClientId=client,
    )


def make_body(client: int, placed: Placed, shape: int, mass: float, visual: int = -1) -> int:
    """A one-link body of collision ``shape`` at the placed pose, with the spec's dynamics, inertia and velocity."""
    spec = placed.spec
    body = pb.createMultiBody(
        baseMass=mass,
        baseCollisionShapeIndex=shape,
        baseVisualShapeIndex=visual,
        basePosition=placed.position,
        baseOrientation=yaw_quaternion(placed.yaw),
        physicsClientId=client,
    )
    set_dynamics(client, body, -1, spec)
    pb.changeDynamics(body, -1, **CONTACT_BODY, physicsClientId=client)
    if getattr(spec, "inertia", None) is not None and mass > 0:
        pb.changeDynamics(body, -1, localInertiaDiagonal=list(spec.inertia), physicsClientId=client)
    if mass > 0 and any(placed.velocity):
        pb.resetBaseVelocity(body, list(placed.velocity), [0, 0, 0], physicsClientId=client)
    return body


def goal_shape(client: int, spec: Any, *, visual: bool) -> int:
    """The goal's plate and walls as one compound shape, for collision or (a patch) for drawing only."""
    boxes = goal_boxes(spec.size, spec.thickness, spec.wall_height)
    halves, centres = [list(h) for _, h in boxes], [list(c) for c, _ in boxes]
    if visual:
        return pb.createVisualShapeArray(
            [pb.GEOM_BOX] * len(boxes), halfExtents=halves, visualFramePositions=centres, physicsClientId=client
        )
    return pb.createCollisionShapeArray(
        [pb.GEOM_BOX] * len(boxes), halfExtents=halves, collisionFramePositions=centres, physicsClientId=client
    )


def _mass(spec: Any) -> float:
    return 0.0 if spec.fixed else float(spec.mass)


# -- one builder per object type ---------------------------------------------------------------------------------
def base_state(client: int, body: int) -> tuple[Vec, Vec]:
    """A body's base position and linear velocity."""
    position = pb.getBasePositionAndOrientation(body, physicsClientId=client)[0]
    return position, pb.getBaseVelocity(body, physicsClientId=client)[0]


def base_pose(client: int, body: int, placed: Placed, position: np.ndarray) -> None:
    """Put a body's base at ``position``, turned by its placed yaw."""
    pb.resetBasePositionAndOrientation(body, list(position), yaw_quaternion(placed.yaw), physicsClientId=client)


@dataclass(frozen=True)
class Builder:
    """How one object type lives in pybullet.

    ``build(client, placed, drawn)`` creates the object's body and returns its id (None: an object without
    collision, such as a marked goal patch; ``drawn``: the scene is for a camera, so a shape the renderer cannot draw
    from collision alone gets a visual mesh). ``track(client, body)`` reads the (position, velocity) its track
    records, ``pose(client, body, placed, position)`` puts it where a track says."""

    build: Callable[[int, Placed, bool], int | None]
    track: Callable[[int, int], tuple[Vec, Vec]] = base_state
    pose: Callable[[int, int, Placed, np.ndarray], None] = base_pose
    reset: Callable[[int, int, Placed], None] | None = None  # extra state a reused scene resets (a joint's)


def _plane(client: int, placed: Placed, drawn: bool) -> int:
    return make_body(client, placed, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client), 0.0)


def _sphere(client: int, placed: Placed, drawn: bool) -> int:
    spec = placed.spec
    shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=spec.radius, physicsClientId=client)
    return make_body(client, placed, shape, _mass(spec))


def _cylinder(client: int, placed: Placed, drawn: bool) -> int:
    spec = placed.spec
    shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=spec.radius, height=spec.height, physicsClientId=client)
    return make_body(client, placed, shape, _mass(spec))


def _box(client: int, placed: Placed, drawn: bool) -> int:
    spec = placed.spec
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in spec.size], physicsClientId=client)
    return make_body(client, placed, shape, _mass(spec))


def _wedge(client: int, placed: Placed, drawn: bool) -> int:
    spec = placed.spec
    corners = wedge_vertices(spec.size, spec.incline)
    shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=corners.tolist(), physicsClientId=client)
    if not drawn:
        return make_body(client, placed, shape, _mass(spec))
    # the renderer draws a convex hull only from a visual mesh: flat faces, each with its own normal
    faces = corners[np.array(WEDGE_TRIANGLES)]
    normals = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    normals = np.repeat(normals / np.linalg.norm(normals, axis=1, keepdims=True), 3, axis=0)
    visual = pb.createVisualShape(
        pb.GEOM_MESH, vertices=faces.reshape(-1, 3).tolist(), indices=list(range(3 * len(faces))),
        normals=normals.tolist(), physicsClientId=client,
    )  # fmt: skip
    return make_body(client, placed, shape, _mass(spec), visual)


def _goal(client: int, placed: Placed, drawn: bool) -> int | None:
    if not placed.spec.collide:
        return None
    return make_body(client, placed, goal_shape(client, placed.spec, visual=False), 0.0)


def _pendulum(client: int, placed: Placed, drawn: bool) -> int:
    """A fixed base at the pivot and one revolute link carrying the bob, motor off, no damping."""
    spec = placed.spec
    half = spec.bob_size / 2
    bob = pb.createCollisionShape(
        pb.GEOM_BOX, halfExtents=[half] * 3, collisionFramePosition=[0, 0, -spec.length], physicsClientId=client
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
        physicsClientId=client,
    )
    # -y axis: a positive angle puts the bob on the +x side of its plane, so it swings toward -x
    pb.setJointMotorControl2(body, 0, pb.VELOCITY_CONTROL, force=0, physicsClientId=client)
    pb.changeDynamics(body, 0, jointDamping=0.0, physicsClientId=client)
    set_dynamics(client, body, 0, spec)
    pb.changeDynamics(body, 0, **CONTACT_BODY, physicsClientId=client)
    pb.resetJointState(body, 0, placed.angle, placed.spin, physicsClientId=client)
    return body


def _bob_state(client: int, body: int) -> tuple[Vec, Vec]:
    # forward kinematics: without it the link state is the one of the step before
    state = pb.getLinkState(body, 0, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=client)
    return state[0], state[6]


def _bob_pose(client: int, body: int, placed: Placed, position: np.ndarray) -> None:
    """By the bob's angle about the pivot, in the swing plane."""
    angle = placed.spec.swing_angle(placed.position, placed.yaw, position)
    pb.resetJointState(body, 0, angle, 0.0, physicsClientId=client)


def _bob_reset(client: int, body: int, placed: Placed) -> None:
    pb.resetJointState(body, 0, placed.angle, placed.spin, physicsClientId=client)


#: object type -> how pybullet builds, tracks and poses it; a new object type is one entry
BUILDERS: dict[str, Builder] = {
    "plane": Builder(_plane),
    "sphere": Builder(_sphere),
    "cylinder": Builder(_cylinder),
    "box": Builder(_box),
    "wedge": Builder(_wedge),
    "pendulum": Builder(_pendulum, _bob_state, _bob_pose, _bob_reset),
    "goal": Builder(_goal),
}


def builder(spec: Any) -> Builder:
    """The pybullet builder of ``spec``'s object type; a clear error for a type without one."""
    entry = BUILDERS.get(spec.type)
    if entry is None:
        raise ValueError(f"no pybullet builder for object type {spec.type!r}; known: {sorted(BUILDERS)}")
    return entry


def build(client: int, placed: Placed, *, drawn: bool = False) -> int | None:
    """Create one object's body in ``client`` (None for an object without collision); see :class:`Builder`."""
    return builder(placed.spec).build(client, placed, drawn)


def build_scene(
    client: int,
    task: Task,
    context: Context,
    action: np.ndarray | None,
    placed: dict[str, Placed] | None = None,
    *,
    drawn: bool = False,
) -> tuple[dict[str, Placed], dict[str, int | None]]:
    """Reset the world of ``client`` and build the task's scene for one action (None: as the task file places it).

    ``placed`` replaces the placement computed from the action: the state a robot left the scene in; ``drawn``
    builds it for a camera (see :class:`Builder`).
    """
    spec = task.spec
    pb.resetSimulation(physicsClientId=client)
    pb.setGravity(0, 0, -spec.physics.gravity, physicsClientId=client)
    pb.setTimeStep(spec.physics.timestep, physicsClientId=client)
    pb.setPhysicsEngineParameter(**CONTACT_ENGINE, physicsClientId=client)
    if placed is None:
        placed = place(task, context, action, need_latents=action is not None)
    bodies = {name: build(client, p, drawn=drawn) for name, p in placed.items()}
    if spec.physics.max_angular_speed != PYBULLET_ANGULAR_CAP:  # every link's cap, a pendulum's joint included
        for body in (b for b in bodies.values() if b is not None):
            for link in range(-1, pb.getNumJoints(body, physicsClientId=client)):
                pb.changeDynamics(body, link, maxJointVelocity=spec.physics.max_angular_speed, physicsClientId=client)
    for a, b in spec.ignore_collisions:
        if bodies[a] is not None and bodies[b] is not None:
            for link_a in range(-1, pb.getNumJoints(bodies[a], physicsClientId=client)):
                for link_b in range(-1, pb.getNumJoints(bodies[b], physicsClientId=client)):
                    pb.setCollisionFilterPair(bodies[a], bodies[b], link_a, link_b, 0, physicsClientId=client)
    return placed, bodies


class Engine:
    """One pybullet client and the code that builds scenes and runs rollouts in it.

    ``Engine()`` connects a client of its own (and :meth:`close` disconnects it); ``Engine(client=cid)`` works in
    a client someone else owns and leaves it connected."""

    def __init__(self, client: int | None = None) -> None:
        self._owned = client is None
        self.cid = pb.connect(pb.DIRECT) if client is None else client
        self._scene: tuple[Any, dict[str, Any], dict[str, int | None], int] | None = None  # what landing() reuses

    def close(self) -> None:
        if self.cid >= 0 and getattr(self, "_owned", False):
            pb.disconnect(physicsClientId=self.cid)
        self.cid = -1

    # -- building -------------------------------------------------------------------------------------
    def build(self, placed: Placed, *, drawn: bool = False) -> int | None:
        """Create one object's body; None for an object without collision (a marked goal patch)."""
        return build(self.cid, placed, drawn=drawn)

    def build_scene(
        self,
        task: Task,
        context: Context,
        action: np.ndarray | None,
        placed: dict[str, Placed] | None = None,
        *,
        drawn: bool = False,
    ) -> tuple[dict[str, Placed], dict[str, int | None]]:
        """:func:`build_scene` in this engine's client."""
        self._scene = None  # the world is reset: nothing left to reuse
        return build_scene(self.cid, task, context, action, placed, drawn=drawn)

    # -- running --------------------------------------------------------------------------------------
    def rollout(
        self, task: Task, context: Context, action: np.ndarray, placed: dict[str, Placed] | None = None
    ) -> Outcome:
        """Reset the world, build the scene for this action, and step until the piece lands.

        ``placed`` replaces the placement computed from the action: the state a robot left the scene in.
        """
        placed, bodies = self.build_scene(task, context, action, placed)
        return self.simulate(task, placed, bodies)

    def landing(self, task: Task, context: Context, action: np.ndarray) -> Outcome:
        """The outcome of one action in a scene reused across calls (see the module docstring); its tracks hold
        the piece alone. A scene is rebuilt when the task or a latent (any object's spec) changes."""
        placed = place(task, context, action)
        specs = {name: p.spec for name, p in placed.items()}
        if self._scene is None or self._scene[0] is not task.spec or self._scene[1] != specs:
            _, bodies = self.build_scene(task, context, None)
            self._scene = (task.spec, specs, bodies, pb.saveState(physicsClientId=self.cid))
        _, _, bodies, state = self._scene
        pb.restoreState(state, physicsClientId=self.cid)
        for name, p in placed.items():
            body = bodies[name]
            if body is None:
                continue
            pb.resetBasePositionAndOrientation(body, list(p.position), yaw_quaternion(p.yaw), physicsClientId=self.cid)
            pb.resetBaseVelocity(body, list(p.velocity), [0, 0, 0], physicsClientId=self.cid)
            reset = builder(p.spec).reset
            if reset is not None:
                reset(self.cid, body, p)
        return self.simulate(task, placed, bodies, movers=False)

    def simulate(
        self,
        task: Task,
        placed: Mapping[str, Placed],
        bodies: Mapping[str, int | None],
        on_step: Callable[[], None] | None = None,
        *,
        movers: bool = True,
    ) -> Outcome:
        """Step the built scene (``bodies``, as ``placed``) from its current state until the piece lands.

        ``on_step`` runs after every physics step: a robot acting in the same world (its times start here);
        ``movers=False`` records the piece's track alone.
        """
        cid, spec = self.cid, task.spec
        phys, scoring = spec.physics, spec.scoring
        piece = bodies[spec.piece]
        assert piece is not None  # the piece is a sphere, cylinder or box: it always has a body
        surfaces = [(name, bodies[name]) for name in scoring.landing_surfaces if bodies[name] is not None]
        tracked = {
            name: (b, builder(placed[name].spec).track)
            for name, b in bodies.items()
            if movers and b is not None and name != spec.piece and placed[name].spec.moves
        }

        n_max = round(phys.max_time / phys.timestep)
        pos = np.empty((n_max + 1, 3))
        vel = np.empty((n_max + 1, 3))
        tracks = {name: (np.empty((n_max + 1, 3)), np.empty((n_max + 1, 3))) for name in tracked}

        def record(k: int) -> None:
            pos[k] = pb.getBasePositionAndOrientation(piece, physicsClientId=cid)[0]
            vel[k] = pb.getBaseVelocity(piece, physicsClientId=cid)[0]
            for name, (body, track) in tracked.items():
                tracks[name][0][k], tracks[name][1][k] = track(cid, body)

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
            vx, vy, vz = vel[step]
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            if speed > scoring.rest_speed:
                moved, still = True, 0
            elif moved:
                still += 1
                if still >= need_rest:
                    event, k = LandingEvent.REST, step
                    break

        # a contact is found in the collision phase that opens a step, at the poses the step before left: the piece
        # touched down there, and that is where the rollout ends; by the end of the contact's own step the solver
        # has already thrown it on (a bounce: 1-2 steps of travel, 1.6 cm on Launch), which is not where it landed
        if event is LandingEvent.CONTACT:
            k -= 1
        times = np.arange(k + 1) * phys.timestep
        return Outcome(
            piece=Track(times, pos[: k + 1].copy(), vel[: k + 1].copy()),
            landing=tuple(float(v) for v in pos[k]),  # type: ignore[arg-type]
            event=event,
            time=float(times[-1]),
            surface=surface,
            tracks={name: Track(times, p[: k + 1].copy(), v[: k + 1].copy()) for name, (p, v) in tracks.items()},
        )
