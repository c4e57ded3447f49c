"""One Franka Panda arm in pybullet: inverse kinematics, joint-space tracking, gripper and grasp constraints.

The arm lives in two clients: the *physics* client, where it is driven by position control, collides with the
scene and carries objects, and a *planning* client that is never stepped, where inverse kinematics is solved and
waypoints are checked against a copy of the scene by resetting a twin of the arm, so that planning a motion does
not disturb the simulated state.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data

from phyplan.taskfile.schema import RobotSpec

PANDA_URDF = "franka_panda/panda.urdf"
ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
TWIN_JOINTS = [*ARM_JOINTS, *FINGER_JOINTS]
GRASP_LINK = 11  # panda_grasptarget, between the fingertips
LINKS = tuple(range(-1, 11))  # the links that carry a mesh: the base and links 0..10
HOME = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, math.pi / 4)
ARM_FORCES = (87.0,) * 4 + (12.0,) * 3
FINGER_FORCE = 20.0
FINGER_OPEN = 0.04  # each finger's travel, m
REACH = 0.855  # from the shoulder (joint 2) to the grasp target, stretched out, m
SHOULDER = 0.333  # height of joint 2 above the base, m
SOLVED = 2e-5  # m: inverse kinematics is repeated until the grasp target is this close to where it is asked
NEWTON_STEPS = 8  # Gauss-Newton steps of a warm-started solve before it falls back on pybullet's solver
NEWTON_DAMPING = 1e-4  # the damping (squared) of each step's least squares
NEWTON_REACH = 0.2  # rad: the most a joint turns in one step
_DAMPED = NEWTON_DAMPING * np.eye(6)
_STILL_JOINTS = [[0.0]] * len(TWIN_JOINTS)  # the twin's joint speeds: it is posed, never moved


def urdf_path() -> Path:
    return Path(pybullet_data.getDataPath()) / PANDA_URDF


def top_down(yaw: float) -> list[float]:
    """The hand's orientation pointing straight down, turned by ``yaw`` about the vertical."""
    return list(pb.getQuaternionFromEuler([math.pi, 0.0, yaw]))


def hand_yaw(orn: tuple[float, ...]) -> float:
    """The yaw of a top-down hand orientation (the inverse of :func:`top_down`)."""
    m = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return math.atan2(m[1, 0], m[0, 0])


@dataclass(frozen=True, slots=True)
class LinkMesh:
    """A link's mesh file and its pose in the link frame, from the URDF (``package://`` resolved)."""

    link: int
    name: str
    path: Path
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]


def _rotation_vector(m: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, rad) of the rotation matrix ``m``."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()  # plain floats: called at every inverse-kinematics step
    cos = max(-1.0, min(1.0, (a + e + i - 1.0) / 2.0))
    angle = math.acos(cos)
    axis = np.array([h - f, c - g, d - b])
    if angle < 1e-6:
        return axis / 2.0
    if math.pi - angle < 1e-6:  # half a turn: the axis from the symmetric part
        k = int(np.argmax(np.diag(m)))
        axis = (m[:, k] + np.eye(3)[k]) / math.sqrt(2.0 * (1.0 + m[k, k]))
        return axis * angle
    return axis * (angle / (2.0 * math.sin(angle)))


def link_meshes() -> list[LinkMesh]:
    """The collision meshes of the Panda's links (small .obj files; the visual ones are 9 MB)."""
    root = ElementTree.parse(urdf_path()).getroot()
    names = {"panda_link0": -1}
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf_path()), physicsClientId=cid)
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            names[pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()] = j
    finally:
        pb.disconnect(physicsClientId=cid)
    out = []
    for link in root.iter("link"):
        name = link.get("name", "")
        node = link.find("collision")
        mesh = node.find("geometry/mesh") if node is not None else None
        if node is None or mesh is None or names.get(name) not in LINKS:
            continue
        origin = node.find("origin")
        xyz = tuple(float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split())
        rpy = tuple(float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split())
        path = urdf_path().parent / mesh.get("filename", "").removeprefix("package://")
        out.append(LinkMesh(names[name], name, path, xyz, rpy))  # type: ignore[arg-type]
    return out


def sleep_body(cid: int, body: int) -> None:
    """Put ``body`` out of the dynamics, still, until it is woken (a contact wakes it too)."""
    for state in (pb.ACTIVATION_STATE_ENABLE_SLEEPING, pb.ACTIVATION_STATE_SLEEP):
        pb.changeDynamics(body, -1, activationState=state, physicsClientId=cid)


