"""Carrying out an action with the task's arms, in one pybullet world with the scene, from the first motion to
the piece's landing.

Every action parameter sets a mode of an object, and the arms realise it by what they do to that object:

* a **tool** (a fixed body: the wedge, the bridge) with ``x``/``y``/``z``/``yaw`` modes is picked up at its
  resting pose, carried along the rotation about the parameter's pivot (and any translation), set down and let
  go; the arm then retracts;
* a **free body** (the ball) with ``x``/``y``/``z``/``yaw`` modes starts in its arm's hand, is carried to its
  pose, held still and released;
* a **pendulum**'s bob (``yaw``, ``release_angle``) is grasped at rest, raised to the angle in its plane,
  swung round to the plane's yaw on its mount, held still and released.

The arms' world holds the scene as the fine simulator builds it (an ``Engine`` of the pybullet plugin on the
arms' client), the arms and, per pendulum the arms move, a twin on a turntable (a vertical joint through the
yaw parameter's pivot), with contacts on throughout. It is built once per task and branched per trial with
``saveState``/``restoreState`` (after dropping every contact; the engine's contact model solves the contacts in an
order that does not depend on the broadphase's history), so that no trial depends on the one before; the context's goal
and hidden parameters are set on the restored world. A carried tool follows the hand and collides, is servoed
onto its target and comes to rest on its supports when let go; the ball and the bob (held from the side, on its
rod) are held by grasp constraints and released by removing them once the fingers have opened. From the
release to the landing the scene runs on in the same world, the scene's own pendulum in place of its twin: the
releasing arms back away, the others fold on or stand where they folded, and the piece strikes them (and they
give) if it flies into them. The release waits for the releasing hands alone; a trial in which an arm still
folding at the release touches anything that moves is carried out again with the release waiting for every arm.
An idle arm sleeps (out of the dynamics until commanded or struck). The action the arms realised, read from the
moved objects at release, is what the planner learns from.

Every motion is planned against a copy of the scene in a planning client (:mod:`.collision`): its
waypoints keep ``MARGIN`` from everything; a blocked free motion (reaching toward an object, backing away) is
re-planned in joint space by RRT-Connect; a blocked motion that must follow its path (carrying, raising the bob)
or a free one with no path raises :class:`.collision.NoPathError` naming the arm, the object and
the obstacle. During execution the simulated arms are measured against the scene: the deepest penetration and
the smallest clearance go into the trial's record.

The arms of different jobs work at the same time (each arm's jobs in turn): each arm's work is a generator that
yields at every physics step it waits for, and :meth:`Executor._run` steps the world while any goes on. A motion
is announced while it lasts (:class:`Ahead`: its joint targets step by step, the tool the hand carries, the bob
it swings), and every motion planned meanwhile is checked against where the others will be when it reaches each
waypoint. Where two arms' ways cross, the arm whose job comes first goes first: a blocked arm whose way an
earlier job may clear waits for that job to end. A trial whose arms find no path together is carried out again
from the start one job after another, as the jobs are listed.
"""

from __future__ import annotations

import itertools
import math
import zlib
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any, Literal, TypeVar

import numpy as np
import pybullet as pb

from phyplan.core.errors import TaskFileError
from phyplan.core.space import ActionParam
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track
from phyplan.plugins.simulators.pybullet.engine import Engine, set_dynamics
from phyplan.plugins.simulators.pybullet.robot.arm import (
    FINGER_OPEN,
    GRASP_LINK,
    REACH,
    SOLVED,
    Arm,
    sleep_body,
    top_down,
    wake_body,
)
from phyplan.plugins.simulators.pybullet.robot.collision import (
    CARRIED,
    FAR,
    HAND_LINKS,
    MARGIN,
    QUERY,
    RRT_BUDGET,
    Clearance,
    Nearest,
    NoPathError,
    joint_line,
    rrt_connect,
)
from phyplan.plugins.simulators.pybullet.robot.execution import ArmTrack, Execution
from phyplan.plugins.simulators.pybullet.robot.sweep import check_bases
from phyplan.taskfile.scene import Placed, place, yaw_quaternion
from phyplan.taskfile.schema import OBJECT_SPECS, ObjectBase

SPEED = 1.0  # m/s of the hand along a free path (reaching, backing away)
TURN = 2.5  # rad/s of the hand's yaw
JOINT_SPEED = 2.5  # rad/s of the fastest joint along a joint-space path
MIN_MOVE = 0.15  # s: the shortest free motion
# m/s, s: and along a path that must be followed (carrying, setting down, closing in on and raising a bob): a
# brisk one ended with the hand turned off a bob raised level with its pivot (slide, seed 0, context 11: its
# plane 0.017 rad past its yaw), and with a forearm inside the margin over the wedge it set down (bounce, seed 1)
FOLLOW_SPEED, FOLLOW_MIN_MOVE = 0.5, 0.25
WAYPOINT_RATE = 30.0  # Hz: inverse-kinematics waypoints; joint targets are interpolated between them
FOLLOW_RATE = 60.0  # Hz: and along a path that must be followed (each pose solved from one close by)
# m: a waypoint inside a free path is solved to this (its end, and every waypoint of a path that must be followed,
# to ``SOLVED``): a tenth of a millimetre is far inside the margin, and most then take one call of the solver. A
# followed path solved so (or at 30 Hz) ended with the hand turned off a bob raised level with its pivot (slide,
# seed 0, context 11: centimetres from the direct landing), as faster followed paths had (see FOLLOW_SPEED)
INNER_TOLERANCE = 1e-4
CLEARANCE = 0.08  # m: approach and lift height above a grasp
RETRACT = 0.15  # m: how far a hand backs away upward after letting go
SETTLE = 0.3  # s: holding still before the release
GRIP_TIME = 0.15  # s: closing or opening the fingers
GRIP_GAP = 0.002  # m: each finger stays this far off a held ball or bob (the grasp constraint holds it)
SERVO_ROUNDS = 3  # corrections of a held bob's position before the release
SERVO_HOLD = 0.1  # s: settling before each correction
# s: the arms' world steps no finer than this until the release: the arms' motors, grasps and set-down tools need no
# finer step, and a task whose flight does (Bounce's 1/960 s) would pay four times over for the seconds of arm
# motion before it. From the release on the world steps at the task's own step.
ARM_STEP = 1 / 240
RECORD_EVERY = 6  # physics steps between recorded (and measured) samples
REACH_TOLERANCE = 1e-3  # m: an inverse-kinematics residual above this is out of reach
PATH_TOLERANCE = 0.02  # m: a hand that misses a waypoint of a path it must follow by more (its end by a quarter) cannot
ROD_RADIUS = 0.004  # m: the pendulum's rod, an obstacle to the arms (it has no mass and does not touch the scene)
SETTLE_REACH = 0.01  # m: a tool let go this close above (or in) its supports comes to rest on them
PENETRATION_TOLERANCE = 0.002  # m: a carried tool may read this far into what it is set down on (a mesh margin)
RESTING = 5e-4  # m: a free body this close to its place when the piece is released was not disturbed
REST_SPEED = 1e-3  # m/s: and it is at rest below this speed
GRASP_MARGIN = 0.02  # m: where a pendulum is held must keep this clear at the sampled actions (paths go between)
TIMED_CHECK = 4  # physics steps between the checked targets of a joint motion while another arm is on its way
RETRY = 12  # physics steps: a motion blocked by an arm moving in the background is checked again this much later
JUMP = 0.3  # rad: a joint that moves more between two waypoints of a hand path cannot follow it
# rad²/s²: an arm whose squared joint speeds sum to less is still (a tenth of pybullet's own threshold, 0.05)
STILL = 0.005
PARK = (1000.0, 0.0, 1000.0)  # where a body waits out of the way: far from everything, and above every plane
TUCK = (0.0, -1.2, 0.0, -3.0, 0.0, 1.8, math.pi / 4)  # an idle arm, folded back over its base

UP = np.array([0.0, 0.0, 1.0])

Kind = Literal["tool", "free", "pendulum"]
T = TypeVar("T")
_ENDED = object()  # what next() gives for a chain of work that has ended

#: What an arm's work is written as: a generator that yields once for every physics step it waits for (see
#: :meth:`Executor._run`), so that the arms of different jobs work at the same time, each step by step.
Steps = Generator[None, None, T]


class _Disturbed(Exception):
    """An arm released before it had stopped touched something that moves in the flight: the trial is carried out
    again with the release waiting for every arm (see :meth:`Executor.trial`)."""


@dataclass(frozen=True)
class Handling:
    """How the arms deal with one object, read from its spec's geometry facts: where a hand takes hold of it, in
    its own frame, and half the width the fingers close on (None: the arms cannot hold it); whether it swings on
    a pivot (a pendulum, raised and let go) and whether it is unbounded (a plane)."""

    grasp: tuple[float, float, float] | None = None
    grip: float | None = None
    swings: bool = False
    unbounded: bool = False


def handling(obj: Any) -> Handling:
    """The arms' handling of ``obj`` (an obstacle's, for a type whose spec declares no grip)."""
    swings = hasattr(obj, "swing_angle")
    try:
        grip, grasp = float(obj.grip_width), tuple(obj.grasp_point)
    except (NotImplementedError, AttributeError):
        grip, grasp = None, None
    return Handling(grasp, grip, swings, bool(getattr(obj, "ground", False)))  # type: ignore[arg-type]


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


def _quaternion(m: np.ndarray) -> tuple[float, ...]:
    """A rotation matrix as a unit quaternion (x, y, z, w)."""
    t = float(np.trace(m))
    if t > 0:
        k = math.sqrt(t + 1.0) * 2
        q = ((m[2, 1] - m[1, 2]) / k, (m[0, 2] - m[2, 0]) / k, (m[1, 0] - m[0, 1]) / k, k / 4)
    else:
        i = int(np.argmax(np.diag(m)))
        j, n = (i + 1) % 3, (i + 2) % 3
        k = math.sqrt(1.0 + m[i, i] - m[j, j] - m[n, n]) * 2
        v = [0.0, 0.0, 0.0]
        v[i], v[j], v[n] = k / 4, (m[j, i] + m[i, j]) / k, (m[n, i] + m[i, n]) / k
        q = (*v, (m[n, j] - m[j, n]) / k)
    return tuple(float(x) for x in np.array(q) / np.linalg.norm(q))


