"""How skills compose: the scene's geometry for a batch of actions, and the state of a batch of pieces.

A coarse simulator runs a task's skill chain by calling each skill's :meth:`phyplan.core.Skill.compose` in turn
on a :class:`PieceBatch`: every skill moves the pieces it applies to and marks those that landed. Geometry comes
from the task spec through :class:`World` (one builder per object type, none per task), so a new task that uses
these skills needs no Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from phyplan.core.scene import place
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent

SURFACE_TYPES = ("plane", "box", "cylinder", "wedge", "goal")


@dataclass
class Body:
    """One object across the batch: its (latent-applied) spec and, per row, position, yaw, angle and spin."""

    spec: Any
    position: np.ndarray  # (B, 3)
    yaw: np.ndarray  # (B,)
    angle: np.ndarray  # (B,) a pendulum's release angle
    spin: np.ndarray  # (B,) a pendulum's release angular velocity


class World:
    """The scene of one context for a batch of actions: where everything is, and geometric queries on it."""

    def __init__(self, task: Task, context: Context, actions: np.ndarray):
        self.task = task
        rows = [place(task, context, a, need_latents=False) for a in actions]
        self.size = len(actions)
        self.bodies: dict[str, Body] = {}
        for name in rows[0]:
            placed = [r[name] for r in rows]
            self.bodies[name] = Body(
                spec=placed[0].spec,
                position=np.array([p.position for p in placed], dtype=np.float64),
                yaw=np.array([p.yaw for p in placed]),
                angle=np.array([p.angle for p in placed]),
                spin=np.array([p.spin for p in placed]),
            )
        self.piece = self.bodies[task.spec.piece]
        self.gravity = task.spec.physics.gravity
        self.surfaces = [
            n
            for n, b in self.bodies.items()
            if n != task.spec.piece and b.spec.type in SURFACE_TYPES and getattr(b.spec, "collide", True)
        ]

    def of_type(self, kind: str) -> list[str]:
        return [n for n, b in self.bodies.items() if b.spec.type == kind]

    def piece_radius(self) -> float:
        """Distance from the piece's centre to its bottom."""
        s = self.piece.spec
        return float(s.radius if s.type == "sphere" else s.height / 2 if s.type == "cylinder" else s.size[2] / 2)

    def piece_reach(self) -> float:
        """Horizontal distance from the piece's centre to its edge."""
        s = self.piece.spec
        return float(s.radius if s.type in ("sphere", "cylinder") else min(s.size[:2]) / 2)

    def _local(self, name: str, xy: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Points (R, ..., 2) in the object's own frame."""
        b = self.bodies[name]
        c, s = np.cos(b.yaw[rows]), np.sin(b.yaw[rows])
        shape = (-1,) + (1,) * (xy.ndim - 2)
        d = xy - b.position[rows, :2].reshape(*shape, 2)
        return np.stack(
            [
                c.reshape(shape) * d[..., 0] + s.reshape(shape) * d[..., 1],
                -s.reshape(shape) * d[..., 0] + c.reshape(shape) * d[..., 1],
            ],
            axis=-1,
        )

    def contact_height(self, name: str, xy: np.ndarray, rows: np.ndarray, radius: float) -> np.ndarray:
        """Height of the piece's centre when it touches the object's top at ``xy`` (NaN off the footprint)."""
        b = self.bodies[name]
        spec, kind = b.spec, b.spec.type
        shape = (-1,) + (1,) * (xy.ndim - 2)
        base = b.position[rows, 2].reshape(shape)
        if kind == "plane":
            return np.broadcast_to(base + radius, xy.shape[:-1]).copy()
        local = self._local(name, xy, rows)
        if kind == "cylinder":
            inside = np.hypot(local[..., 0], local[..., 1]) <= spec.radius
            top = base + spec.height / 2
        else:
            hx, hy = (spec.size[0] / 2, spec.size[1] / 2)
            inside = (np.abs(local[..., 0]) <= hx) & (np.abs(local[..., 1]) <= hy)
            if kind == "box":
                top = base + spec.size[2] / 2
            elif kind == "goal":
                top = base + spec.thickness
                if spec.wall_height > 0:  # its walls: a piece that clips one touches the goal there
                    floor = np.where(inside, top + radius, np.nan)
                    return np.fmax(floor, self._rim_height(spec, local, base, radius))
            else:  # wedge: the incline rises toward +y from the base
                top = base + (local[..., 1] + hy) * math.tan(spec.incline) + radius / math.cos(spec.incline) - radius
        return np.where(inside, top + radius, np.nan)

    @staticmethod
    def _rim_height(spec: Any, local: np.ndarray, base: np.ndarray, radius: float) -> np.ndarray:
        """Height of a round piece's centre when it touches the top edge of a goal's walls (NaN beyond reach):
        the walls (``goal_boxes``) fill the band between the footprint's edge and ``wall`` inside it."""
        from phyplan.core.scene import goal_boxes

        (_, (hx, hy, _)), (_, (_, hw, _)) = goal_boxes(spec.size, spec.thickness, spec.wall_height)[:2]
        ax, ay = np.abs(local[..., 0]), np.abs(local[..., 1])
        outside = np.hypot(np.maximum(ax - hx, 0.0), np.maximum(ay - hy, 0.0))
        inner = np.minimum(hx - 2 * hw - ax, hy - 2 * hw - ay)  # > 0 inside the walls
        gap = np.where(inner > 0, inner, outside)  # horizontal distance from the centre to the nearest wall top
        top = base + spec.thickness + spec.wall_height
        with np.errstate(invalid="ignore"):
            return np.where(gap <= radius, top + np.sqrt(np.maximum(radius * radius - gap * gap, 0.0)), np.nan)

    def support(self, xy: np.ndarray, z: np.ndarray, rows: np.ndarray, radius: float, tol: float = 5e-3) -> np.ndarray:
        """The flat object each piece rests on (its centre ``radius`` above the top), or '' (object array)."""
        out = np.full(len(rows), "", dtype=object)
        for name in self.surfaces:
            if self.bodies[name].spec.type == "wedge":
                continue
            h = self.contact_height(name, xy[:, None, :], rows, radius)[:, 0]
            hit = (out == "") & (np.abs(h - z) < tol)
            out[hit] = name
        return out

    def exit_distance(self, name: str, xy: np.ndarray, heading: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Distance along ``heading`` (unit, (R, 2)) from ``xy`` to the edge of the object's footprint."""
        b = self.bodies[name]
        spec = b.spec
        if spec.type == "plane":
            return np.full(len(rows), np.inf)
        p = self._local(name, xy[:, None, :], rows)[:, 0]
        c, s = np.cos(b.yaw[rows]), np.sin(b.yaw[rows])
        h = np.stack([c * heading[:, 0] + s * heading[:, 1], -s * heading[:, 0] + c * heading[:, 1]], axis=1)
        if spec.type == "cylinder":
            bq = (p * h).sum(axis=1)
            cq = (p * p).sum(axis=1) - spec.radius**2
            return -bq + np.sqrt(np.maximum(bq * bq - cq, 0.0))
        half = np.array([spec.size[0] / 2, spec.size[1] / 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(h > 0, (half - p) / h, np.where(h < 0, (-half - p) / h, np.inf))
        return np.maximum(t.min(axis=1), 0.0)


@dataclass
class PieceBatch:
    """The state of B pieces between skills. Rows marked ``done`` have landed."""

    position: np.ndarray  # (B, 3)
    velocity: np.ndarray  # (B, 3)
    time: np.ndarray  # (B,)
    support: np.ndarray  # (B,) object the piece rests or slides on, '' in flight
    contact: np.ndarray  # (B,) object the piece just struck ('' if none)
    done: np.ndarray  # (B,) bool
    event: np.ndarray  # (B,) LandingEvent values
    surface: np.ndarray  # (B,) landing surface for CONTACT
    striker: np.ndarray  # (B, 3) velocity of a tool that strikes the piece (swing -> hit)
    striker_body: str = ""
    record: bool = False
    segments: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)  # times, pos, vel

    @classmethod
    def start(cls, world: World, record: bool = False) -> PieceBatch:
        n = world.size
        piece = world.piece
        position = piece.position.copy()
        rows = np.arange(n)
        return cls(
            position=position,
            velocity=np.array([list(getattr(piece.spec, "velocity", (0, 0, 0)))] * n, dtype=np.float64),
            time=np.zeros(n),
            support=world.support(position[:, :2], position[:, 2], rows, world.piece_radius()),
            contact=np.full(n, "", dtype=object),
            done=np.zeros(n, dtype=bool),
            event=np.full(n, LandingEvent.TIMEOUT.value, dtype=object),
            surface=np.full(n, "", dtype=object),
            striker=np.zeros((n, 3)),
            record=record,
        )

    def land(self, rows: np.ndarray, position: np.ndarray, event: LandingEvent, surface: np.ndarray | str = "") -> None:
        """Mark ``rows`` as landed at ``position``."""
        self.position[rows] = position
        self.done[rows] = True
        self.event[rows] = event.value
        self.surface[rows] = surface

    def add_segment(self, rows: np.ndarray, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Record a stretch of trajectory for ``rows`` (times (R, T), positions and velocities (R, T, 3))."""
        if not self.record:
            return
        n, t = len(self.time), times.shape[1]
        full_t = np.full((n, t), np.nan)
        full_p = np.full((n, t, 3), np.nan)
        full_v = np.full((n, t, 3), np.nan)
        full_t[rows], full_p[rows], full_v[rows] = times, positions, velocities
        self.segments.append((full_t, full_p, full_v))


def first_crossing(height: np.ndarray, floor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index k >= 1 where ``height`` first drops to ``floor`` (both (R, T)) and the fraction between k-1 and k.

    Rows that never cross get k = -1. NaN floors (no surface there) never cross.
    """
    gap = height - floor
    below = (gap <= 0) & ~np.isnan(gap)
    below[:, 0] = False
    k = np.where(below.any(axis=1), below.argmax(axis=1), -1)
    r = np.arange(len(k))
    prev = np.nan_to_num(gap[r, np.maximum(k - 1, 0)], nan=1.0)
    cur = gap[r, np.maximum(k, 0)]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(k > 0, np.clip(prev / (prev - cur), 0.0, 1.0), 0.0)
    frac = np.nan_to_num(frac, nan=1.0)
    return k, frac