def wake_body(cid: int, body: int) -> None:
    """Put ``body`` back in the dynamics, and keep it there."""
    for state in (pb.ACTIVATION_STATE_WAKE_UP, pb.ACTIVATION_STATE_DISABLE_SLEEPING):
        pb.changeDynamics(body, -1, activationState=state, physicsClientId=cid)


class Arm:
    """A Panda in a physics client (driven) and its twin in a planning client (for inverse kinematics)."""

    def __init__(self, spec: RobotSpec, cid: int, plan_cid: int):
        self.spec = spec
        self.name = spec.name
        self.cid, self.plan_cid = cid, plan_cid
        roll = math.pi if spec.mount == "ceiling" else 0.0
        self.base_position = tuple(float(v) for v in spec.position)
        self.base_orientation = pb.getQuaternionFromEuler([roll, 0.0, spec.yaw])
        self.body = self._load(cid)
        self.twin = self._load(plan_cid)
        info = [pb.getJointInfo(self.body, j, physicsClientId=cid) for j in ARM_JOINTS]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.q = np.array(HOME)  # the joint targets last commanded
        self.asleep = False
        self.parked = False  # done with its motions: it sleeps once it is still (until commanded again)
        self.fingers = FINGER_OPEN
        # the hand's yaw relative to the direction the base faces at HOME with the wrist (joint 7) mid-travel
        self._set_twin(np.r_[self.q[:6], (self.lower[6] + self.upper[6]) / 2])
        self.yaw_offset = hand_yaw(self._twin_hand()[1]) - spec.yaw
        self._base_rotation = np.array(pb.getMatrixFromQuaternion(self.base_orientation)).reshape(3, 3)
        self._dofs = sum(
            pb.getJointInfo(self.twin, j, physicsClientId=plan_cid)[2] != pb.JOINT_FIXED
            for j in range(pb.getNumJoints(self.twin, physicsClientId=plan_cid))
        )

    def _load(self, cid: int) -> int:
        return pb.loadURDF(
            str(urdf_path()), self.base_position, self.base_orientation, useFixedBase=True, physicsClientId=cid
        )

    @property
    def shoulder(self) -> np.ndarray:
        """Where joint 2 is: the centre of the arm's reach."""
        up = -1.0 if self.spec.mount == "ceiling" else 1.0
        return np.array([*self.base_position[:2], self.base_position[2] + up * SHOULDER])

    def neutral_yaw(self, target: np.ndarray) -> float:
        """The hand yaw in the middle of the wrist's travel when reaching for ``target``."""
        direction = math.atan2(target[1] - self.base_position[1], target[0] - self.base_position[0])
        return direction + self.yaw_offset

    # -- kinematics (planning client) -----------------------------------------------------------------
    def _set_twin(self, q: np.ndarray) -> None:
        # the fingers open: inverse kinematics reads them too, the same answer whatever was checked before
        self.pose_twin(q, FINGER_OPEN)

    def pose_twin(self, q: np.ndarray, fingers: float) -> None:
        """Put the planning twin at ``q`` with its fingers at ``fingers``, to check it against the scene there."""
        values = [[v] for v in np.asarray(q, dtype=np.float64).tolist()] + [[fingers]] * len(FINGER_JOINTS)
        pb.resetJointStatesMultiDof(self.twin, TWIN_JOINTS, values, _STILL_JOINTS, physicsClientId=self.plan_cid)

    def _twin_hand(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        state = pb.getLinkState(self.twin, GRASP_LINK, computeForwardKinematics=1, physicsClientId=self.plan_cid)
        return state[4], state[5]

    def solve(
        self,
        position: np.ndarray,
        yaw: float | Sequence[float],
        seed: np.ndarray,
        rounds: int = 20,
        tolerance: float = SOLVED,
        warm: bool = True,
    ) -> tuple[np.ndarray, float]:
        """Joint angles that put the grasp target at ``position``, hand pointing down at ``yaw`` (or in the
        orientation ``yaw``, a quaternion x, y, z, w), from ``seed`` (so consecutive waypoints give continuous
        joint paths), clipped to the joint limits. Returns the angles and the position residual (m).

        A ``warm`` seed (a pose close by: the waypoint before) is refined by damped Gauss-Newton steps on the
        hand's position and orientation (:meth:`_newton`): a few steps, each the smallest joint change that
        removes the error, reach ``tolerance`` (in m, and in rad for the orientation). Where they do not (and from
        a cold seed) pybullet's damped least squares is repeated from its own answer until the position is within
        ``tolerance``: it converges slowly (about 1 ms a call), and its answers drift along the arm's redundant
        joint as it does.
        """
        orn = top_down(yaw) if np.isscalar(yaw) else list(yaw)  # type: ignore[arg-type]
        if warm:
            found = self._newton(np.asarray(position, dtype=np.float64), orn, np.asarray(seed), tolerance)
            if found is not None:
                return found
        q = np.asarray(seed, dtype=np.float64)
        residual = math.inf
        self._set_twin(q)
        for _ in range(rounds):
            sol = pb.calculateInverseKinematics(
                self.twin,
                GRASP_LINK,
                list(position),
                orn,
                maxNumIterations=100,
                residualThreshold=1e-7,
                physicsClientId=self.plan_cid,
            )
            q = np.clip(np.array(sol[: len(ARM_JOINTS)]), self.lower, self.upper)
            self._set_twin(q)
            residual = float(np.linalg.norm(np.subtract(self._twin_hand()[0], position)))
            if residual < tolerance:
                break
        return q, residual

    def _newton(
        self, position: np.ndarray, orn: Sequence[float], seed: np.ndarray, tolerance: float
    ) -> tuple[np.ndarray, float] | None:
        """Damped Gauss-Newton from ``seed`` on the grasp target's position and the hand's orientation (the
        Jacobian from pybullet); the angles and the position residual once both errors are within ``tolerance``
        (m, rad), or None after ``NEWTON_STEPS`` steps. A joint at its limit that a step would push further is
        left out of that step (clipped back, it stalled the others)."""
        want = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        lower, upper, rotation, n = self.lower, self.upper, self._base_rotation, len(ARM_JOINTS)
        q = np.minimum(np.maximum(np.asarray(seed, dtype=np.float64), lower), upper)  # np.clip, with less overhead
        zeros, fingers = [0.0] * self._dofs, [FINGER_OPEN] * len(FINGER_JOINTS)
        for step in range(NEWTON_STEPS + 1):
            self._set_twin(q)
            pos, cur = self._twin_hand()
            turned = want @ np.array(pb.getMatrixFromQuaternion(cur)).reshape(3, 3).T
            error = np.concatenate((position - pos, _rotation_vector(turned)))
            residual = math.sqrt(float(error[:3] @ error[:3]))
            if residual < tolerance and math.sqrt(float(error[3:] @ error[3:])) < tolerance:
                return q, residual
            if step == NEWTON_STEPS:
                break
            angles = q.tolist() + fingers
            linear, angular = pb.calculateJacobian(
                self.twin, GRASP_LINK, [0.0, 0.0, 0.0], angles, zeros, zeros, physicsClientId=self.plan_cid
            )
            # pybullet gives a fixed base's Jacobian in the base's frame
            jac = np.concatenate((rotation @ np.array(linear)[:, :n], rotation @ np.array(angular)[:, :n]))
            dq = jac.T @ np.linalg.solve(jac @ jac.T + _DAMPED, error)
            pinned = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
            if pinned.any():  # a joint held at its limit: the step the other joints can take without it
                jac[:, pinned] = 0.0
                dq = jac.T @ np.linalg.solve(jac @ jac.T + _DAMPED, error)
            biggest = float(np.abs(dq).max())
            if biggest > NEWTON_REACH:
                dq *= NEWTON_REACH / biggest
            q = np.minimum(np.maximum(q + dq, lower), upper)
        return None

    def reach(self, position: np.ndarray, yaw: float | Sequence[float]) -> tuple[np.ndarray, float]:
        """:meth:`solve` from a cold start: from home, and where that misses, from home turned at the base or the
        wrist; the closest answer."""
        best = self.solve(position, yaw, np.array(HOME), rounds=20, warm=False)
        for joint, turn in ((6, -2.0), (6, 2.0), (0, -1.0), (0, 1.0)):
            if best[1] <= 1e-4:
                break
            seed = np.array(HOME)
            seed[joint] += turn
            found = self.solve(position, yaw, seed, rounds=20, warm=False)
            best = found if found[1] < best[1] else best
        return best

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, tuple[float, ...]]:
        """Where the grasp target is, and the hand's orientation (x, y, z, w), for joint angles ``q``."""
        self._set_twin(q)
        pos, orn = self._twin_hand()
        return np.array(pos), tuple(orn)

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Where the grasp target is, and the hand's yaw, for joint angles ``q``."""
        self._set_twin(q)
        pos, orn = self._twin_hand()
        return np.array(pos), hand_yaw(orn)

    # -- the simulated arm (physics client) -----------------------------------------------------------
    def reset(self, q: np.ndarray, fingers: float = FINGER_OPEN) -> None:
        """Put the arm at ``q`` at rest and hold it there (used when the world is built)."""
        self.q, self.fingers = np.asarray(q, dtype=np.float64), fingers
        for j, v in zip(ARM_JOINTS, self.q, strict=True):
            pb.resetJointState(self.body, j, float(v), 0.0, physicsClientId=self.cid)
        for j in FINGER_JOINTS:
            pb.resetJointState(self.body, j, fingers, 0.0, physicsClientId=self.cid)
        self.command(self.q, fingers)

    def sleep(self) -> None:
        """Stand still, out of the dynamics, until commanded again (or struck: a contact wakes it). An idle arm
        holding its pose costs most of a physics step; asleep it costs almost nothing."""
        sleep_body(self.cid, self.body)
        self.asleep, self.parked = True, False

    def wake(self) -> None:
        wake_body(self.cid, self.body)
        self.asleep = False

    def motion(self) -> float:
        """The sum of the squared joint speeds of the simulated arm (fingers too), rad²/s²: how pybullet tells
        whether a body is still enough to sleep."""
        states = pb.getJointStates(self.body, TWIN_JOINTS, physicsClientId=self.cid)
        return float(sum(s[1] * s[1] for s in states))

    def command(self, q: np.ndarray, fingers: float | None = None) -> None:
        """Position-control the arm toward ``q`` (and each finger toward ``fingers``, m from the centre)."""
        if self.asleep:
            self.wake()
        self.parked = False
        self.q = np.asarray(q, dtype=np.float64)
        if fingers is not None:
            self.fingers = fingers
        pb.setJointMotorControlArray(
            self.body,
            list(ARM_JOINTS) + list(FINGER_JOINTS),
            pb.POSITION_CONTROL,
            targetPositions=[*self.q, self.fingers, self.fingers],
            forces=[*ARM_FORCES, FINGER_FORCE, FINGER_FORCE],
            physicsClientId=self.cid,
        )

    def link_name(self, link: int) -> str:
        """The URDF name of link ``link`` (-1: the base), for messages."""
        if link == -1:
            return "panda_link0"
        if link < -1:
            return "carried tool"
        return pb.getJointInfo(self.body, link, physicsClientId=self.cid)[12].decode()

    def hand(self) -> tuple[np.ndarray, tuple[float, ...]]:
        """The grasp target's world position and orientation in the physics client."""
        state = pb.getLinkState(self.body, GRASP_LINK, computeForwardKinematics=1, physicsClientId=self.cid)
        return np.array(state[4]), state[5]

    def joints(self) -> np.ndarray:
        states = pb.getJointStates(self.body, list(ARM_JOINTS), physicsClientId=self.cid)
        return np.array([s[0] for s in states])

    def link_poses(self) -> np.ndarray:
        """(len(LINKS), 7): each meshed link's world frame as position + quaternion (x, y, z, w)."""
        states = pb.getLinkStates(self.body, list(LINKS[1:]), computeForwardKinematics=1, physicsClientId=self.cid)
        return np.array([(*self.base_position, *self.base_orientation), *((*s[4], *s[5]) for s in states)])

    def grasp(self, body: int, link: int, point: bool) -> int:
        """Hold ``body``'s ``link`` where it is now: a point-to-point constraint (``point``, for a pendulum
        bob that must keep turning on its rod) or a fixed one. Returns the constraint id."""
        hand_pos, hand_orn = self.hand()
        if link < 0:
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=self.cid)
        else:
            state = pb.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=self.cid)
            pos, orn = state[0], state[1]
        inv_pos, inv_orn = pb.invertTransform(hand_pos.tolist(), hand_orn)
        rel_pos, rel_orn = pb.multiplyTransforms(inv_pos, inv_orn, pos, orn)
        return pb.createConstraint(
            self.body,
            GRASP_LINK,
            body,
            link,
            pb.JOINT_POINT2POINT if point else pb.JOINT_FIXED,
            [0, 0, 0],
            rel_pos,
            [0, 0, 0],
            parentFrameOrientation=rel_orn,
            physicsClientId=self.cid,
        )