def _as_quaternion(orn: float | tuple[float, ...]) -> np.ndarray:
    return np.array(top_down(orn) if np.isscalar(orn) else orn, dtype=np.float64)  # type: ignore[arg-type]


def _angle(a: float | tuple[float, ...], b: float | tuple[float, ...]) -> float:
    """How far a hand turns from orientation ``a`` to ``b`` (each a top-down yaw or a quaternion), rad."""
    if np.isscalar(a) and np.isscalar(b):
        return abs(float(b) - float(a))  # type: ignore[arg-type]
    return 2 * math.acos(min(1.0, abs(float(_as_quaternion(a) @ _as_quaternion(b)))))


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> tuple[float, ...]:
    if a @ b < 0:
        b = -b
    dot = min(1.0, float(a @ b))
    theta = math.acos(dot)
    if theta < 1e-9:
        return tuple(a)
    out = (math.sin((1 - s) * theta) * a + math.sin(s * theta) * b) / math.sin(theta)
    return tuple(out / np.linalg.norm(out))


def _along(route: list[np.ndarray], n: int) -> list[np.ndarray]:
    """``n`` joint targets evenly spaced along the joint waypoints ``route``, straight between them (one target per
    physics step; the first waypoint, where the arm's targets are now, left out)."""
    m, out = len(route) - 1, []
    for i in range(1, n + 1):
        u = i / n * m
        k = min(int(u), m - 1)
        out.append(route[k] + (u - k) * (route[k + 1] - route[k]))
    return out


def _timed(route: list[np.ndarray], dt: float) -> list[np.ndarray]:
    """Joint targets at every physics step along a joint-space polyline, minimum-jerk over its length."""
    seg = [float(np.abs(b - a).max()) for a, b in itertools.pairwise(route)]
    total = sum(seg)
    cum = np.r_[0.0, np.cumsum(seg)]
    n_steps = max(1, round(max(MIN_MOVE, total / JOINT_SPEED) / dt))
    out = []
    for i in range(1, n_steps + 1):
        d = _min_jerk(i / n_steps) * total
        k = min(int(np.searchsorted(cum, d, side="right")) - 1, len(seg) - 1)
        f = (d - cum[k]) / seg[k] if seg[k] > 0 else 1.0
        out.append(route[k] + f * (route[k + 1] - route[k]))
    return out


@dataclass
class Job:
    """One object the arms move, the action parameters that say how, and the arm that does it."""

    name: str
    kind: Kind
    spec: Any
    params: list[tuple[int, ActionParam, tuple[float, float] | None]]  # (index in the action, param, pivot)
    arm: Arm | None = None
    body: int = -1  # in the physics client: the object's body (a pendulum: its turntable twin)
    plan_body: int = -1  # the same in the planning client
    rod: tuple[int, int] = (-1, -1)  # a pendulum's rod in the physics and the planning client
    supports: frozenset[str] = frozenset()  # the objects a tool rests on (touching them is no collision)
    rests_on: dict[str, float] = field(default_factory=dict)  # a tool: its supports' distances (as pybullet reads
    # them, a collision margin in) where the task file puts it
    rod_grasp: float = 0.0  # a pendulum: how far up its rod from the bob's centre the hand holds it, m
    flip: int = 1  # a pendulum: which way round the hand holds it (the gripper is symmetric), this trial
    grasp_flip: int = 1  # and as chosen when the world was built
    grasp_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # grasp point in the object's frame

    @property
    def releases(self) -> bool:
        return self.kind != "tool"


@dataclass
class Ahead:
    """A motion an arm is carrying out, as the other arms' planning sees it: its joint targets, one per physics
    step (``done`` of them commanded so far), and what moves with them: the tool its hand carries (``follow``:
    the job and the offset from the hand) and the bob it swings (``stage``, called with each target's path
    parameter ``s``)."""

    arm: Arm
    targets: list[np.ndarray]
    follow: tuple[Job, tuple, tuple] | None = None
    stage: Callable[[float], None] | None = None
    s: list[float] = field(default_factory=list)
    done: int = 0

    @property
    def remaining(self) -> int:
        return len(self.targets) - self.done


def _rod(cid: int, length: float) -> int:
    """A pendulum's rod as a body of its own, posed from the bob each sample: it is measured and planned
    around, and takes part in no contact (the scene's pendulum has a massless rod)."""
    shape = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=ROD_RADIUS, height=length, physicsClientId=cid)
    body = pb.createMultiBody(0, shape, basePosition=PARK, physicsClientId=cid)
    pb.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=cid)
    return body


def _pose_rod(cid: int, rod: int, pivot: tuple[float, ...], bob: tuple[float, ...]) -> None:
    """Put the capsule ``rod`` (its axis its local z) between ``pivot`` and ``bob``: the rotation taking z to
    the unit axis (x, y, z) is the quaternion (-y, x, 0, 1 + z), normalised."""
    ax, ay, az = (p - b for p, b in zip(pivot, bob, strict=True))
    length = math.sqrt(ax * ax + ay * ay + az * az) or 1.0
    x, y, z = ax / length, ay / length, az / length
    norm = math.sqrt(x * x + y * y + (1.0 + z) ** 2)
    orn = (-y / norm, x / norm, 0.0, (1.0 + z) / norm) if norm > 1e-9 else (1.0, 0.0, 0.0, 0.0)
    centre = [(p + b) / 2 for p, b in zip(pivot, bob, strict=True)]
    pb.resetBasePositionAndOrientation(rod, centre, orn, physicsClientId=cid)


