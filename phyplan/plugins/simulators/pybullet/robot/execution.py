"""What the arms did in one trial (:class:`Execution`), and its Rerun logging: the arms' links animated from their
joint states, and what they carried.

Each link of each arm is an entity ``world/robots/<arm>/<link>`` holding its mesh (the URDF's collision mesh,
``package://`` resolved to pybullet_data, a few hundred kB per arm) and the link frame's world pose over
``sim_time``. Time runs from the start of the arms' motion; the scene's rollout begins at the release. The arms'
clearance over the trial is a scalar series (``metrics/robot_clearance_m``, capped at the 5 cm it is measured to),
and the deepest penetration, the closest approach and any re-planned motion are one line of the trial's log.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
import pybullet as pb

from phyplan.plugins.simulators.pybullet.robot.arm import LINKS, LinkMesh, link_meshes
from phyplan.plugins.simulators.pybullet.robot.collision import QUERY
from phyplan.run.recording import LOG, METRICS, PIECE, SCENE
from phyplan.taskfile.scene import Placed

ROBOTS = "world/robots"
CLEARANCE = f"{METRICS}/robot_clearance_m"  # the smallest distance between an arm (or carried tool) and anything
ROBOT_LOG = f"{LOG}/robots"
PENETRATION_NOTE = 0.005  # m: a trial whose arms went deeper than this is logged as a warning
_WHITE, _GREY = (235, 235, 235, 255), (70, 70, 70, 255)


@dataclass(frozen=True, slots=True)
class ArmTrack:
    """One arm's recorded motion: each meshed link's world pose at each sample, (n, links, 7)."""

    name: str
    poses: np.ndarray


@dataclass(frozen=True, slots=True)
class Execution:
    """What the arms did in one trial: the realised action, the scene at release, and the recorded motion.

    ``times`` run from the start of the arms' motion; the piece is released at ``release_time``, which is where
    the outcome's times (from 0) begin. ``objects`` holds the moved objects' poses (n, 7) up to the release; the
    arms' tracks (and ``clearance``) go on to the piece's landing.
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
    max_penetration_m: float = 0.0  # the deepest penetration of an arm link or a carried tool into anything
    min_clearance_m: float = QUERY  # the smallest distance between an arm (or carried tool) and anything else
    nearest: str = ""  # where min_clearance_m was, in words
    deepest: str = ""  # where max_penetration_m was, in words (empty: nothing was entered)
    clearance: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per sample of ``times``: the smallest distance
    replanned: tuple[str, ...] = ()  # the motions whose straight path was blocked and that went round
    # why the arms could not carry out the action (a NoPathError's message), empty if they did: the trial stopped
    # where that motion would have begun, nothing was released, and the piece stayed where it started
    failure: str = ""

    def log_to(self, rec: Any, meshes: bool = True) -> None:
        """Log the arms (meshes from the URDF unless ``meshes`` is False, animated link poses) and the carried
        objects to ``rec``."""
        log_execution(rec, self, meshes=meshes)

    def log_assets(self, rec: Any) -> None:
        """Log the arms' static meshes alone (shared by every trial of a context's recording)."""
        log_meshes(rec, [track.name for track in self.arms])



@cache
def _meshes() -> tuple[LinkMesh, ...]:
    return tuple(link_meshes())


