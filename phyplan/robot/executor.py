"""Carrying out an action with the task's arms, and handing the scene over to the fine simulator at release.

Every action parameter sets a mode of an object, and the arms realise it by what they do to that object:

* a **tool** (a fixed body: the wedge, the bridge) with ``x``/``y``/``z``/``yaw`` modes is picked up at its
  resting pose, carried along the rotation about the parameter's pivot (and any translation), set down and let
  go; the arm then retracts;
* a **free body** (the ball) with ``x``/``y``/``z``/``yaw`` modes starts in its arm's hand, is carried to its
  pose, held still and released;
* a **pendulum**'s bob (``yaw``, ``release_angle``) is grasped at rest, raised to the angle in its plane,
  swung round to the plane's yaw on its mount, held still and released.

All of this happens in a *staging world*: the arms and the objects they move, built once per task and branched
per trial with ``saveState``/``restoreState``; it has no contacts (grasps are constraints, and carried fixed tools
follow the hand). At the release, every moved object's state is measured (pose, velocity, bob angle and angular
velocity) and the scene's physics run from exactly that state in the fine simulator's rollout. The action the
arms realised, read back from that state, is what the planner learns from.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import pybullet as pb

from phyplan.core.errors import TaskFileError
from phyplan.core.scene import Placed, place, yaw_quaternion
from phyplan.core.space import ActionParam
from phyplan.core.task import Task
from phyplan.core.types import Context
from phyplan.plugins.simulators.pybullet_sim import Engine
from phyplan.robot.arm import FINGER_OPEN, HOME, REACH, Arm

SPEED = 0.5  # m/s of the hand along a path
TURN = 1.5  # rad/s of the hand's yaw
MIN_MOVE = 0.25  # s: the shortest motion
WAYPOINT_RATE = 30.0  # Hz: inverse-kinematics waypoints; joint targets are interpolated between them
CLEARANCE = 0.08  # m: approach and lift height above a grasp
RETRACT = 0.15  # m: how far a hand backs away upward after letting go
SETTLE = 0.3  # s: holding still before the release
GRIP_TIME = 0.15  # s: closing or opening the fingers
SERVO_ROUNDS = 3  # corrections of a held bob's position before the release
SERVO_HOLD = 0.1  # s: settling before each correction
RECORD_EVERY = 4  # physics steps between recorded samples
REACH_TOLERANCE = 1e-3  # m: an inverse-kinematics residual above this is out of reach

UP = np.array([0.0, 0.0, 1.0])

Kind = Literal["tool", "free", "pendulum"]


def _wrap_near(angle: float, near: float) -> float:
    return angle + 2 * math.pi * round((near - angle) / (2 * math.pi))


def _rot(angle: float, xy: np.ndarray) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]])


def _yaw_of(orn: tuple[float, ...]) -> float:
    m = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return math.atan2(m[1, 0], m[0, 0])


def _min_jerk(u: float) -> float:
    return u**3 * (10 - 15 * u + 6 * u * u)


@dataclass
class Job:
    """One object the arms move, the action parameters that say how, and the arm that does it."""

    name: str
    kind: Kind
    spec: Any
    params: list[tuple[int, ActionParam, tuple[float, float] | None]]  # (index in the action, param, pivot)
    arm: Arm | None = None
    body: int = -1
    grasp_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # grasp point in the object's frame

    @property
    def releases(self) -> bool:
        return self.kind != "tool"


@dataclass(frozen=True, slots=True)
class ArmTrack:
    """One arm's recorded motion: each meshed link's world pose at each sample, (n, links, 7)."""

    name: str
    poses: np.ndarray


@dataclass(frozen=True, slots=True)
class Execution:
    """What the arms did in one trial: the realised action, the scene at release, and the recorded motion.

    ``times`` run from the start of the arms' motion; the piece is released at ``release_time``, which is where
    the fine simulator's rollout (times from 0) begins. ``objects`` holds the moved objects' poses (n, 7) up to the
    release; the arms' tracks go on through their retreat.
    """

    realised: np.ndarray
    placed: dict[str, Placed]
    release_time: float
    times: np.ndarray
    arms: list[ArmTrack]
    objects: dict[str, np.ndarray]
    object_times: np.ndarray
    residuals: dict[str, float]  # per moved object: the hand's last inverse-kinematics position residual, m
    kinds: dict[str, str]  # per moved object: "tool", "free" or "pendulum"
    piece: str

    def log_to(self, rec: Any, meshes: bool = True) -> None:
        """Log the arms (meshes from the URDF unless ``meshes`` is False, animated link poses) and the carried
        objects to ``rec``."""
        from phyplan.robot.rerun_log import log_execution

        log_execution(rec, self, meshes=meshes)

    def log_assets(self, rec: Any) -> None:
        """Log the arms' static meshes alone (shared by every trial of a context's recording)."""
        from phyplan.robot.rerun_log import log_meshes

        log_meshes(rec, [track.name for track in self.arms])


class _Builder(Engine):
    """The fine simulator's object builders, pointed at the staging world's client."""

    def __init__(self, cid: int):
        self.cid = cid


class Executor:
    """The staging world of one task: its arms and the objects they move, built once and branched per trial."""

    def __init__(self, task: Task):
        spec = task.spec
        self.task = task
        if not spec.robots:
            raise TaskFileError(
                task.source, [("robots", "the task lists no robots; robot execution needs at least one arm")]
            )
        self.jobs = self._jobs(task)
        self.cid = pb.connect(pb.DIRECT)
        self.plan_cid = pb.connect(pb.DIRECT)
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        for attr in ("cid", "plan_cid"):
            if getattr(self, attr, -1) >= 0:
                pb.disconnect(physicsClientId=getattr(self, attr))
                setattr(self, attr, -1)

    # -- what must be done --------------------------------------------------------------------------
    @staticmethod
    def _jobs(task: Task) -> list[Job]:
        spec = task.spec
        jobs: dict[str, Job] = {}
        for i, (param, act) in enumerate(zip(task.action_space.params, spec.actions, strict=True)):
            obj = spec.object(param.object)
            kind: Kind = "pendulum" if obj.type == "pendulum" else ("tool" if obj.fixed else "free")
            allowed = ("yaw", "release_angle") if kind == "pendulum" else ("x", "y", "z", "yaw")
            if param.mode not in allowed:
                raise TaskFileError(
                    task.source,
                    [
                        (
                            f"actions[{i}].mode",
                            f"the arms cannot set {param.mode!r} of {param.object!r} (a {obj.type}); robot "
                            f"execution sets {list(allowed)} of a {'pendulum' if kind == 'pendulum' else obj.type}",
                        )
                    ],
                )
            pivot = tuple(act.pivot) if act.pivot is not None else None
            jobs.setdefault(param.object, Job(param.object, kind, obj, [])).params.append((i, param, pivot))
        # tools are set first, then the objects that are released, all at once
        return sorted(jobs.values(), key=lambda j: j.releases)

    # -- building -----------------------------------------------------------------------------------
    def _build(self) -> None:
        cid, spec = self.cid, self.task.spec
        pb.setGravity(0, 0, -spec.physics.gravity, physicsClientId=cid)
        pb.setTimeStep(spec.physics.timestep, physicsClientId=cid)
        self.dt = spec.physics.timestep
        self.arms = [Arm(r, cid, self.plan_cid) for r in spec.robots]
        builder = _Builder(cid)
        for job in self.jobs:
            obj = job.spec
            if job.kind == "pendulum":
                job.body = self._mounted_pendulum(job)
            else:
                job.body = builder.build(Placed(obj, tuple(obj.position), obj.yaw))  # type: ignore[arg-type, assignment]
                job.grasp_offset = np.array(self._grasp_point(obj))
            for link in range(-1, pb.getNumJoints(job.body, physicsClientId=cid)):
                pb.setCollisionFilterGroupMask(job.body, link, 0, 0, physicsClientId=cid)
        self._delegate()
        self.homes = {arm.name: np.array(HOME) for arm in self.arms}
        for job in self.jobs:
            if job.kind == "free":  # it starts in its arm's hand
                pos, yaw = self._hand_target(job, np.zeros(3), 0.0, job.spec.yaw, start=True)
                q, _ = job.arm.solve(pos, yaw, np.array(HOME))  # type: ignore[union-attr]
                self.homes[job.arm.name] = q  # type: ignore[union-attr]
        for arm in self.arms:
            arm.reset(self.homes[arm.name])
        self.state = pb.saveState(physicsClientId=cid)

    def _mounted_pendulum(self, job: Job) -> int:
        """The pendulum on a turntable: a vertical revolute joint through the yaw parameter's pivot carries the
        swing joint at the pendulum's pivot, so turning the bob's plane moves the pivot as the action says."""
        obj, cid = job.spec, self.cid
        axis = self._pendulum_axis(job)
        offset = _rot(-obj.yaw, np.array(obj.pivot[:2]) - axis)
        bob = pb.createCollisionShape(
            pb.GEOM_BOX,
            halfExtents=[obj.bob_size / 2] * 3,
            collisionFramePosition=[0, 0, -obj.length],
            physicsClientId=cid,
        )
        body = pb.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=-1,
            basePosition=[axis[0], axis[1], obj.pivot[2]],
            baseOrientation=yaw_quaternion(obj.yaw),
            linkMasses=[0.05, obj.bob_mass],
            linkCollisionShapeIndices=[-1, bob],
            linkVisualShapeIndices=[-1, -1],
            linkPositions=[[0, 0, 0], [offset[0], offset[1], 0]],
            linkOrientations=[[0, 0, 0, 1]] * 2,
            linkInertialFramePositions=[[0, 0, 0], [0, 0, -obj.length]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
            linkParentIndices=[0, 1],
            linkJointTypes=[pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE],
            linkJointAxis=[[0, 0, 1], [0, -1, 0]],
            physicsClientId=cid,
        )
        for j in (0, 1):
            pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, force=0, physicsClientId=cid)
            pb.changeDynamics(body, j, jointDamping=0.0, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        return body

    @staticmethod
    def _pendulum_axis(job: Job) -> np.ndarray:
        pivots = [pivot for _, p, pivot in job.params if p.mode == "yaw"]
        return np.array(pivots[0] if pivots and pivots[0] is not None else job.spec.pivot[:2], dtype=np.float64)

    @staticmethod
    def _grasp_point(obj: Any) -> tuple[float, float, float]:
        """Where the hand takes hold of an object, in its own frame: the top centre (a sphere's centre)."""
        if obj.type == "sphere":
            return (0.0, 0.0, 0.0)
        if obj.type == "wedge":
            return (0.0, 0.0, obj.size[1] / 2 * math.tan(obj.incline))  # the incline above the centre
        if obj.type == "cylinder":
            return (0.0, 0.0, obj.height / 2)
        return (0.0, 0.0, obj.size[2] / 2)

    # -- geometry of the targets --------------------------------------------------------------------
    def _dummy_context(self) -> Context:
        return Context(0, (0.0, 0.0, 0.0), self.task.piece_start, 1.0)

    def _target(self, job: Job, action: np.ndarray) -> tuple[np.ndarray, float]:
        """The commanded pose of a tool or free body: its position and yaw after the action."""
        placed = place(self.task, self._dummy_context(), action, need_latents=False)[job.name]
        return np.array(placed.position), placed.yaw

    def _object_path(self, job: Job, action: np.ndarray) -> Callable[[float], tuple[np.ndarray, float]]:
        """The object's pose along its carry, s in [0, 1]: a turn about the pivot plus a straight translation."""
        obj = job.spec
        p0, y0 = np.array(obj.position, dtype=np.float64), float(obj.yaw)
        p1, y1 = self._target(job, action)
        turn = y1 - y0
        yaw_pivots = [pivot for _, p, pivot in job.params if p.mode == "yaw"]
        centre = np.array(yaw_pivots[0] if yaw_pivots and yaw_pivots[0] is not None else p0[:2])
        turned_end = np.r_[centre + _rot(turn, p0[:2] - centre), p0[2]]
        shift = p1 - turned_end

        def at(s: float) -> tuple[np.ndarray, float]:
            pos = np.r_[centre + _rot(s * turn, p0[:2] - centre), p0[2]] + s * shift
            return pos, y0 + s * turn

        return at

    def _hand_target(self, job: Job, pos: np.ndarray, turn: float, yaw: float, start: bool) -> tuple[np.ndarray, float]:
        """The hand pose that holds a tool or free body at ``pos`` (``start``: its resting pose) with ``yaw``."""
        obj = job.spec
        if start:
            pos = np.array(obj.position, dtype=np.float64)
        point = pos + np.r_[_rot(yaw, job.grasp_offset[:2]), job.grasp_offset[2]]
        hand0 = self._grasp_yaw(job, turn)
        return point, hand0 + (yaw - obj.yaw)

    def _grasp_yaw(self, job: Job, turn: float) -> float:
        """The hand's yaw at the grasp: the whole turn is centred on the middle of the wrist's travel.

        A tool or a free body is held at its top centre (or its centre) in any yaw; a pendulum's bob is held with
        the fingers closing across its plane, so that yaw is fixed up to a multiple of pi (the gripper is symmetric).
        """
        arm = job.arm
        assert arm is not None
        obj = job.spec
        here = np.array(obj.position if job.kind != "pendulum" else obj.pivot, dtype=np.float64)
        want = arm.neutral_yaw(here) - turn / 2
        if job.kind != "pendulum":
            return want
        return obj.yaw + math.pi * round((want - obj.yaw) / math.pi)

    def _bob(self, job: Job, turn: float, angle: float) -> np.ndarray:
        """Where the bob is with its plane turned by ``turn`` on the mount and swung out to ``angle``."""
        obj = job.spec
        axis = self._pendulum_axis(job)
        arm_xy = np.array(obj.pivot[:2]) - axis + _rot(obj.yaw, np.array([obj.length * math.sin(angle), 0.0]))
        xy = axis + _rot(turn, arm_xy)
        return np.r_[xy, obj.pivot[2] - obj.length * math.cos(angle)]

    def _pendulum_command(self, job: Job, action: np.ndarray) -> tuple[float, float]:
        turn, angle = 0.0, 0.0
        for i, p, _ in job.params:
            if p.mode == "yaw":
                turn = float(action[i])
            else:
                angle = float(action[i])
        return turn, angle

    def _grasp_poses(self, job: Job, action: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """The hand poses a job needs for one action: its grasp and its final pose (and for a tool, both lifted)."""
        if job.kind == "pendulum":
            turn, angle = self._pendulum_command(job, action)
            hand0 = self._grasp_yaw(job, turn)
            return [(self._bob(job, 0.0, 0.0), hand0), (self._bob(job, turn, angle), hand0 + turn)]
        pos, yaw = self._target(job, action)
        turn = yaw - job.spec.yaw
        start = self._hand_target(job, pos, turn, job.spec.yaw, start=True)
        end = self._hand_target(job, pos, turn, yaw, start=False)
        poses = [start, end]
        if job.kind == "tool":
            poses += [(p + UP * CLEARANCE, y) for p, y in (start, end)]
        return poses

    # -- delegation ---------------------------------------------------------------------------------
    def _samples(self, job: Job) -> list[np.ndarray]:
        """Actions that span the job's parameters (low, middle, high; five values for a wide turn), with every
        other parameter at its middle."""
        space = self.task.action_space
        mid = (space.low + space.high) / 2
        grids = []
        for i, p, _ in job.params:
            n = 5 if p.high - p.low > math.pi else 3
            grids.append([(i, v) for v in np.linspace(p.low, p.high, n)])
        out = []
        for combo in np.array(np.meshgrid(*[range(len(g)) for g in grids], indexing="ij")).reshape(len(grids), -1).T:
            a = mid.copy()
            for g, k in zip(grids, combo, strict=True):
                a[g[k][0]] = g[k][1]
            out.append(a)
        return out

    def _delegate(self) -> None:
        """Give each job to the first arm (in the task's order) that reaches every pose it needs."""
        holding: set[str] = set()
        free_hands: set[str] = set()
        for job in sorted(self.jobs, key=lambda j: not j.releases):  # releases claim their arms first
            misses: list[str] = []
            for arm in self.arms:
                if (job.releases and arm.name in holding) or (not job.releases and arm.name in free_hands):
                    continue
                job.arm = arm
                worst = self._worst_reach(job, arm)
                if worst is None:
                    break
                misses.append(worst)
                job.arm = None
            if job.arm is None:
                i = job.params[0][0]
                names = ", ".join(
                    f"{p.name!r} ({p.mode} in [{p.low:.3g}, {p.high:.3g}] {p.unit})" for _, p, _ in job.params
                )
                detail = "; ".join(misses) if misses else "every robot's hand is already taken"
                raise TaskFileError(
                    self.task.source,
                    [
                        (
                            f"actions[{i}].object",
                            f"no robot reaches {job.name!r} for every value of {names}: {detail}. A Panda reaches "
                            f"{REACH} m from its shoulder; move a robot (robots[k].position) closer or add one",
                        )
                    ],
                )
            if job.releases:
                holding.add(job.arm.name)
                if job.kind == "free":
                    free_hands.add(job.arm.name)

    def _worst_reach(self, job: Job, arm: Arm) -> str | None:
        """None if ``arm`` reaches every pose of ``job``; otherwise where it falls short, in words."""
        for action in self._samples(job):
            for pos, yaw in self._grasp_poses(job, action):
                far = float(np.linalg.norm(pos - arm.shoulder))
                if far > REACH + 0.05:
                    return (
                        f"the shoulder of robot {arm.name!r} (base at {tuple(round(v, 3) for v in arm.base_position)})"
                        f" is {far:.2f} m from the grasp point {tuple(round(float(v), 3) for v in pos)}"
                    )
                _, residual = arm.solve(pos, yaw, np.array(HOME))
                if residual > REACH_TOLERANCE:
                    return (
                        f"robot {arm.name!r} at {tuple(round(v, 3) for v in arm.base_position)} misses the grasp "
                        f"point {tuple(round(float(v), 3) for v in pos)} by {residual * 1000:.1f} mm"
                    )
        return None

    # -- running one trial --------------------------------------------------------------------------
    def execute(self, context: Context, action: np.ndarray) -> Execution:
        """Restore the staging world, carry out ``action`` with the arms, and measure the scene at release."""
        cid = self.cid
        pb.restoreState(self.state, physicsClientId=cid)
        self._t, self._k = 0.0, 0
        self._carried: dict[str, tuple[Arm, tuple, tuple]] = {}  # kinematic tools: arm, offset (pos, orn)
        self._times: list[float] = []
        self._arm_samples: dict[str, list[np.ndarray]] = {a.name: [] for a in self.arms}
        self._obj_samples: dict[str, list[np.ndarray]] = {j.name: [] for j in self.jobs}
        self._recording_objects = True
        self._residuals: dict[str, float] = {}
        constraints: dict[str, int] = {}
        for arm in self.arms:
            arm.reset(self.homes[arm.name])
        for job in self.jobs:
            if job.kind == "free":
                arm = job.arm
                assert arm is not None
                arm.command(arm.q, self._finger_width(job))
                constraints[job.name] = arm.grasp(job.body, -1, point=False)
        self._record()

        for job in self.jobs:
            if job.kind == "tool":
                self._place_tool(job, action)
            elif job.kind == "pendulum":
                constraints[job.name] = self._raise_bob(job, action)
            else:
                self._carry_free(job, action)
        self._hold(SETTLE)

        placed = place(self.task, context, action)
        realised = np.array(action, dtype=np.float64)
        for job in self.jobs:
            placed[job.name], values = self._measure(job, placed[job.name], action)
            for i, v in values.items():
                realised[i] = v
        release_time = self._t
        self._record(force=True)
        object_times = np.array(self._times)
        objects = {name: np.array(s) for name, s in self._obj_samples.items()}
        self._recording_objects = False
        releasing = [j.arm for j in self.jobs if j.releases]
        for c in constraints.values():
            pb.removeConstraint(c, physicsClientId=cid)
        for arm in releasing:
            assert arm is not None
            arm.command(arm.q, FINGER_OPEN)
        self._retreat([a for a in releasing if a is not None])
        return Execution(
            realised=realised,
            placed=placed,
            release_time=release_time,
            times=np.array(self._times),
            arms=[ArmTrack(a.name, np.array(self._arm_samples[a.name])) for a in self.arms],
            objects=objects,
            object_times=object_times,
            residuals=dict(self._residuals),
            kinds={j.name: j.kind for j in self.jobs},
            piece=self.task.spec.piece,
        )

    def _finger_width(self, job: Job) -> float:
        obj = job.spec
        if obj.type == "pendulum":
            half = obj.bob_size / 2
        elif obj.type in ("sphere", "cylinder"):
            half = obj.radius
        elif obj.type == "wedge":
            half = obj.size[0] / 2
        else:
            half = obj.size[1] / 2
        return min(FINGER_OPEN, half)

    def _step(self) -> None:
        pb.stepSimulation(physicsClientId=self.cid)
        self._t += self.dt
        self._k += 1
        for name, (arm, rel_pos, rel_orn) in self._carried.items():
            hand_pos, hand_orn = arm.hand()
            pos, orn = pb.multiplyTransforms(hand_pos.tolist(), hand_orn, rel_pos, rel_orn)
            pb.resetBasePositionAndOrientation(self._job(name).body, pos, orn, physicsClientId=self.cid)
        if self._k % RECORD_EVERY == 0:
            self._record()

    def _job(self, name: str) -> Job:
        return next(j for j in self.jobs if j.name == name)

    def _record(self, force: bool = False) -> None:
        if force and self._times and math.isclose(self._times[-1], self._t):
            return
        self._times.append(self._t)
        for arm in self.arms:
            self._arm_samples[arm.name].append(arm.link_poses())
        if self._recording_objects:
            for job in self.jobs:
                if job.kind == "pendulum":
                    pivot = pb.getLinkState(job.body, 1, computeForwardKinematics=1, physicsClientId=self.cid)
                    self._obj_samples[job.name].append(np.r_[pivot[4], pivot[0], 0.0])  # pivot, bob (as 7 values)
                else:
                    pos, orn = pb.getBasePositionAndOrientation(job.body, physicsClientId=self.cid)
                    self._obj_samples[job.name].append(np.r_[pos, orn])

    def _hold(self, seconds: float) -> None:
        for _ in range(round(seconds / self.dt)):
            self._step()

    def _grip(self, arm: Arm, width: float) -> None:
        arm.command(arm.q, width)
        self._hold(GRIP_TIME)

    def _move(self, arm: Arm, path: Callable[[float], tuple[np.ndarray, float]], job: Job | None = None) -> None:
        """Drive the hand along ``path`` (s in [0, 1] -> position, yaw) with a minimum-jerk timing.

        Waypoints are solved by inverse kinematics, each from the one before; joint targets are interpolated
        between them at every physics step and tracked by position control.
        """
        samples = [path(s) for s in np.linspace(0.0, 1.0, 21)]
        length = sum(float(np.linalg.norm(b[0] - a[0])) for a, b in itertools.pairwise(samples))
        turn = abs(samples[-1][1] - samples[0][1])
        duration = max(MIN_MOVE, length / SPEED, turn / TURN)
        n_way = max(2, math.ceil(duration * WAYPOINT_RATE))
        qs, seed, residual = [arm.q], arm.q, 0.0
        for k in range(1, n_way + 1):
            pos, yaw = path(_min_jerk(k / n_way))
            seed, residual = arm.solve(pos, yaw, seed)
            qs.append(seed)
        if job is not None:
            self._residuals[job.name] = residual
        n_steps = max(1, round(duration / self.dt))
        fingers = arm.fingers
        for i in range(1, n_steps + 1):
            u = i / n_steps * n_way
            k = min(int(u), n_way - 1)
            arm.command(qs[k] + (u - k) * (qs[k + 1] - qs[k]), fingers)
            self._step()

    def _line(self, arm: Arm, pos: np.ndarray, yaw: float) -> Callable[[float], tuple[np.ndarray, float]]:
        """A straight path from where the arm's targets put the hand now to ``pos`` at ``yaw``."""
        p0, y0 = arm.forward(arm.q)
        y0 = _wrap_near(y0, yaw)
        return lambda s: (p0 + s * (pos - p0), y0 + s * (yaw - y0))

    def _place_tool(self, job: Job, action: np.ndarray) -> None:
        arm = job.arm
        assert arm is not None
        target, yaw = self._target(job, action)
        turn = yaw - job.spec.yaw
        grasp, hand0 = self._hand_target(job, target, turn, job.spec.yaw, start=True)
        up = UP * CLEARANCE
        self._move(arm, self._line(arm, grasp + up, hand0))
        self._move(arm, self._line(arm, grasp, hand0))
        self._grip(arm, self._finger_width(job))
        hand_pos, hand_orn = arm.hand()
        obj_pos, obj_orn = pb.getBasePositionAndOrientation(job.body, physicsClientId=self.cid)
        inv = pb.invertTransform(hand_pos.tolist(), hand_orn)
        self._carried[job.name] = (arm, *pb.multiplyTransforms(inv[0], inv[1], obj_pos, obj_orn))
        self._move(arm, self._line(arm, grasp + up, hand0))
        carry = self._object_path(job, action)

        def lifted(s: float) -> tuple[np.ndarray, float]:
            pos, y = carry(s)
            return self._hand_target(job, pos, turn, y, start=False)[0] + up, hand0 + (y - job.spec.yaw)

        self._move(arm, lifted)
        end, hand1 = self._hand_target(job, target, turn, yaw, start=False)
        self._move(arm, self._line(arm, end, hand1), job)
        self._hold(SETTLE)  # let the hand settle before letting go
        del self._carried[job.name]
        self._grip(arm, FINGER_OPEN)
        self._move(arm, self._line(arm, end + UP * RETRACT, hand1))

    def _carry_free(self, job: Job, action: np.ndarray) -> None:
        arm = job.arm
        assert arm is not None
        turn = self._target(job, action)[1] - job.spec.yaw
        carry = self._object_path(job, action)

        def hand(s: float) -> tuple[np.ndarray, float]:
            pos, y = carry(s)
            return self._hand_target(job, pos, turn, y, start=False)

        self._move(arm, hand, job)

    def _raise_bob(self, job: Job, action: np.ndarray) -> int:
        arm = job.arm
        assert arm is not None
        turn, angle = self._pendulum_command(job, action)
        hand0 = self._grasp_yaw(job, turn)
        rest = self._bob(job, 0.0, 0.0)
        self._move(arm, self._line(arm, rest + UP * CLEARANCE, hand0))
        self._move(arm, self._line(arm, rest, hand0))
        self._grip(arm, self._finger_width(job))
        constraint = arm.grasp(job.body, 1, point=True)
        self._move(arm, lambda s: (self._bob(job, 0.0, s * angle), hand0))
        self._move(arm, lambda s: (self._bob(job, s * turn, angle), hand0 + s * turn), job)
        self._servo(job, self._bob(job, turn, angle), hand0 + turn)
        return constraint

    def _servo(self, job: Job, goal: np.ndarray, yaw: float) -> None:
        """Close the loop on the bob itself: the arm sags a little under its weight and the grasp gives, so
        shift the hand by the bob's measured offset from where it should be, a few times, letting it settle."""
        arm = job.arm
        assert arm is not None
        hand = goal.copy()
        for _ in range(SERVO_ROUNDS):
            self._hold(SERVO_HOLD)
            bob = np.array(pb.getLinkState(job.body, 1, physicsClientId=self.cid)[0])
            hand += goal - bob
            q, self._residuals[job.name] = arm.solve(hand, yaw, arm.q)
            arm.command(q)

    def _retreat(self, arms: list[Arm]) -> None:
        """Every releasing hand backs straight up out of the way, at once."""
        for arm in arms:
            arm.command(arm.q, FINGER_OPEN)
        self._hold(GRIP_TIME)
        plans = []
        for arm in arms:
            pos, yaw = arm.forward(arm.q)
            plans.append((arm, pos, yaw))
        duration = max(MIN_MOVE, RETRACT / SPEED)
        n_way = max(2, math.ceil(duration * WAYPOINT_RATE))
        paths = []
        for arm, pos, yaw in plans:
            qs, seed = [arm.q], arm.q
            for k in range(1, n_way + 1):
                seed, _ = arm.solve(pos + UP * (RETRACT * _min_jerk(k / n_way)), yaw, seed)
                qs.append(seed)
            paths.append((arm, qs))
        n_steps = max(1, round(duration / self.dt))
        for i in range(1, n_steps + 1):
            u = i / n_steps * n_way
            k = min(int(u), n_way - 1)
            for arm, qs in paths:
                arm.command(qs[k] + (u - k) * (qs[k + 1] - qs[k]))
            self._step()
        self._record(force=True)

    def _measure(self, job: Job, placed: Placed, action: np.ndarray) -> tuple[Placed, dict[int, float]]:
        """The object's state now (just before release) as a placement, and the action values it realises."""
        cid, obj = self.cid, job.spec
        values: dict[int, float] = {}
        if job.kind == "pendulum":
            (turn, _, _, _), (angle, spin, _, _) = pb.getJointStates(job.body, [0, 1], physicsClientId=cid)
            pivot = pb.getLinkState(job.body, 1, computeForwardKinematics=1, physicsClientId=cid)[4]
            for i, p, _ in job.params:
                values[i] = turn if p.mode == "yaw" else angle
            return replace(placed, position=tuple(pivot), yaw=obj.yaw + turn, angle=angle, spin=spin), values
        pos, orn = pb.getBasePositionAndOrientation(job.body, physicsClientId=cid)
        vel = pb.getBaseVelocity(job.body, physicsClientId=cid)[0] if job.kind == "free" else (0.0, 0.0, 0.0)
        yaw = _wrap_near(_yaw_of(orn), placed.yaw)
        for i, p, _ in job.params:
            values[i] = yaw - obj.yaw if p.mode == "yaw" else pos["xyz".index(p.mode)]
            if p.mode == "yaw":
                values[i] = _wrap_near(values[i], float(action[i]))
        return replace(placed, position=tuple(pos), yaw=yaw, velocity=tuple(vel)), values