class Executor:
    """The world of one task's arms and scene, built once and branched per trial."""

    def __init__(self, task: Task):
        spec = task.spec
        self.task = task
        if not spec.robots:
            raise TaskFileError(
                task.source, [("robots", "the task lists no robots; robot execution needs at least one arm")]
            )
        self.jobs = self._jobs(task)
        self._flying = False
        self._carried: dict[str, tuple[Arm, tuple, tuple]] = {}  # kinematic tools: arm, offset (pos, orn)
        self._driving: list[tuple[Arm, list[np.ndarray], list[float]]] = []  # arms moving in the background
        self._ahead: dict[str, Ahead] = {}  # the motion each arm is carrying out, by arm
        # the fine simulator's engine, each with a client of its own: the physics world and the planning copy
        self.world, self.planner = Engine(), Engine()
        self.cid, self.plan_cid = self.world.cid, self.planner.cid
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        for attr in ("world", "planner"):
            if hasattr(self, attr):
                getattr(self, attr).close()
        self.cid = self.plan_cid = -1

    # -- what must be done --------------------------------------------------------------------------
    @staticmethod
    def _jobs(task: Task) -> list[Job]:
        spec = task.spec
        jobs: dict[str, Job] = {}
        for i, (param, act) in enumerate(zip(task.action_space.params, spec.actions, strict=True)):
            obj = spec.object(param.object)
            held = handling(obj)
            if held.grip is None or held.grasp is None:
                holdable = sorted(t for t, cls in OBJECT_SPECS.items() if cls.grip_width is not ObjectBase.grip_width)
                raise TaskFileError(
                    task.source,
                    [
                        (
                            f"actions[{i}].object",
                            f"the arms cannot hold {param.object!r} (a {obj.type}); robot execution moves a "
                            f"{', '.join(holdable)}",
                        )
                    ],
                )
            kind: Kind = "pendulum" if held.swings else ("tool" if obj.fixed else "free")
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
            pivot = (float(act.pivot[0]), float(act.pivot[1])) if act.pivot is not None else None
            jobs.setdefault(param.object, Job(param.object, kind, obj, [])).params.append((i, param, pivot))
        # tools are set first, then the objects that are released, all at once
        return sorted(jobs.values(), key=lambda j: j.releases)

    # -- building -----------------------------------------------------------------------------------
    def _build(self) -> None:
        """Both clients: the scene as the task file places it, the turntable twins, the rods and the arms."""
        task, spec = self.task, self.task.spec
        self.task_step = spec.physics.timestep
        self.arm_step = max(self.task_step, ARM_STEP)
        self.dt = self.task_step
        self.placed0 = place(task, self._dummy_context(), None, need_latents=False)
        self.bodies: dict[str, int | None] = {}
        plan: dict[str, int | None] = {}
        for engine, out in ((self.world, self.bodies), (self.planner, plan)):
            out.update(engine.build_scene(task, self._dummy_context(), None, self.placed0)[1])
        self._plan_bodies = plan
        self._plan_goal = plan[spec.goal]
        obstacles: dict[str, list[int]] = {n: [b] for n, b in self.bodies.items() if b is not None}
        plan_obstacles: dict[str, list[int]] = {n: [b] for n, b in plan.items() if b is not None}
        for job in self.jobs:
            job.body, job.plan_body = self.bodies[job.name], plan[job.name]  # type: ignore[assignment]
            if job.kind == "pendulum":  # the scene's pendulum waits out of the world until the release
                pb.resetBasePositionAndOrientation(job.body, PARK, (0, 0, 0, 1), physicsClientId=self.cid)
                pb.resetBasePositionAndOrientation(plan[job.name], PARK, (0, 0, 0, 1), physicsClientId=self.plan_cid)
                job.body = self._mounted_pendulum(job, self.cid)
                job.plan_body = self._mounted_pendulum(job, self.plan_cid)
                job.rod = (_rod(self.cid, job.spec.length), _rod(self.plan_cid, job.spec.length))
                obstacles[job.name] += [job.body, job.rod[0]]
                plan_obstacles[job.name] = [job.plan_body, job.rod[1]]
            else:
                job.grasp_offset = np.array(handling(job.spec).grasp)
        self.arms = [Arm(r, self.cid, self.plan_cid) for r in spec.robots]
        check_bases(task, self.arms)
        self.clearance = Clearance(self.cid, {a.name: a.body for a in self.arms}, obstacles)
        # what a contact in the flight could set moving or push: the bodies that move (the piece, the scene's
        # pendulums, free bodies) and the arms
        self._movable = {b: repr(n) for n, b in self.bodies.items() if b is not None and self.placed0[n].spec.moves}
        self._movable |= {a.body: f"robot {a.name!r}" for a in self.arms}
        self.plan_clearance = Clearance(self.plan_cid, {a.name: a.twin for a in self.arms}, plan_obstacles)
        self.plan_clearance.held_slack = MARGIN + PENETRATION_TOLERANCE
        for job in self.jobs:
            if job.kind == "tool":
                job.supports = frozenset(
                    name
                    for name, bodies in plan_obstacles.items()
                    if name != job.name
                    and any(pb.getClosestPoints(job.plan_body, b, 0.002, physicsClientId=self.plan_cid) for b in bodies)
                )
                # what it rests on where the task file puts it (the goal moves with the context: not that)
                job.rests_on = self._support_gaps(job, job.supports - {spec.goal})
        self._delegate()
        self.homes = {arm.name: np.array(TUCK) for arm in self.arms}
        for job in self.jobs:
            if job.kind == "free":  # it starts in its arm's hand
                pos, yaw = self._hand_target(job, np.zeros(3), 0.0, job.spec.yaw, start=True)
                q, _ = job.arm.reach(pos, yaw)  # type: ignore[union-attr]
                self.homes[job.arm.name] = q  # type: ignore[union-attr]
        for arm in self.arms:
            arm.reset(self.homes[arm.name])
        self._choose_grasps()
        self.starts = self._ready()
        for arm in self.arms:  # the world is saved as a trial begins
            arm.reset(self.starts[arm.name])
        for arm, job in itertools.product(self.arms, self.jobs):  # every grasp's pairs, explicitly on (see _take)
            for link in range(-1, pb.getNumJoints(job.body, physicsClientId=self.cid)):
                for hand in HAND_LINKS:
                    pb.setCollisionFilterPair(arm.body, job.body, hand, link, 1, physicsClientId=self.cid)
        self.state = pb.saveState(physicsClientId=self.cid)

    def _choose_grasps(self) -> None:
        """Where each pendulum is held: the lowest point of its rod (from the bob's centre up, in steps of half
        the bob) and the way round at which its arm reaches the approach at rest and the grasp wherever the
        actions swing it (their extremes and middles), keeping ``GRASP_MARGIN`` from everything."""
        self._sync_plan()
        for job in (j for j in self.jobs if j.kind == "pendulum"):
            worst = Nearest(-math.inf)
            for along, flip in itertools.product(np.arange(0.0, job.spec.length / 2, job.spec.bob_size / 2), (1, -1)):
                job.rod_grasp, job.flip = float(along), flip
                near = self._grasp_clearance(job)
                if near.distance >= GRASP_MARGIN:  # the samples span the actions; a path goes between them
                    job.grasp_flip = flip
                    break
                worst = worst if worst.distance > near.distance else near
            else:
                assert job.arm is not None
                raise self._blocked("taking hold of it", job.arm, job, worst, "grasp")
        self._sync_plan()

    def _ready(self) -> dict[str, np.ndarray]:
        """Where each arm is when a trial begins: where it waits folded (``homes``), but the arm of each job that is
        its first one ready over its object, where its first motion would take it whatever the action: above a
        tool's grasp with the hand at the middle of its turns, or at a pendulum's approach (the way round chosen
        when the world was built), if it keeps ``MARGIN`` from everything there (the arms readied before it too),
        as that motion's end would. An arm whose job comes later so waits ready while the jobs before it go on."""
        starts = dict(self.homes)
        self._approaches: dict[tuple[str, int], tuple[np.ndarray, float]] = {}
        for job, flip in itertools.product([j for j in self.jobs if j.kind == "pendulum"], (1, -1)):
            self._approached(job, flip)
        seen: set[str] = set()
        for job in self.jobs:
            arm = job.arm
            if arm is None or arm.name in seen:
                continue
            seen.add(arm.name)
            if job.kind == "free":
                continue
            if job.kind == "tool":  # as it would reach there from where it waits, its joints on the same branch
                grasp, yaw = self._hand_target(job, np.zeros(3), 0.0, job.spec.yaw, start=True)
                q, residual = self._chain(arm, starts[arm.name], grasp + UP * CLEARANCE, yaw)
            else:
                q, residual = self._approached(job, job.grasp_flip)
            for other in self.arms:
                other.pose_twin(starts[other.name], other.fingers)
            if residual <= REACH_TOLERANCE and self._check(arm, q).distance >= MARGIN:
                starts[arm.name] = q
        self._sync_plan()
        return starts

    def _chain(self, arm: Arm, q: np.ndarray, pos: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        """The joint angles at the end of a straight hand path from ``q`` to ``pos`` at ``yaw``, each waypoint solved
        from the one before (as a free motion is), and the end's residual."""
        p0, y0 = arm.forward(q)
        y0 = _wrap_near(y0, yaw)
        duration = max(MIN_MOVE, float(np.linalg.norm(pos - p0)) / SPEED, abs(yaw - y0) / TURN)
        n_way = max(2, math.ceil(duration * WAYPOINT_RATE))
        for k in range(1, n_way):
            s = _min_jerk(k / n_way)
            q, _ = arm.solve(p0 + s * (pos - p0), y0 + s * (yaw - y0), q, tolerance=INNER_TOLERANCE)
        return arm.solve(pos, yaw, q)

    def _approached(self, job: Job, flip: int) -> tuple[np.ndarray, float]:
        """The arm's joint angles where its hand approaches a pendulum at rest (``CLEARANCE`` behind the bob, the way
        round ``flip``) and the residual: the same in every trial, so solved (from cold) once."""
        key = (job.name, flip)
        if key not in self._approaches:
            job.flip = flip
            side = self._side(job, 0.0, 0.0)
            back = -np.array(pb.getMatrixFromQuaternion(side)).reshape(3, 3)[:, 2]
            assert job.arm is not None
            self._approaches[key] = job.arm.reach(self._bob(job, 0.0, 0.0) + back * CLEARANCE, side)
        job.flip = flip
        q, residual = self._approaches[key]
        return q.copy(), residual

    def _grasp_clearance(self, job: Job) -> Nearest:
        arm = job.arm
        assert arm is not None
        back = -np.array(pb.getMatrixFromQuaternion(self._side(job, 0.0, 0.0))).reshape(3, 3)[:, 2]
        poses: list[tuple[float, float, Any, bool]] = [(0.0, 0.0, back * CLEARANCE, False)]  # turn, angle, offset
        for action in self._samples(job):
            turn, angle = self._pendulum_command(job, action)
            poses += [(0.0, 0.0, 0.0, True), (0.0, angle, 0.0, True), (turn, angle, 0.0, True)]
        near = FAR
        for turn, angle, offset, held in poses:
            q, residual = arm.reach(self._bob(job, turn, angle) + offset, self._side(job, turn, angle))
            if residual > REACH_TOLERANCE:
                return Nearest(-math.inf, arm.name, GRASP_LINK, f"its grasp (missed by {residual * 1000:.1f} mm)")
            for j, v in enumerate((turn, angle)):
                pb.resetJointState(job.plan_body, j, v, 0.0, physicsClientId=self.plan_cid)
            if held:
                self.plan_clearance.holding[arm.name] = frozenset((job.plan_body, job.rod[1]))
            near = near.closer(self._check(arm, q, stage=lambda: None, moving=job))
            self.plan_clearance.holding.pop(arm.name, None)
        return near

    def _mounted_pendulum(self, job: Job, cid: int) -> int:
        """The pendulum on a turntable: a vertical revolute joint through the yaw parameter's pivot carries the
        swing joint at the pendulum's pivot, so turning the bob's plane moves the pivot as the action says."""
        obj = job.spec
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
        set_dynamics(cid, body, 1, obj)
        scene = self.bodies if cid == self.cid else None
        for other, b in (scene or {}).items():
            # what the task file sets touching the hanging bob (the piece it strikes) does not collide with it
            # until the release: a resting contact at zero distance kicks a light piece at the first tremor
            # of the hand; the scene's own pendulum, which takes over at the release, has every contact
            if b is not None and other != job.name and pb.getClosestPoints(body, b, 1e-3, 1, physicsClientId=cid):
                for link in range(-1, pb.getNumJoints(b, physicsClientId=cid)):
                    pb.setCollisionFilterPair(body, b, 1, link, 0, physicsClientId=cid)
        for one, two in self.task.spec.ignore_collisions:  # the twin skips what the scene's pendulum skips
            partner = two if one == job.name else one if two == job.name else None
            if partner is None or scene is None or scene.get(partner) is None:
                continue
            for link in range(-1, pb.getNumJoints(scene[partner], physicsClientId=cid)):
                for own in (-1, 0, 1):
                    pb.setCollisionFilterPair(body, scene[partner], own, link, 0, physicsClientId=cid)
        return body

    @staticmethod
    def _pendulum_axis(job: Job) -> np.ndarray:
        pivots = [pivot for _, p, pivot in job.params if p.mode == "yaw"]
        return np.array(pivots[0] if pivots and pivots[0] is not None else job.spec.pivot[:2], dtype=np.float64)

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
            pos = np.append(centre + _rot(s * turn, p0[:2] - centre), p0[2]) + s * shift
            return pos, y0 + s * turn

        return at

    def _hand_target(self, job: Job, pos: np.ndarray, turn: float, yaw: float, start: bool) -> tuple[np.ndarray, float]:
        """The hand pose that holds a tool or free body at ``pos`` (``start``: its resting pose) with ``yaw``."""
        obj = job.spec
        if start:
            pos = np.array(obj.position, dtype=np.float64)
        point = pos + np.append(_rot(yaw, job.grasp_offset[:2]), job.grasp_offset[2])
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

    def _bob(self, job: Job, turn: float, angle: float, along: float | None = None) -> np.ndarray:
        """Where the hand holds the pendulum (``along`` m up the rod from the bob's centre; by default where the
        job's grasp is) with its plane turned by ``turn`` on the mount and swung out to ``angle``."""
        obj = job.spec
        r = obj.length - (job.rod_grasp if along is None else along)
        axis = self._pendulum_axis(job)
        arm_xy = np.array(obj.pivot[:2]) - axis + _rot(obj.yaw, np.array([r * math.sin(angle), 0.0]))
        xy = axis + _rot(turn, arm_xy)
        return np.append(xy, obj.pivot[2] - r * math.cos(angle))

    @staticmethod
    def _side(job: Job, turn: float, angle: float) -> tuple[float, ...]:
        """The hand's orientation on the pendulum: pointing along the bob's swing toward the bottom of its arc,
        fingers closing across its plane, so the rod leaves between the fingers and the palm is behind the bob's
        way (from the side when it hangs, from above when it is raised level with the pivot)."""
        yaw = job.spec.yaw + turn
        c, s = math.cos(yaw), math.sin(yaw)
        ax, ay, az = -math.cos(angle) * c, -math.cos(angle) * s, -math.sin(angle)  # the approach
        bx, by, bz = job.flip * -s, job.flip * c, job.flip * 0.0  # across
        normal = (by * az - bz * ay, bz * ax - bx * az, bx * ay - by * ax)  # across x approach (plain floats)
        return _quaternion(np.array([[normal[0], bx, ax], [normal[1], by, ay], [normal[2], bz, az]]))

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
            ends = ((0.0, 0.0), (turn, angle))
            return [(self._bob(job, t, a), self._side(job, t, a)) for t, a in ends]  # type: ignore[misc]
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
                _, residual = arm.reach(pos, yaw)
                if residual > REACH_TOLERANCE:
                    return (
                        f"robot {arm.name!r} at {tuple(round(v, 3) for v in arm.base_position)} misses the grasp "
                        f"point {tuple(round(float(v), 3) for v in pos)} by {residual * 1000:.1f} mm"
                    )
        return None

    # -- running one trial --------------------------------------------------------------------------
    def execute(self, context: Context, action: np.ndarray) -> Execution:
        """Carry out ``action`` with the arms in ``context`` and run the scene to the landing: what the arms did."""
        execution = self.trial(context, action).execution
        assert isinstance(execution, Execution)  # a trial of the arms always carries their execution
        return execution

    def trial(self, context: Context, action: np.ndarray) -> Outcome:
        """Restore the world, carry out ``action`` with the arms, release, and step the scene with the arms in it
        until the piece lands. The outcome's times start at the release; it carries the realised action and the
        :class:`Execution`.

        The arms of different jobs work at the same time, each motion planned against where the others' motions
        will have taken them. Where that finds no path (a bob raised early in the way of a tool still to be carried,
        say), the trial is carried out again from the start with one job after another, as the jobs are listed.

        The release waits for the releasing hands alone: an arm still folding away goes on through the flight.
        Where such an arm touches anything that moves (the piece, a pendulum, a free body, another arm) before the
        landing, or a releasing hand finds no way back past it, the trial is carried out again with the release
        waiting until every arm has stopped."""
        arms = {j.arm.name for j in self.jobs if j.arm is not None}
        failure, waited = "", ""
        for together in (True, False) if len(arms) > 1 else (False,):
            for wait in (False, True):
                commanded = self._begin(context, action)
                if failure:
                    self._replanned.append(f"one job after another (together: {failure.split(': ', 1)[-1]})")
                if wait:
                    self._replanned.append(f"the release waited for every arm ({waited})")
                try:
                    return self._carry_out(action, commanded, together, wait)
                except _Disturbed as exc:
                    waited = str(exc)
                except NoPathError as exc:  # one failed trial: the run goes on
                    if self._released and not wait:  # a hand's way back, blocked by an arm still moving
                        waited = str(exc).split(": ", 1)[-1]
                        continue
                    failure = str(exc)
                    break
        return self._failed(context, action, failure)

    def _begin(self, context: Context, action: np.ndarray) -> dict[str, Placed]:
        """The world restored for a trial of ``action`` in ``context``, with nothing recorded yet; the placement
        the action commands."""
        cid, task = self.cid, self.task
        for i in reversed(range(pb.getNumConstraints(physicsClientId=cid))):  # a trial that raised left its grasps
            pb.removeConstraint(pb.getConstraintUniqueId(i, physicsClientId=cid), physicsClientId=cid)
        self._restore()
        self._set_step(self.arm_step)
        commanded = place(task, context, action)
        self._set_context(commanded)
        self._t, self._k = 0.0, 0
        self._carried = {}
        self._times: list[float] = []
        self._arm_samples: dict[str, list[np.ndarray]] = {a.name: [] for a in self.arms}
        self._obj_samples: dict[str, list[np.ndarray]] = {j.name: [] for j in self.jobs}
        self._recording_objects = True
        self._residuals: dict[str, float] = {}
        self._deepest, self._nearest = FAR, FAR
        self._series: list[float] = []
        self._replanned: list[str] = []
        self._driving, self._ahead = [], {}
        self._order: list[str] = []  # the arms in the order of their jobs, when they work together
        self._working: set[str] = set()  # the arms whose jobs are not done
        self._flying = False  # from the release on, the scene's own pendulums swing in place of the twins
        self._released = False
        self._moving: list[Arm] = []  # the arms still moving at the release (see trial)
        self._rng = np.random.default_rng(zlib.crc32(np.asarray(action, dtype=np.float64).tobytes()))
        for arm in self.arms:
            arm.reset(self.starts[arm.name])
            arm.sleep()  # until its first motion
            self.clearance.holding.pop(arm.name, None)
            self.plan_clearance.holding.pop(arm.name, None)
        for job in self.jobs:  # a pendulum's twin hangs at rest, asleep, until its arm takes hold of it
            if job.kind == "pendulum":
                sleep_body(cid, job.body)
        for pair in getattr(self, "_unfiltered", []):  # the previous trial's grasps
            pb.setCollisionFilterPair(*pair, 1, physicsClientId=cid)
        self._unfiltered: list[tuple[int, int, int, int]] = []
        return commanded

    def _carry_out(
        self, action: np.ndarray, commanded: dict[str, Placed], together: bool, wait: bool = False
    ) -> Outcome:
        """The arms' part of :meth:`trial` and the flight, in the restored world: each arm's jobs in turn, the arms
        at the same time (``together``) or one job after another, the release waiting for every arm to stop
        (``wait``) or for the releasing hands alone; NoPathError where a motion has no collision-free path."""
        cid = self.cid
        constraints: dict[str, int] = {}
        for job in self.jobs:
            if job.kind == "free":
                holder = job.arm
                assert holder is not None
                holder.reset(holder.q, self._finger_width(job))  # its fingers closed on it
                self._take(holder, job)
                constraints[job.name] = holder.grasp(job.body, -1, point=False)
                holder.sleep()  # holding it still until its carry
        self._record()

        run: dict[Kind, Callable[[Job, np.ndarray], Steps[int | None]]] = {
            "tool": self._place_tool,
            "pendulum": self._raise_bob,
            "free": self._carry_free,
        }

        def work(jobs: list[Job]) -> Steps[None]:
            for job in jobs:
                yield from self._wait(job.arm)
                held = yield from run[job.kind](job, action)  # a pendulum's grasp constraint
                if held is not None:
                    constraints[job.name] = held

        def arm_work(arm: Arm, jobs: list[Job]) -> Steps[None]:
            """One arm's jobs, while the other arms work on theirs."""
            self._working.add(arm.name)
            yield from work(jobs)
            self._working.discard(arm.name)
            if jobs[-1].releases and self._working:  # it holds still until the others are done: once it has
                yield from self._hold(SETTLE)  # settled, asleep with what it holds (the release wakes both)
                arm.sleep()
                sleep_body(self.cid, jobs[-1].body)

        if together:  # one chain of jobs per arm, in the order of the jobs (the first plans first at each step)
            chains: dict[str, tuple[Arm, list[Job]]] = {}
            for job in self.jobs:
                assert job.arm is not None
                chains.setdefault(job.arm.name, (job.arm, []))[1].append(job)
            self._order = list(chains)
            self._run(*(arm_work(arm, jobs) for arm, jobs in chains.values()))
        else:
            self._run(work(self.jobs))

        def let_go() -> Steps[None]:
            """The releasing hands hold still, then open (the grasp constraints hold the ball and the bobs). A hand
            asleep has held still that long already (see arm_work), unless the release waits for every arm."""
            hands = [j.arm for j in self.jobs if j.releases and j.arm is not None]
            if wait or not all(a.asleep for a in hands):
                yield from self._hold(SETTLE)
            for job in self.jobs:
                if job.releases and job.arm is not None:
                    job.arm.command(job.arm.q, FINGER_OPEN)
                    wake_body(self.cid, job.body)
            yield from self._hold(GRIP_TIME)

        if wait:  # meanwhile every arm gets where it waits before the release
            self._run(let_go(), self._wait())
        else:  # the others fold on through the flight
            self._run(let_go())
        self._released = True
        self._moving = [arm for arm, targets, _ in self._driving if targets]
        self._set_step(self.task_step)  # the release: from here on the scene's own step
        self._retime(self.arm_step / self.task_step)

        placed = dict(commanded)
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
        releasing = [j for j in self.jobs if j.releases]
        self._disturbed(placed)
        for job in releasing:  # no step passes from here to the rollout: the order is for the planning only
            self._let_go(job.arm, job)  # type: ignore[arg-type]
        self._retreat([j.arm for j in releasing if j.arm is not None])  # planned with the objects as released
        for job in releasing:
            pb.removeConstraint(constraints[job.name], physicsClientId=cid)
        outcome = self._fly(placed)
        self._record(force=True)
        execution = self._execution(realised, placed, release_time, objects, object_times)
        return replace(outcome, realised=realised, execution=execution)

    def _failed(self, context: Context, action: np.ndarray, why: str) -> Outcome:
        """The outcome of a trial whose arms found no path: they stop before that motion, nothing is released, and
        the piece stays where it started (the reward of not moving it, 0). It realises no action (``realised`` is
        None); the record says what the arms did up to there and why they stopped."""
        self._record(force=True)
        placed = place(self.task, context, None, need_latents=False)
        objects = {name: np.array(s) for name, s in self._obj_samples.items()}  # recorded with the arms until here
        execution = self._execution(np.array(action, dtype=np.float64), placed, self._t, objects, np.array(self._times))
        piece = Track(np.zeros(1), np.array([context.piece_start]), np.zeros((1, 3)))
        return Outcome(piece, context.piece_start, LandingEvent.TIMEOUT, 0.0, execution=replace(execution, failure=why))

    def _execution(
        self,
        realised: np.ndarray,
        placed: dict[str, Placed],
        release_time: float,
        objects: dict[str, np.ndarray],
        object_times: np.ndarray,
    ) -> Execution:
        """The trial's record from what was recorded and measured so far."""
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
            max_penetration_m=max(0.0, -self._deepest.distance),
            min_clearance_m=max(0.0, self._nearest.distance),
            nearest=self._describe(self._nearest),
            deepest=self._describe(self._deepest) if self._deepest.distance < 0 else "",
            clearance=np.array(self._series),
            replanned=tuple(self._replanned),
        )

    def _restore(self) -> None:
        """The world as built, with no contact left from the trial before: ``restoreState`` keeps the contact
        manifolds (and their warm-started impulses) that the last trial ended with, which would make a trial
        depend on the one before. So every body is first moved apart, far away, and the world is stepped once
        (the contacts all break), before the state is restored."""
        cid = self.cid
        pb.restoreState(self.state, physicsClientId=cid)
        self._scatter(keep=())
        # one step apart, every arm awake and kept awake: besides the contacts, that zeroes each arm's sleep timer,
        # which restoreState does not restore (a stale timer put an arm woken through its island to sleep at once
        # after some trials and 2 s later after others); restored after
        for arm in self.arms:
            arm.wake()
        pb.stepSimulation(physicsClientId=cid)
        pb.restoreState(self.state, physicsClientId=cid)

    def _scatter(self, keep: tuple[int, ...]) -> None:
        """Move every body of the arms' world but ``keep`` far away and apart (a plane far below them all)."""
        cid = self.cid
        planes = {b for n, b in self.bodies.items() if b is not None and handling(self.placed0[n].spec).unbounded}
        for i in range(pb.getNumBodies(physicsClientId=cid)):
            body = pb.getBodyUniqueId(i, physicsClientId=cid)
            if body not in keep:
                far = (0.0, 0.0, -1e4) if body in planes else (PARK[0] + 10.0 * i, 0.0, 1e3)
                pb.resetBasePositionAndOrientation(body, far, (0, 0, 0, 1), physicsClientId=cid)

    def _disturbed(self, placed: dict[str, Placed]) -> None:
        """Every free body the arms did not move is where the task file puts it (as ``placed`` has it) unless
        they disturbed it: moved it by more than ``RESTING`` or set it moving. Then its state is measured."""
        moved = {j.name for j in self.jobs}
        for name, p in list(placed.items()):
            body = self.bodies[name]
            if body is None or name in moved or getattr(p.spec, "fixed", True) or handling(p.spec).swings:
                continue
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=self.cid)
            vel = pb.getBaseVelocity(body, physicsClientId=self.cid)[0]
            if np.linalg.norm(np.subtract(pos, p.position)) > RESTING or np.linalg.norm(vel) > REST_SPEED:
                placed[name] = replace(p, position=tuple(pos), yaw=_yaw_of(orn), velocity=tuple(vel))

    def _fly(self, placed: dict[str, Placed]) -> Outcome:
        """Run the scene from the release to the landing in the same world, with the arms in it: each pendulum's
        turntable twin gives way to the scene's own pendulum, set to the state the arms released it in (the
        pendulum as the ``pybullet`` simulator builds it), and the arms go on moving (backing away) or standing."""
        cid = self.cid
        for job in self.jobs:
            if job.kind != "pendulum":
                continue
            p, scene = placed[job.name], self.bodies[job.name]
            assert scene is not None
            pb.resetBasePositionAndOrientation(job.body, PARK, (0, 0, 0, 1), physicsClientId=cid)
            for j in (0, 1):
                pb.resetJointState(job.body, j, 0.0, 0.0, physicsClientId=cid)
            pb.resetBasePositionAndOrientation(scene, p.position, yaw_quaternion(p.yaw), physicsClientId=cid)
            pb.resetJointState(scene, 0, p.angle, p.spin, physicsClientId=cid)
        for a, b in self.task.spec.ignore_collisions:
            # set again as the scene was built with them: setting a pair's filter also drops what pybullet cached
            # for the pair, which the pendulum brought back from where it waited (found by bisection: without
            # this the puck took the bob's blow differently, and slide's landing moved 3.6 cm)
            body_a, body_b = self.bodies[a], self.bodies[b]
            if body_a is None or body_b is None:
                continue
            for link_a in range(-1, pb.getNumJoints(body_a, physicsClientId=cid)):
                for link_b in range(-1, pb.getNumJoints(body_b, physicsClientId=cid)):
                    pb.setCollisionFilterPair(body_a, body_b, link_a, link_b, 0, physicsClientId=cid)
        self._flying = True
        return self.world.simulate(self.task, placed, self.bodies, on_step=self._after_step)

    def _set_context(self, placed: dict[str, Placed]) -> None:
        """The context's goal where it was drawn and its hidden parameters on their objects, in both clients."""
        spec = self.task.spec
        goal = placed[spec.goal]
        for cid, bodies in ((self.cid, self.bodies), (self.plan_cid, None)):
            body = self.bodies[spec.goal] if bodies is not None else self._plan_goal
            if body is not None:
                pb.resetBasePositionAndOrientation(body, goal.position, yaw_quaternion(goal.yaw), physicsClientId=cid)
        for name in {lat.object for lat in spec.latents}:
            body, obj = self.bodies[name], placed[name].spec
            if body is None:
                continue
            for link in range(-1, pb.getNumJoints(body, physicsClientId=self.cid)):
                set_dynamics(self.cid, body, link, obj)
            job = next((j for j in self.jobs if j.name == name), None)
            if job is not None and job.kind == "pendulum":
                set_dynamics(self.cid, job.body, 1, obj)
            elif getattr(obj, "mass", None) is not None and not getattr(obj, "fixed", True):
                pb.changeDynamics(body, -1, mass=float(obj.mass), physicsClientId=self.cid)

    def _describe(self, near: Nearest) -> str:
        if not near.arm:
            return ""
        arm = next(a for a in self.arms if a.name == near.arm)
        return f"robot {near.arm!r} {arm.link_name(near.link)} to {near.obstacle} at {near.distance * 1000:.1f} mm"

    # -- holding and letting go ----------------------------------------------------------------------
    def _take(self, arm: Arm, job: Job) -> None:
        """From here on ``arm``'s hand holds ``job``'s object: they do not collide and are not measured. (The
        pairs were set on explicitly when the world was built, so that every trial sees the same filters.)"""
        self.clearance.holding[arm.name] = frozenset((job.body, job.rod[0]))
        self.plan_clearance.holding[arm.name] = frozenset((job.plan_body, job.rod[1]))
        for link in range(-1, pb.getNumJoints(job.body, physicsClientId=self.cid)):
            for hand in HAND_LINKS:
                pair = (arm.body, job.body, hand, link)
                pb.setCollisionFilterPair(*pair, 0, physicsClientId=self.cid)
                self._unfiltered.append(pair)

    def _let_go(self, arm: Arm, job: Job) -> None:
        """The object is free of the hand: it collides with it again and is measured (but a pendulum's rod,
        until the hand is away). The scene's own pendulum, which takes over at the release, always collides."""
        rods = frozenset(b for b in job.rod if b >= 0)
        self.clearance.holding[arm.name] = rods & {job.rod[0]}
        self.plan_clearance.holding[arm.name] = rods & {job.rod[1]}
        for pair in [p for p in self._unfiltered if p[0] == arm.body and p[1] == job.body]:
            pb.setCollisionFilterPair(*pair, 1, physicsClientId=self.cid)
            self._unfiltered.remove(pair)

    # -- stepping, recording, measuring ----------------------------------------------------------------
    def _finger_width(self, job: Job) -> float:
        half = handling(job.spec).grip
        assert half is not None  # every job's object declares a grip (checked in _jobs)
        return min(FINGER_OPEN, half + (GRIP_GAP if job.releases else 0.0))

    def _set_step(self, dt: float) -> None:
        self.dt = dt
        pb.setTimeStep(dt, physicsClientId=self.cid)

    def _step(self) -> None:
        pb.stepSimulation(physicsClientId=self.cid)
        self._after_step()

    def _run(self, *chains: Steps[Any]) -> None:
        """Carry out ``chains`` of work side by side: at every physics step each runs on until it yields (it has
        commanded its arm for this step, or waits) or ends, in the order given, and the world steps while any goes
        on."""
        active = list(chains)
        try:
            while active:
                active = [c for c in active if next(c, _ENDED) is not _ENDED]
                if active:
                    self._step()
        finally:  # one raised (no path): the others stop here, their motions withdrawn, not when collected
            for chain in active:
                chain.close()

    def _after_step(self) -> None:
        """After each physics step: carried tools follow their hands, arms on their way get their next targets,
        and every ``RECORD_EVERY`` steps the arms are recorded and measured."""
        self._t += self.dt
        self._k += 1
        for name, (arm, rel_pos, rel_orn) in self._carried.items():
            hand_pos, hand_orn = arm.hand()
            pos, orn = pb.multiplyTransforms(hand_pos.tolist(), hand_orn, rel_pos, rel_orn)
            pb.resetBasePositionAndOrientation(self._job(name).body, pos, orn, physicsClientId=self.cid)
        for arm, targets, fingers in self._driving:
            if targets:
                arm.command(targets.pop(0), fingers.pop(0))
                if not targets:  # it has backed away: the rod of what it held is measured again
                    self.clearance.holding.pop(arm.name, None)
                    self.plan_clearance.holding.pop(arm.name, None)
                    arm.parked = True  # it has nothing left to do (folded away, or backed away)
        if self._flying and self._moving:
            self._touches()
        if self._k % RECORD_EVERY == 0:
            self._park()
            self._record()

    def _touches(self) -> None:
        """Raise :class:`_Disturbed` if an arm that was still moving at the release touches anything that moves."""
        for arm in self._moving:
            for contact in pb.getContactPoints(bodyA=arm.body, physicsClientId=self.cid):
                if contact[8] < 0 and contact[2] in self._movable:
                    raise _Disturbed(f"{arm.name!r} touched {self._movable[contact[2]]} in the flight")

    def _retime(self, ratio: float) -> None:
        """Stretch the background motions left at the release onto the flight's finer step (``ratio`` steps of it
        to one of the arms' step), so that they keep their speed."""
        if ratio == 1.0:
            return
        for i, (arm, targets, fingers) in enumerate(self._driving):
            n = round(len(targets) * ratio)
            spread = [fingers[min(k * len(fingers) // n, len(fingers) - 1)] for k in range(n)]
            self._driving[i] = (arm, _along([arm.q, *targets], n), spread)

    def _park(self) -> None:
        """Put each arm that has finished its last motion to sleep once it has come to rest (pybullet wakes a sleeping
        body that still moves, and keeps a still one awake for 2 s): a parked Panda costs most of a physics step
        awake and almost nothing asleep. Nothing but its own stillness decides when, so a trial stays the same
        after any other; a contact (the piece striking it) wakes it."""
        for arm in self.arms:
            if arm.parked and arm.motion() < STILL:
                arm.sleep()

    def _job(self, name: str) -> Job:
        return next(j for j in self.jobs if j.name == name)

    def _pose_rods(self, cid: int) -> None:
        """Each rod between its pendulum's pivot and bob: the turntable twins' (in the arms' or the planning
        client) or, after the release, the scene's pendulums'."""
        if cid == self.cid and self._flying:
            rods = [(j.rod[0], self.bodies[j.name], 0) for j in self.jobs if j.kind == "pendulum"]
        else:
            twins = [(j, j.body if cid == self.cid else j.plan_body) for j in self.jobs if j.kind == "pendulum"]
            rods = [(j.rod[0] if cid == self.cid else j.rod[1], twin, 1) for j, twin in twins]
        for rod, body, link in rods:
            # in a stepped world, the link states as the last step left them: recomputing the kinematics of a
            # scene body moves its collision shapes ahead of the step and changes the contacts that follow
            state = pb.getLinkState(body, link, computeForwardKinematics=int(cid == self.plan_cid), physicsClientId=cid)
            _pose_rod(cid, rod, state[4], state[0])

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
                    # pivot, bob (as 7 values)
                    self._obj_samples[job.name].append(np.array([*pivot[4], *pivot[0], 0.0]))
                else:
                    pos, orn = pb.getBasePositionAndOrientation(job.body, physicsClientId=self.cid)
                    self._obj_samples[job.name].append(np.array([*pos, *orn]))
        self._pose_rods(self.cid)
        near = FAR
        for arm in self.arms:
            near = near.closer(self.clearance.arm(arm.name))
        for name, (arm, _, _) in self._carried.items():
            job = self._job(name)
            scene, support = self.clearance.tool(name, job.body, arm.name, job.supports)
            near = near.closer(scene)
            self._deepest = self._deepest.closer(support)  # resting on its support is no clearance lost
        self._deepest = self._deepest.closer(near)
        self._nearest = self._nearest.closer(near)
        self._series.append(near.distance)

    def _hold(self, seconds: float) -> Steps[None]:
        for _ in range(round(seconds / self.dt)):
            yield

    def _grip(self, arm: Arm, width: float) -> Steps[None]:
        arm.command(arm.q, width)
        yield from self._hold(GRIP_TIME)

    def _drive(
        self,
        arm: Arm,
        targets: list[np.ndarray],
        follow: tuple[Job, tuple, tuple] | None = None,
        stage: Callable[[float], None] | None = None,
        s: list[float] | None = None,
    ) -> Steps[None]:
        """Command ``arm``'s joint ``targets``, one per physics step, with the motion in :attr:`_ahead` while it
        lasts, for the other arms' planning (see :meth:`_schedule`)."""
        ahead = Ahead(arm, targets, follow, stage, s or [])
        self._ahead[arm.name] = ahead
        try:
            for q in targets:
                arm.command(q)
                ahead.done += 1
                yield
        finally:
            del self._ahead[arm.name]

    # -- planning ---------------------------------------------------------------------------------------
    def _sync_plan(self) -> None:
        """The planning client's scene as the physics client has it now: moved objects, the bobs, the arms."""
        for name, body in self.bodies.items():
            job = next((j for j in self.jobs if j.name == name), None)
            if body is None or (job is not None and job.kind == "pendulum"):
                continue
            pos, orn = pb.getBasePositionAndOrientation(job.body if job else body, physicsClientId=self.cid)
            plan = job.plan_body if job else self._plan_bodies[name]
            pb.resetBasePositionAndOrientation(plan, pos, orn, physicsClientId=self.plan_cid)
        for job in self.jobs:
            if job.kind == "pendulum":
                for j, state in enumerate(pb.getJointStates(job.body, [0, 1], physicsClientId=self.cid)):
                    pb.resetJointState(job.plan_body, j, state[0], 0.0, physicsClientId=self.plan_cid)
        for arm in self.arms:
            arm.pose_twin(arm.q, arm.fingers)
        self._pose_rods(self.plan_cid)

    def _check(
        self,
        arm: Arm,
        q: np.ndarray,
        follow: tuple[Job, tuple, tuple] | None = None,
        stage: Callable[[], None] | None = None,
        moving: Job | None = None,
    ) -> Nearest:
        """How close the twin of ``arm`` at ``q`` comes to the planning scene (and what it carries, ``follow``:
        an object held rigidly at an offset from the hand; ``stage`` poses a held bob)."""
        arm.pose_twin(q, arm.fingers)
        if stage is not None:
            stage()
            self._pose_rods(self.plan_cid)
        near = self.plan_clearance.arm(arm.name)
        if stage is not None and moving is not None:  # the object it swings must miss the other arms too
            for other in self.arms:
                if other is not arm:
                    near = near.closer(self.plan_clearance.arm(other.name, only=(moving.name,)))
            for name, (carrier, _, _) in self._carried.items():  # and what they carry
                if carrier is not arm:
                    near = near.closer(self._apart(moving, self._job(name), carrier))
        if follow is not None:
            job = self._pose_held(arm, follow)
            scene, support = self.plan_clearance.tool(job.name, job.plan_body, arm.name, job.supports)
            near = near.closer(scene)
            if support.distance < -PENETRATION_TOLERANCE:
                near = near.closer(replace(support, distance=min(support.distance, -MARGIN)))
        return near

    def _pose_held(self, arm: Arm, held: tuple[Job, tuple, tuple]) -> Job:
        """Put the planning body of what ``arm``'s hand holds rigidly (``held``: the job, the offset from the hand)
        where the twin's hand has it now; the job."""
        job, rel_pos, rel_orn = held
        state = pb.getLinkState(arm.twin, GRASP_LINK, computeForwardKinematics=1, physicsClientId=self.plan_cid)
        pos, orn = pb.multiplyTransforms(state[4], state[5], rel_pos, rel_orn)
        pb.resetBasePositionAndOrientation(job.plan_body, pos, orn, physicsClientId=self.plan_cid)
        return job

    def _apart(self, job: Job, other: Job, carrier: Arm) -> Nearest:
        """How close ``job``'s object comes to ``other``'s, which ``carrier`` holds, in the planning scene."""
        best = FAR
        for a, b in itertools.product((job.plan_body, job.rod[1]), (other.plan_body, other.rod[1])):
            if a >= 0 and b >= 0:
                for p in pb.getClosestPoints(a, b, QUERY, physicsClientId=self.plan_cid):
                    found = Nearest(p[8], carrier.name, CARRIED, f"{job.name!r} (by the carried {other.name!r})")
                    best = best.closer(found)
        return best

    def _blocked(self, why: str, arm: Arm, job: Job | None, near: Nearest, reason: str) -> NoPathError:
        """The error for a motion with no collision-free path: ``reason`` is "follow" (it must keep to its path),
        "end" (where it ends is blocked), "search" (RRT-Connect found no way round) or "grasp"."""
        what = f" for {job.name!r}" if job is not None else ""
        tail = {
            "follow": "this motion must follow its path (it moves the object as the action says)",
            "end": "that is where the motion ends, so no detour helps",
            "search": f"RRT-Connect found no way round within its budget ({RRT_BUDGET} extensions)",
            "grasp": "no point of its rod, either way round, is clear for every sampled action",
        }[reason]
        return NoPathError(
            f"{self.task.source}: robot {arm.name!r} finds no collision-free path{what} ({why}): its "
            f"{arm.link_name(near.link)} comes within {near.distance * 1000:.1f} mm of {near.obstacle} (a path keeps "
            f"{MARGIN * 1000:.0f} mm); {tail}. Move the robot (robots[k].position) or the obstacle"
        )

    def _move(
        self,
        arm: Arm,
        path: Callable[[float], tuple[np.ndarray, Any]],  # s -> hand position, yaw (or quaternion)
        job: Job | None = None,
        *,
        why: str,
        free: bool = False,
        follow: tuple[Job, tuple, tuple] | None = None,
        stage: Callable[[float], None] | None = None,
        residual: bool = False,
        warm: bool = True,
    ) -> Steps[None]:
        """Drive the hand along ``path`` (s in [0, 1] -> position, yaw) with a minimum-jerk timing.

        Waypoints are solved by inverse kinematics, each from the one before, and checked against the planning
        scene; joint targets are interpolated between them at every physics step and tracked by position
        control. A ``free`` motion whose path is blocked goes round by RRT-Connect in joint space to the same
        end; any other blocked motion is solved again by pybullet's solver alone (``warm`` False: its joints take
        another way along the hand's path) and where that is blocked too raises :class:`NoPathError`.
        """
        self._sync_plan()
        samples = [path(s) for s in np.linspace(0.0, 1.0, 21)]
        length = sum(float(np.linalg.norm(b[0] - a[0])) for a, b in itertools.pairwise(samples))
        turn = sum(_angle(a[1], b[1]) for a, b in itertools.pairwise(samples))
        speed, shortest = (SPEED, MIN_MOVE) if free else (FOLLOW_SPEED, FOLLOW_MIN_MOVE)
        duration = max(shortest, length / speed, turn / TURN)
        n_way = max(2, math.ceil(duration * (WAYPOINT_RATE if free else FOLLOW_RATE)))
        inner = INNER_TOLERANCE if free else SOLVED
        qs, res, worst_residual, jumped = self._waypoints(arm, path, n_way, inner, free, warm)
        if residual and job is not None:
            self._residuals[job.name] = res
        if not free and (worst_residual > PATH_TOLERANCE or res > PATH_TOLERANCE / 4):
            what = f" for {job.name!r}" if job is not None else ""
            raise NoPathError(
                f"{self.task.source}: robot {arm.name!r} cannot follow its path{what} ({why}): its hand misses a "
                f"waypoint by {worst_residual * 1000:.1f} mm and the end by {res * 1000:.1f} mm (the most is "
                f"{PATH_TOLERANCE * 1000:.0f} mm and {PATH_TOLERANCE / 4 * 1000:.0f} mm). Move the robot "
                "(robots[k].position) closer"
            )
        if free and jumped:
            # the hand's path needs a joint to turn over faster than position control follows (a wrist turning
            # over from a folded pose): the simulated arm would leave the checked path, so go in joint space
            return (yield from self._joint_move(arm, qs[-1], why, job))
        n_steps = max(1, round(duration / self.dt))

        def first_block(delay: int) -> Nearest | None:
            """The first waypoint's closest approach under ``MARGIN`` if the motion starts ``delay`` steps from now,
            each waypoint checked against the arms moving in the background where they will be then."""
            for k in range(1, n_way + 1):
                self._schedule(delay + round(k / n_way * n_steps))
                near = self._check(arm, qs[k], follow, partial(stage, _min_jerk(k / n_way)) if stage else None, job)
                if near.distance < MARGIN:
                    return near
            return None

        blocked = first_block(0)
        if blocked is not None and self._may_clear(arm):
            # blocked, perhaps by an arm moving in the background: start once its motion has moved out of the way
            # (checked at the times each waypoint is reached), or plan again once it has finished
            remaining = max([len(t) for _, t, _ in self._driving] + [a.remaining for a in self._ahead.values()])
            delay = next((d for d in range(RETRY, remaining, RETRY) if first_block(d) is None), None)
            if delay is None:
                yield from self._wait_clear(arm)
                return (
                    yield from self._move(
                        arm, path, job, why=why, free=free, follow=follow, stage=stage, residual=residual, warm=warm
                    )
                )
            yield from self._hold(delay * self.dt)
            blocked = None
        if self._busy():
            self._sync_plan()
        if blocked is None:
            targets = _along(qs, n_steps)
            s = [_min_jerk(i / n_steps * n_way / n_way) for i in range(1, n_steps + 1)]
            return (yield from self._drive(arm, targets, follow, stage, s))
        if not free and warm:
            return (
                yield from self._move(
                    arm, path, job, why=why, follow=follow, stage=stage, residual=residual, warm=False
                )
            )
        end = self._check(arm, qs[-1], follow, (lambda: stage(1.0)) if stage is not None else None, job)
        if not free or end.distance < MARGIN:  # a path that must be followed, or an end no detour reaches
            raise self._blocked(why, arm, job, end if free else blocked, "end" if free else "follow")
        self._sync_plan()
        yield from self._drive(arm, _timed(self._detour(arm, qs[-1], follow, why, job, blocked), self.dt), follow)

    @staticmethod
    def _waypoints(
        arm: Arm, path: Callable[[float], tuple[np.ndarray, Any]], n_way: int, inner: float, free: bool, warm: bool
    ) -> tuple[list[np.ndarray], float, float, bool]:
        """The joint angles at the ``n_way`` waypoints of ``path`` (min-jerk in s), each solved from the one before:
        the angles (from the arm's targets now), the end's residual, the worst one, and whether a joint jumped
        (a free motion that does goes to the end's angles in joint space instead)."""
        qs, seed, res, worst, jumped = [arm.q], arm.q, 0.0, 0.0, False
        for k in range(1, n_way + 1):
            pos, yaw = path(_min_jerk(k / n_way))
            before = seed
            seed, res = arm.solve(pos, yaw, seed, tolerance=inner if k < n_way else SOLVED, warm=warm)
            worst = max(worst, res)
            qs.append(seed)
            jumped = jumped or float(np.abs(seed - before).max()) > JUMP
        return qs, res, worst, jumped

    def _schedule(self, steps: int) -> None:
        """Pose the planning twin of each arm on its way (in the background, or carrying out a motion of its job)
        where its targets put it ``steps`` physics steps from now (where it stops, past the end of its motion),
        and what it carries or swings with it."""
        for other, targets, fingers in self._driving:
            if targets:
                j = min(steps, len(targets)) - 1
                other.pose_twin(targets[j] if j >= 0 else other.q, fingers[j] if j >= 0 else other.fingers)
        staged = False
        for ahead in self._ahead.values():
            j = min(ahead.done + steps, len(ahead.targets)) - 1
            ahead.arm.pose_twin(ahead.targets[j] if j >= 0 else ahead.arm.q, ahead.arm.fingers)
            if ahead.follow is not None:
                self._pose_held(ahead.arm, ahead.follow)
            if ahead.stage is not None and j >= 0:
                ahead.stage(ahead.s[j])
                staged = True
        if staged:
            self._pose_rods(self.plan_cid)

    def _line(self, arm: Arm, pos: np.ndarray, yaw: float) -> Callable[[float], tuple[np.ndarray, float]]:
        """A straight path from where the arm's targets put the hand now to ``pos`` at ``yaw``."""
        p0, y0 = arm.forward(arm.q)
        y0 = _wrap_near(y0, yaw)
        return lambda s: (p0 + s * (pos - p0), y0 + s * (yaw - y0))

    def _held(self, arm: Arm, job: Job, planned: bool = True) -> tuple[Job, tuple, tuple]:
        """``job``'s object as ``arm``'s hand holds it now: the offset of its pose from the hand's, where the
        joint targets put the hand (``planned``) or where the simulated hand is."""
        if planned:
            arm.pose_twin(arm.q, arm.fingers)
            state = pb.getLinkState(arm.twin, 11, computeForwardKinematics=1, physicsClientId=self.plan_cid)
            hand_pos, hand_orn = np.array(state[4]), state[5]
        else:
            hand_pos, hand_orn = arm.hand()
        obj_pos, obj_orn = pb.getBasePositionAndOrientation(job.body, physicsClientId=self.cid)
        inv = pb.invertTransform(hand_pos.tolist(), hand_orn)
        return (job, *pb.multiplyTransforms(inv[0], inv[1], obj_pos, obj_orn))

    # -- the three kinds of job -------------------------------------------------------------------------
    def _place_tool(self, job: Job, action: np.ndarray) -> Steps[None]:
        arm = job.arm
        assert arm is not None
        target, yaw = self._target(job, action)
        turn = yaw - job.spec.yaw
        grasp, hand0 = self._hand_target(job, target, turn, job.spec.yaw, start=True)
        up = UP * CLEARANCE
        yield from self._move(arm, self._line(arm, grasp + up, hand0), job, why="reaching above it", free=True)
        self._take(arm, job)
        yield from self._move(arm, self._line(arm, grasp, hand0), job, why="lowering the hand onto it")
        yield from self._grip(arm, self._finger_width(job))
        held, grip = self._held(arm, job), self._held(arm, job, planned=False)
        self._carried[job.name] = (arm, grip[1], grip[2])
        yield from self._move(arm, self._line(arm, grasp + up, hand0), job, why="lifting it", follow=held)
        carry = self._object_path(job, action)

        def lifted(s: float) -> tuple[np.ndarray, float]:
            pos, y = carry(s)
            return self._hand_target(job, pos, turn, y, start=False)[0] + up, hand0 + (y - job.spec.yaw)

        yield from self._move(arm, lifted, job, why="carrying it", follow=held)
        end, hand1 = self._hand_target(job, target, turn, yaw, start=False)
        yield from self._move(arm, self._line(arm, end, hand1), job, why="setting it down", follow=held, residual=True)
        where = lambda: pb.getBasePositionAndOrientation(job.body, physicsClientId=self.cid)[0]  # noqa: E731
        yield from self._servo(job, end, hand1, target, where)  # where it is set down, on the tool itself
        yield from self._hold(SERVO_HOLD)
        del self._carried[job.name]
        self._come_to_rest(job)
        yield from self._grip(arm, FINGER_OPEN)
        yield from self._move(arm, self._line(arm, end + UP * RETRACT, hand1), job, why="backing away from it")
        self._let_go(arm, job)
        self.clearance.holding.pop(arm.name, None)
        self.plan_clearance.holding.pop(arm.name, None)
        yield from self._go_home(arm)

    def _come_to_rest(self, job: Job) -> None:
        """A tool let go settles on what it rests on: level, and touching its supports as it touches them where
        the task file puts it (neither deeper nor above). A fixed body cannot fall, so its settling is done here;
        where it stands and how it is turned are as the hand left it. Without this the hand's last fraction of a
        millimetre of sag stays in the scene, and where a ball meets the wedge near an edge that moves its
        landing by centimetres."""
        cid = self.cid
        pos, orn = pb.getBasePositionAndOrientation(job.body, physicsClientId=cid)
        level = yaw_quaternion(_yaw_of(orn))
        pb.resetBasePositionAndOrientation(job.body, pos, level, physicsClientId=cid)
        gaps = self._support_gaps(job, job.rests_on)
        if gaps:  # out of any it went into, or down until it touches the first
            drop = (0.0, 0.0, min(g - job.rests_on[n] for n, g in gaps.items()))
            pb.resetBasePositionAndOrientation(job.body, np.subtract(pos, drop), level, physicsClientId=cid)

    def _support_gaps(self, job: Job, names: Iterable[str]) -> dict[str, float]:
        """How far the tool is from each of ``names`` as pybullet reads it (those within ``SETTLE_REACH``)."""
        out = {}
        for name in names:
            gaps = [
                p[8]
                for b in self.clearance.obstacles.get(name, ())
                for p in pb.getClosestPoints(job.body, b, SETTLE_REACH, physicsClientId=self.cid)
            ]
            if gaps:
                out[name] = min(gaps)
        return out

    def _go_home(self, arm: Arm) -> Steps[None]:
        """Back to where the arm waits, folded out of the scene's way: planned now, and driven while the next
        job goes on (another arm's; a job of this arm, and the release, wait for it, see :meth:`_wait`)."""
        yield from self._joint_move(arm, self.homes[arm.name], "folding away", background=True)

    def _busy(self) -> bool:
        """Whether an arm is still moving: in the background, or carrying out a motion of its job."""
        return any(targets for _, targets, _ in self._driving) or bool(self._ahead)

    def _earlier(self, arm: Arm) -> list[str]:
        """The arms whose jobs come before ``arm``'s and are not done, when the arms work together: they go first
        where two arms' ways cross."""
        order = self._order[: self._order.index(arm.name)] if arm.name in self._order else []
        return [a for a in order if a in self._working]

    def _may_clear(self, arm: Arm) -> bool:
        """Whether what blocks ``arm`` now may move out of its way: an arm is moving, or an earlier job goes on."""
        return self._busy() or bool(self._earlier(arm))

    def _wait_clear(self, arm: Arm) -> Steps[None]:
        """Until the jobs before ``arm``'s have ended (when the arms work together and one has not), or else until
        no arm has a motion left."""
        if self._earlier(arm):
            while self._earlier(arm):
                yield
        else:
            yield from self._wait()

    def _wait(self, arm: Arm | None = None) -> Steps[None]:
        """Until ``arm`` has no motion left that runs in the background (None: no arm has a motion left)."""
        while self._busy() if arm is None else any(t for a, t, _ in self._driving if a is arm):
            yield

    def _joint_move(
        self, arm: Arm, goal: np.ndarray, why: str, job: Job | None = None, background: bool = False
    ) -> Steps[None]:
        """To the joint angles ``goal``: along the straight joint-space line if it keeps ``MARGIN`` from
        everything, else round what is in the way by RRT-Connect; ``background``: the targets are handed out
        step by step in :meth:`_after_step` while the arm's job goes on (or the next arm's)."""
        self._sync_plan()
        end = self._check(arm, goal)
        blocked = next((n for n in (self._check(arm, q) for q in joint_line(arm.q, goal)) if n.distance < MARGIN), None)
        if (end.distance < MARGIN or blocked is not None) and self._may_clear(arm):  # see _move
            yield from self._wait_clear(arm)
            return (yield from self._joint_move(arm, goal, why, job, background))
        if end.distance < MARGIN:
            raise self._blocked(why, arm, job, end, "end")
        route = [arm.q, goal] if blocked is None else self._detour(arm, goal, None, why, job, blocked)
        targets = _timed(route, self.dt)
        if self._ahead:  # another arm is on its way: checked against where it will be, as the move goes
            crossed = self._crosses(arm, targets)
            self._sync_plan()
            if crossed:
                yield from self._wait_clear(arm)
                return (yield from self._joint_move(arm, goal, why, job, background))
        if background:
            self._driving.append((arm, targets, [arm.fingers] * len(targets)))
        else:
            yield from self._drive(arm, targets)

    def _crosses(self, arm: Arm, targets: list[np.ndarray]) -> bool:
        """Whether ``arm`` along ``targets`` (one per physics step from now) comes within ``MARGIN`` of anything,
        the arms on their way checked where they will be then (every ``TIMED_CHECK`` steps, and at the end)."""
        for i in range(TIMED_CHECK - 1, len(targets) + TIMED_CHECK - 1, TIMED_CHECK):
            i = min(i, len(targets) - 1)
            self._schedule(i + 1)
            if self._check(arm, targets[i]).distance < MARGIN:
                return True
        return False

    def _detour(
        self,
        arm: Arm,
        goal: np.ndarray,
        follow: tuple[Job, tuple, tuple] | None,
        why: str,
        job: Job | None,
        blocked: Any,
    ) -> list[np.ndarray]:
        """A joint-space route round what ``blocked`` names, by RRT-Connect; NoPathError when the search fails."""
        clear = lambda q: self._check(arm, q, follow).distance >= MARGIN  # noqa: E731
        route = rrt_connect(arm.q, goal, arm.lower, arm.upper, clear, self._rng)
        if route is None:
            raise self._blocked(why, arm, job, blocked, "search")
        self._replanned.append(f"{arm.name}: {why} (round {blocked.obstacle})")
        return route

    def _carry_free(self, job: Job, action: np.ndarray) -> Steps[None]:
        arm = job.arm
        assert arm is not None
        turn = self._target(job, action)[1] - job.spec.yaw
        carry = self._object_path(job, action)

        def hand(s: float) -> tuple[np.ndarray, float]:
            pos, y = carry(s)
            return self._hand_target(job, pos, turn, y, start=False)

        held = self._held(arm, job)
        yield from self._move(arm, hand, job, why="carrying it to its release", free=True, follow=held, residual=True)

    def _toward(self, arm: Arm, pos: np.ndarray, orn: tuple[float, ...]) -> Callable[[float], tuple[np.ndarray, tuple]]:
        """A straight path (turning the hand on the way) from where the arm's targets put it now to ``pos``, ``orn``."""
        p0, o0 = arm.pose(arm.q)
        a, b = np.array(o0), np.array(orn)
        return lambda s: (p0 + s * (pos - p0), _slerp(a, b, s))

    def _raise_bob(self, job: Job, action: np.ndarray) -> Steps[int]:
        arm = job.arm
        assert arm is not None
        turn, angle = self._pendulum_command(job, action)
        approach = self._choose_flip(job, turn, angle)
        rest, side = self._bob(job, 0.0, 0.0), self._side(job, 0.0, 0.0)
        if not np.array_equal(approach, arm.q):  # it may wait there (see _ready)
            yield from self._joint_move(arm, approach, "reaching for it", job)
        self._take(arm, job)
        yield from self._move(arm, self._toward(arm, rest, side), job, why="closing in on it")
        yield from self._grip(arm, self._finger_width(job))
        constraint = arm.grasp(job.body, 1, point=True)
        wake_body(self.cid, job.body)  # asleep until now (see _begin)

        def swing(turned: float, raised: float) -> None:
            pb.resetJointState(job.plan_body, 0, turned, 0.0, physicsClientId=self.plan_cid)
            pb.resetJointState(job.plan_body, 1, raised, 0.0, physicsClientId=self.plan_cid)

        yield from self._move(
            arm, lambda s: (self._bob(job, 0.0, s * angle), self._side(job, 0.0, s * angle)), job,
            why="raising it", stage=lambda s: swing(0.0, s * angle),
        )  # fmt: skip
        yield from self._move(
            arm, lambda s: (self._bob(job, s * turn, angle), self._side(job, s * turn, angle)), job,
            why="turning its plane", stage=lambda s: swing(s * turn, angle), residual=True,
        )  # fmt: skip
        bob = lambda: pb.getLinkState(job.body, 1, physicsClientId=self.cid)[0]  # noqa: E731
        goal, side = self._bob(job, turn, angle, along=0.0), self._side(job, turn, angle)
        yield from self._servo(job, self._bob(job, turn, angle), side, goal, bob)
        return constraint

    def _choose_flip(self, job: Job, turn: float, angle: float) -> np.ndarray:
        """Which way round the hand holds the rod for this action, and the arm's joint angles where it
        approaches: the way chosen when the world was built, unless the arm follows the whole grasp, raise and
        turn of this action (each pose solved from the one before, as its motions solve them) closer or clearer
        the other way round."""
        arm = job.arm
        assert arm is not None
        self._sync_plan()
        scores, starts = {}, {}
        for flip in (job.grasp_flip, -job.grasp_flip):
            job.flip, worst, missed = flip, math.inf, 0.0
            side = self._side(job, 0.0, 0.0)
            back = -np.array(pb.getMatrixFromQuaternion(side)).reshape(3, 3)[:, 2]
            seed, residual = self._approached(job, flip)
            starts[flip] = seed
            self.plan_clearance.holding[arm.name] = frozenset((job.plan_body, job.rod[1]))
            poses = [(0.0, 0.0, back * CLEARANCE * (1 - s)) for s in np.linspace(0.0, 1.0, 6)]
            poses += [(0.0, s * angle, 0.0) for s in np.linspace(0.0, 1.0, 9)]
            poses += [(s * turn, angle, 0.0) for s in np.linspace(0.0, 1.0, 17)]
            for t, a, off in poses:
                seed, residual = arm.solve(  # each pose from the one before, as the arm's motions solve them
                    self._bob(job, t, a) + off, self._side(job, t, a), seed, tolerance=INNER_TOLERANCE
                )
                for j, v in enumerate((t, a)):
                    pb.resetJointState(job.plan_body, j, v, 0.0, physicsClientId=self.plan_cid)
                worst = min(worst, self._check(arm, seed, stage=lambda: None, moving=job).distance)
                missed = max(missed, residual - REACH_TOLERANCE)
                scores[flip] = (-max(missed, 0.0), min(worst, GRASP_MARGIN))
                if len(scores) > 1 and scores[flip] <= scores[job.grasp_flip]:
                    break  # a score only falls as the poses go on: the other way round is no better
            self.plan_clearance.holding.pop(arm.name, None)
            if scores[flip] == (0.0, GRASP_MARGIN):
                break
        job.flip = max(scores, key=lambda f: scores[f])
        self._sync_plan()
        return starts[job.flip]

    def _servo(
        self, job: Job, hand: np.ndarray, orn: float | tuple[float, ...], goal: np.ndarray, at: Callable[[], tuple]
    ) -> Steps[None]:
        """Close the loop on the held object itself: the arm sags a little under its load and the grasp gives, so
        shift the hand (at ``hand``, ``orn``) by the object's measured offset (``at()``) from ``goal``, a few
        times, letting it settle."""
        arm = job.arm
        assert arm is not None
        hand = np.array(hand, dtype=np.float64)
        for _ in range(SERVO_ROUNDS):
            yield from self._hold(SERVO_HOLD)
            hand += goal - np.array(at())
            q, self._residuals[job.name] = arm.solve(hand, orn, arm.q)
            arm.command(q)

    def _retreat(self, arms: list[Arm]) -> None:
        """Every releasing hand backs straight away from what it let go (the way its palm faces), all at once,
        while the scene runs on (re-planned round anything in the way); the targets are handed out step by step
        in :meth:`_after_step`."""
        self._sync_plan()
        for arm in arms:
            pos, orn = arm.pose(arm.q)
            back = -np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]  # the way the palm faces
            duration = max(MIN_MOVE, RETRACT / SPEED)
            n_way = max(2, math.ceil(duration * WAYPOINT_RATE))
            qs, seed, blocked = [arm.q], arm.q, None
            for k in range(1, n_way + 1):
                tolerance = INNER_TOLERANCE if k < n_way else SOLVED
                seed, _ = arm.solve(pos + back * (RETRACT * _min_jerk(k / n_way)), orn, seed, tolerance=tolerance)
                qs.append(seed)
                near = self._check(arm, seed)
                blocked = blocked or (near if near.distance < MARGIN else None)
            if blocked is None:
                targets = _along(qs, max(1, round(duration / self.dt)))
            else:
                clear = lambda q, a=arm: self._check(a, q).distance >= MARGIN  # noqa: E731
                route = rrt_connect(arm.q, qs[-1], arm.lower, arm.upper, clear, self._rng)
                if route is None:
                    raise self._blocked("backing away after the release", arm, None, blocked, "search")
                self._replanned.append(f"{arm.name}: backing away after the release")
                targets = _timed(route, self.dt)
            self._driving.append((arm, targets, [FINGER_OPEN] * len(targets)))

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