def _relative(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transforms taking an object's final pose (where its static geometry was logged) to each pose in turn."""
    final_pos, final_orn = poses[-1, :3].tolist(), poses[-1, 3:].tolist()
    inv_pos, inv_orn = pb.invertTransform(final_pos, final_orn)
    out = [pb.multiplyTransforms(p[:3].tolist(), p[3:].tolist(), inv_pos, inv_orn) for p in poses]
    return np.array([t for t, _ in out]), np.array([q for _, q in out])


def log_meshes(rec: Any, arms: list[str]) -> None:
    """The static meshes of each arm's links (the same in every trial)."""
    import rerun as rr

    for arm in arms:
        for mesh in _meshes():
            path = f"{ROBOTS}/{arm}/{mesh.name}"
            color = _GREY if "finger" in mesh.name or mesh.name == "panda_hand" else _WHITE
            target = path
            if any(mesh.xyz) or any(mesh.rpy):
                target = f"{path}/mesh"
                rec.log(
                    target,
                    rr.Transform3D(translation=mesh.xyz, quaternion=pb.getQuaternionFromEuler(mesh.rpy)),
                    static=True,
                )
            rec.log(target, rr.Asset3D(path=mesh.path, albedo_factor=color), static=True)


def log_execution(rec: Any, execution: Execution, *, meshes: bool = True) -> None:
    """Log the arms (with their meshes unless ``meshes`` is False) and the objects they moved, on the
    ``sim_time`` timeline of the trial's recording."""
    import rerun as rr

    times = rr.TimeColumn("sim_time", duration=execution.times)
    if meshes:
        log_meshes(rec, [track.name for track in execution.arms])
    for track in execution.arms:
        root = f"{ROBOTS}/{track.name}"
        for mesh in _meshes():
            path = f"{root}/{mesh.name}"
            i = LINKS.index(mesh.link)
            rec.send_columns(
                path,
                indexes=[times],
                columns=rr.Transform3D.columns(translation=track.poses[:, i, :3], quaternion=track.poses[:, i, 3:]),
            )
    if len(execution.clearance) == len(execution.times):  # how close the arms came to anything, over the trial
        rec.send_columns(
            CLEARANCE, indexes=[times], columns=rr.Scalars.columns(scalars=np.minimum(execution.clearance, 1.0))
        )
    if execution.failure:
        rec.log(ROBOT_LOG, rr.TextLog(f"robots failed, nothing was released: {execution.failure}",
                                      level=rr.TextLogLevel.ERROR), static=True)  # fmt: skip
    rec.log(
        ROBOT_LOG,
        rr.TextLog(
            f"robots: max penetration {execution.max_penetration_m * 1000:.2f} mm"
            + (f" ({execution.deepest})" if execution.deepest else "")
            + f", min clearance {execution.min_clearance_m * 1000:.1f} mm"
            + (f" ({execution.nearest})" if execution.nearest else "")
            + (f"; re-planned: {'; '.join(execution.replanned)}" if execution.replanned else ""),
            level=rr.TextLogLevel.INFO if execution.max_penetration_m <= PENETRATION_NOTE else rr.TextLogLevel.WARN,
        ),
        static=True,
    )
    object_times = rr.TimeColumn("sim_time", duration=execution.object_times)
    if execution.piece not in execution.objects:  # the piece waits where it stands until the release
        rec.send_columns(
            PIECE,
            indexes=[rr.TimeColumn("sim_time", duration=[0.0])],
            columns=rr.Transform3D.columns(translation=[execution.placed[execution.piece].position]),
        )
    for name, poses in execution.objects.items():
        if poses.size == 0:
            continue
        if execution.kinds[name] == "pendulum":
            pivot, bob = poses[:, :3], poses[:, 3:6]
            rec.send_columns(
                f"{SCENE}/{name}/bob", indexes=[object_times], columns=rr.Transform3D.columns(translation=bob)
            )
            rec.send_columns(
                f"{SCENE}/{name}/rod",
                indexes=[object_times],
                columns=rr.LineStrips3D.columns(strips=list(np.stack([pivot, bob], axis=1))),
            )
        elif name == execution.piece:
            rec.send_columns(PIECE, indexes=[object_times], columns=rr.Transform3D.columns(translation=poses[:, :3]))
        else:
            translation, quaternion = _relative(poses)
            rec.send_columns(
                f"{SCENE}/{name}",
                indexes=[object_times],
                columns=rr.Transform3D.columns(translation=translation, quaternion=quaternion),
            )
