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

from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent
from phyplan.taskfile.scene import place

SURFACE_TYPES = ("plane", "box", "cylinder", "wedge", "goal")
STOPPED = 1e-3  # m/s: a piece this slow is at rest


@dataclass
class Body:
    """One object across the batch: its (latent-applied) spec and, per row, position, yaw, angle and spin."""

    spec: Any
    position: np.ndarray  # (B, 3)
    yaw: np.ndarray  # (B,)
    velocity: np.ndarray  # (B, 3) initial velocity (the file's ``velocity`` or a vx/vy/vz action)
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
                velocity=np.array([p.velocity for p in placed], dtype=np.float64).reshape(len(placed), 3),
                angle=np.array([p.angle for p in placed]),
                spin=np.array([p.spin for p in placed]),
            )
        self.piece = self.bodies[task.spec.piece]
        self.gravity = task.spec.physics.gravity
        self.max_time = task.spec.physics.max_time
        self.landing_surfaces = set(task.spec.scoring.landing_surfaces)
        self.surfaces = [
            n
            for n, b in self.bodies.items()
            if n != task.spec.piece and b.spec.type in SURFACE_TYPES and getattr(b.spec, "collide", True)
        ]

    def of_type(self, kind: str) -> list[str]:
        return [n for n, b in self.bodies.items() if b.spec.type == kind]

    def nearest_pendulum(self, rows: np.ndarray) -> np.ndarray:
        """Per row, the pendulum that meets the piece: of those released (swung out or spinning), the one whose bob
        at the bottom of its swing is nearest the piece (a pendulum left hanging still strikes nothing)."""
        names = self.of_type("pendulum")
        gaps = []
        for name in names:
            b = self.bodies[name]
            bottom = b.position[rows] - np.array([0.0, 0.0, b.spec.length])
            still = (b.angle[rows] == 0) & (b.spin[rows] == 0)
            gaps.append(np.linalg.norm(bottom - self.piece.position[rows], axis=1) + np.where(still, 1e6, 0.0))
        return np.array(names, dtype=object)[np.argmin(np.stack(gaps), axis=0)]

    def friction(self, supports: np.ndarray, kind: str = "friction") -> np.ndarray:
        """Per row, the contact coefficient of the piece on each support as the fine simulator combines them:
        ``kind`` ``friction`` (sliding) is the product of the two bodies' values; ``rolling_friction`` and
        ``spinning_friction`` are one body's resistance times the other's sliding friction, summed both ways."""
        piece = self.piece.spec
        own = np.array([getattr(self.bodies[s].spec, kind, 0.0) for s in supports], dtype=np.float64)
        if kind == "friction":
            return own * piece.friction
        slide = np.array([self.bodies[s].spec.friction for s in supports], dtype=np.float64)
        return own * piece.friction + getattr(piece, kind, 0.0) * slide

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
        from phyplan.taskfile.scene import goal_boxes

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
    striker_body: np.ndarray  # (B,) the striking tool's name ('' if none)
    handed_on: np.ndarray  # (B,) bool: the chain ended with the piece in flight and free flight carried it on
    left: np.ndarray  # (B,) bool: the chain ended with the piece on a surface or wedge no later skill handled
    record: bool = False
    target: str | None = None  # the object the current chain entry names (``{skill: swing, object: pend_y}``)
    segments: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)  # times, pos, vel
    #: (skill, input) -> per-row lowest and highest value the skill was queried at (NaN: not queried)
    span: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    ranges: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)  # the skills' training ranges
    acted: list[np.ndarray] = field(default_factory=list)  # per chain entry, (B,) bool: it moved the piece

    @classmethod
    def start(cls, world: World, record: bool = False) -> PieceBatch:
        n = world.size
        piece = world.piece
        position = piece.position.copy()
        rows = np.arange(n)
        return cls(
            position=position,
            velocity=piece.velocity.copy(),
            time=np.zeros(n),
            support=world.support(position[:, :2], position[:, 2], rows, world.piece_radius()),
            contact=np.full(n, "", dtype=object),
            done=np.zeros(n, dtype=bool),
            event=np.full(n, LandingEvent.TIMEOUT.value, dtype=object),
            surface=np.full(n, "", dtype=object),
            striker=np.zeros((n, 3)),
            striker_body=np.full(n, "", dtype=object),
            handed_on=np.zeros(n, dtype=bool),
            left=np.zeros(n, dtype=bool),
            record=record,
        )

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Each piece's state (numbers, names), for :meth:`changed`."""
        numbers = np.concatenate([self.position, self.velocity, self.striker, self.time[:, None]], axis=1)
        return numbers, np.stack([self.support, self.contact, self.done.astype(str)], axis=1)

    def changed(self, before: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """(B,) True where a piece's state differs from ``before`` (a :meth:`state`)."""
        numbers, names = self.state()
        return (numbers != before[0]).any(axis=1) | (names != before[1]).any(axis=1)

    def query(self, skill: Any, owner: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``skill.predict(x)`` for query rows that belong to batch rows ``owner`` (one per row of ``x``).

        Every query is logged in :attr:`span`; where one lies outside the skill's training range the skill's own
        extrapolation answers it, and :meth:`out_of_range` reports it. Nothing is clamped.
        """
        n = len(self.time)
        for j, name in enumerate(skill.inputs):
            key = (skill.id, name)
            if key not in self.span:
                self.span[key] = (np.full(n, np.nan), np.full(n, np.nan))
                trained = getattr(skill, "trained_ranges", skill.input_ranges)
                if name in trained:
                    a, b = trained[name]
                    self.ranges[key] = (float(a), float(b))
            lo, hi = self.span[key]
            np.fmin.at(lo, owner, x[:, j])
            np.fmax.at(hi, owner, x[:, j])
        return skill.predict(x)

    def out_of_range(self, row: int, tol: float = 1e-6) -> list[dict[str, Any]]:
        """The queries of ``row`` outside a skill's training range: skill, input, value (the farthest), range."""
        out = []
        for (skill, name), (lo, hi) in self.span.items():
            if (skill, name) not in self.ranges or np.isnan(lo[row]):
                continue
            a, b = self.ranges[(skill, name)]
            below, above = a - lo[row], hi[row] - b
            if max(below, above) > tol * max(1.0, abs(a), abs(b)):
                value = float(lo[row]) if below >= above else float(hi[row])
                out.append({"skill": skill, "input": name, "value": value, "range": [a, b]})
        return out

    def land(self, rows: np.ndarray, position: np.ndarray, event: LandingEvent, surface: np.ndarray | str = "") -> None:
        """Mark ``rows`` as landed at ``position``."""
        self.position[rows] = position
        self.done[rows] = True
        self.event[rows] = event.value
        self.surface[rows] = surface

    def add_segment(
        self,
        rows: np.ndarray,
        times: np.ndarray,
        positions: np.ndarray,
        velocities: np.ndarray,
        last: np.ndarray | None = None,
    ) -> None:
        """Record a stretch of trajectory for ``rows`` (times (R, T), positions and velocities (R, T, 3)); with
        ``last`` (R,), each row's stretch ends at that index (an event: the samples after it are dropped)."""
        if not self.record:
            return
        if last is not None:
            keep = np.arange(times.shape[1])[None, :] <= last[:, None]
            times = np.where(keep, times, np.nan)
            positions = np.where(keep[..., None], positions, np.nan)
            velocities = np.where(keep[..., None], velocities, np.nan)
        n, t = len(self.time), times.shape[1]
        full_t = np.full((n, t), np.nan)
        full_p = np.full((n, t, 3), np.nan)
        full_v = np.full((n, t, 3), np.nan)
        full_t[rows], full_p[rows], full_v[rows] = times, positions, velocities
        self.segments.append((full_t, full_p, full_v))


def __getattr__(name: str) -> Any:
    # the motions moved to phyplan.compose.motion (which imports this module); skills written against this one
    # (``from phyplan.compose.world import glide, on_surface``) still find them here
    if name in ("glide", "on_surface", "first_crossing"):
        from phyplan.compose import motion

        return getattr(motion, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
