"""Where every object of a task stands for one context and one action.

Simulators and loggers share this, so an action means the same thing to all of them:

* ``x``, ``y``, ``z`` set that coordinate of the object's position;
* ``yaw`` rotates the object about the vertical axis through the parameter's ``pivot`` (default: the
  object's own position), turning its yaw by the same angle;
* ``vx``, ``vy``, ``vz`` set that component of the object's initial velocity;
* ``release_angle`` and ``release_velocity`` set a pendulum's angle from the vertical and its angular
  velocity at release.

Latent parameters from the context replace the properties they name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel

from phyplan.core.errors import SimulationError
from phyplan.core.task import Task
from phyplan.core.types import Context

#: (model class, attribute) -> whether its objects have it (a task-file object's fields are the same for all)
_HAS: dict[tuple[type, str], bool] = {}


def spec_attr(obj: Any, name: str, default: Any) -> Any:
    """``getattr(obj, name, default)``, without the AttributeError a pydantic model builds for each missing field
    (it costs more than the geometry it serves): a strict model class has an attribute for all its objects or none."""
    cls = type(obj)
    has = _HAS.get((cls, name))
    if has is None:
        if not (isinstance(obj, BaseModel) and cls.model_config.get("extra") == "forbid"):
            return getattr(obj, name, default)
        has = _HAS[(cls, name)] = hasattr(obj, name)
    return getattr(obj, name) if has else default


@dataclass(frozen=True, slots=True)
class Placed:
    """One object, placed: its spec (latents applied), position, yaw, initial velocity, a pendulum's angle."""

    spec: Any
    position: tuple[float, float, float]
    yaw: float
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angle: float = 0.0
    spin: float = 0.0


@dataclass
class PlacedRows:
    """One object placed for a batch of actions: its spec (latents applied) and, per row, position, yaw, initial
    velocity, and a pendulum's release angle and angular velocity."""

    spec: Any
    position: np.ndarray  # (B, 3)
    yaw: np.ndarray  # (B,)
    velocity: np.ndarray  # (B, 3) the file's ``velocity`` or a vx/vy/vz action
    angle: np.ndarray  # (B,)
    spin: np.ndarray  # (B,)


def place(task: Task, context: Context, action: np.ndarray | None, *, need_latents: bool = True) -> dict[str, Placed]:
    """Place every object of ``task`` for ``context`` and one (checked) ``action`` vector.

    With ``action=None`` every object stays where the task file puts it: the scene before the robot acts.
    """
    rows = place_rows(task, context, None if action is None else np.asarray(action)[None], need_latents=need_latents)
    return {
        name: Placed(
            spec=r.spec,
            position=tuple(float(v) for v in r.position[0]),  # type: ignore[arg-type]
            yaw=float(r.yaw[0]),
            velocity=tuple(float(v) for v in r.velocity[0]),  # type: ignore[arg-type]
            angle=float(r.angle[0]),
            spin=float(r.spin[0]),
        )
        for name, r in rows.items()
    }


