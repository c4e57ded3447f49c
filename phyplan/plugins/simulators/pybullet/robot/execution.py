"""Rerun logging of a robot execution: the arms' links animated from their joint states, and what they carried.

Each link of each arm is an entity ``world/robots/<arm>/<link>`` holding its mesh (the URDF's collision mesh,
``package://`` resolved to pybullet_data, a few hundred kB per arm) and the link frame's world pose over
``sim_time``. Time runs from the start of the arms' motion; the scene's rollout begins at the release. The arms'
clearance over the trial is a scalar series (``metrics/robot_clearance_m``, capped at the 5 cm it is measured to),
and the deepest penetration, the closest approach and any re-planned motion are one line of the trial's log.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np
import pybullet as pb

from phyplan.core.recording import LOG, METRICS, PIECE, SCENE
from phyplan.plugins.simulators.pybullet.robot.arm import LINKS, LinkMesh, link_meshes

if TYPE_CHECKING:
    from phyplan.plugins.simulators.pybullet.robot.executor import Execution

ROBOTS = "world/robots"
CLEARANCE = f"{METRICS}/robot_clearance_m"  # the smallest distance between an arm (or carried tool) and anything
ROBOT_LOG = f"{LOG}/robots"
PENETRATION_NOTE = 0.005  # m: a trial whose arms went deeper than this is logged as a warning
_WHITE, _GREY = (235, 235, 235, 255), (70, 70, 70, 255)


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