def place_rows(
    task: Task, context: Context, actions: np.ndarray | None, *, need_latents: bool = True
) -> dict[str, PlacedRows]:
    """:func:`place` for every row of ``actions`` (B, n) at once (one row where ``actions`` is None), with the
    same arithmetic per row: the latents are applied once and each action parameter acts on a column."""
    spec = task.spec
    missing = [lat.name for lat in spec.latents if lat.name not in context.latents]
    if missing and need_latents:
        raise SimulationError(
            f"task {task.id!r}: the context has no value for latent parameters {missing}; a fine simulator "
            "needs the full context from Task.context(), not the planner's context.public()"
        )
    updates: dict[str, dict[str, float]] = {}
    for lat in spec.latents:
        if lat.name in context.latents:
            updates.setdefault(lat.object, {})[lat.property] = float(context.latents[lat.name])

    n = 1 if actions is None else len(actions)
    objects = spec.objects
    index = {obj.name: i for i, obj in enumerate(objects)}
    anchors = [list(obj.anchor) for obj in objects]
    if spec.goal in index:
        anchors[index[spec.goal]][:2] = context.goal[:2]
    # per object (O, B, ...): where the file puts it, then each action parameter acts on its rows
    position = np.repeat(np.array([[float(v) for v in a] for a in anchors], dtype=np.float64)[:, None], n, axis=1)
    turned = [float(spec_attr(obj, "yaw", 0.0)) for obj in objects]
    yaw = np.repeat(np.array(turned, dtype=np.float64)[:, None], n, axis=1)
    start = [[float(v) for v in spec_attr(obj, "velocity", (0.0, 0.0, 0.0))] for obj in objects]
    velocity = np.repeat(np.array(start, dtype=np.float64).reshape(len(objects), 1, 3), n, axis=1)
    angle, spin = np.zeros((len(objects), n)), np.zeros((len(objects), n))

    params = task.action_space.params if actions is not None else ()
    values = np.asarray(actions, dtype=np.float64).reshape(n, len(params)).T if actions is not None else ()
    names = task.action_space.names if actions is not None else []
    for param, value in zip(params, values, strict=True):
        o = index[param.object]
        if param.mode in ("x", "y", "z"):
            position[o, :, "xyz".index(param.mode)] = value
        elif param.mode in ("vx", "vy", "vz"):
            velocity[o, :, "xyz".index(param.mode[1])] = value
        elif param.mode == "yaw":
            pivot = spec.actions[names.index(param.name)].pivot
            px, py = (float(v) for v in pivot) if pivot is not None else (position[o, :, 0], position[o, :, 1])
            dx, dy = position[o, :, 0] - px, position[o, :, 1] - py
            c = np.array([math.cos(v) for v in value.tolist()], dtype=np.float64)
            sn = np.array([math.sin(v) for v in value.tolist()], dtype=np.float64)
            position[o, :, :2] = np.stack([px + c * dx - sn * dy, py + sn * dx + c * dy], axis=1)
            yaw[o] = yaw[o] + value
        elif param.mode == "release_angle":
            angle[o] = value
        elif param.mode == "release_velocity":
            spin[o] = value
        else:  # the task-file schema admits no other mode
            raise SimulationError(f"task {task.id!r}: unknown action mode {param.mode!r}")

    return {
        obj.name: PlacedRows(
            spec=obj.model_copy(update=updates[obj.name]) if obj.name in updates else obj,
            position=position[o],
            yaw=yaw[o],
            velocity=velocity[o],
            angle=angle[o],
            spin=spin[o],
        )
        for o, obj in enumerate(objects)
    }


def extent(task: Task, margin: float = 0.1) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) around every object but the floor and every goal the context sampler can draw."""
    spec = task.spec
    points = [obj.anchor[:2] for obj in spec.objects if obj.framed]
    sampler = spec.context.goal
    if sampler.polar is not None:
        p = sampler.polar
        for a in np.linspace(p.angle.low, p.angle.high, 65):
            for d in (p.distance.low, p.distance.high):
                points.append((p.origin[0] + d * math.cos(a), p.origin[1] + d * math.sin(a)))
    for r in sampler.regions or []:
        points += [(r.x.low, r.y.low), (r.x.high, r.y.high)]
    xy = np.array(points, dtype=np.float64)
    half = max(spec.object(spec.goal).size) / 2 + margin
    lo, hi = xy.min(axis=0) - half, xy.max(axis=0) + half
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def yaw_quaternion(yaw: float) -> list[float]:
    """The (x, y, z, w) quaternion of a rotation by ``yaw`` about z."""
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


#: the wedge's eight triangles over :func:`wedge_vertices`, for drawing it
WEDGE_TRIANGLES = ((0, 2, 1), (0, 3, 2), (0, 1, 5), (0, 5, 4), (3, 4, 5), (3, 5, 2), (0, 4, 3), (1, 2, 5))


def wedge_vertices(size: tuple[float, float], incline: float) -> np.ndarray:
    """The six corners of a wedge in its own frame: footprint centred at the origin, rising toward +y."""
    sx, sy = size[0] / 2, size[1] / 2
    h = size[1] * math.tan(incline)
    return np.array(
        [[-sx, -sy, 0], [sx, -sy, 0], [sx, sy, 0], [-sx, sy, 0], [-sx, sy, h], [sx, sy, h]], dtype=np.float64
    )


def goal_boxes(
    size: tuple[float, float], thickness: float, wall_height: float, wall: float = 0.01
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """The goal as boxes (centre offset from its base centre, half extents): a floor plate and its walls."""
    hx, hy, ht = size[0] / 2, size[1] / 2, thickness / 2
    boxes = [((0.0, 0.0, ht), (hx, hy, ht))]
    if wall_height > 0:
        zc, hz, hw = thickness + wall_height / 2, wall_height / 2, wall / 2
        boxes += [
            ((0.0, hy - hw, zc), (hx, hw, hz)),
            ((0.0, -hy + hw, zc), (hx, hw, hz)),
            ((hx - hw, 0.0, zc), (hw, hy, hz)),
            ((-hx + hw, 0.0, zc), (hw, hy, hz)),
        ]
    return boxes
