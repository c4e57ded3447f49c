"""How skills compose: the scene's geometry for a batch of actions, and the state of a batch of pieces.

A coarse simulator runs a task's skill chain by calling each skill's :meth:`phyplan.core.Skill.compose` in turn
on a :class:`PieceBatch`: every skill moves the pieces it applies to and marks those that landed. Geometry comes
from the task spec through :class:`World` (one builder per object type, none per task), so a new task that uses
these skills needs no Python. The primitives of a time skill's motion (:func:`sweep` over its time grid to the
:func:`first_crossing`, the state :func:`at_event`) and the surface motion :func:`glide` live here too; the other
motions are in :mod:`phyplan.compose.motion`, which re-exports these.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent
from phyplan.taskfile.scene import PlacedRows, place_rows, spec_attr

SURFACE_TYPES = ("plane", "box", "cylinder", "wedge", "goal")
STOPPED = 1e-3  # m/s: a piece this slow is at rest
#: how far past a support's edge :func:`glide` looks for the next support, in the piece's reach
GAPS = np.array([0.05, 0.25, 0.5, 0.75, 1.0])
#: a flat piece that tilts less than TIP_ANGLE (rad) while its centre, moving at TIP_SPEED (m/s), crosses its own
#: reach past an edge does not tip over it: it slides on until its whole footprint is off (see World.overhang)
TIP_ANGLE, TIP_SPEED = 0.05, 0.1

#: one object across the batch: its (latent-applied) spec and, per row, position, yaw, velocity, angle and spin
Body = PlacedRows


class World:
    """The scene of one context for a batch of actions: where everything is, and geometric queries on it."""

    def __init__(self, task: Task, context: Context, actions: np.ndarray):
        self.task = task
        self.size = len(actions)
        self.bodies: dict[str, Body] = place_rows(task, context, actions, need_latents=False)
        self.piece = self.bodies[task.spec.piece]
        self.gravity = task.spec.physics.gravity
        self.max_time = task.spec.physics.max_time
        self.landing_surfaces = set(task.spec.scoring.landing_surfaces)
        self.surfaces = [
            n
            for n, b in self.bodies.items()
            if n != task.spec.piece and b.spec.type in SURFACE_TYPES and spec_attr(b.spec, "collide", True)
        ]
        self._trig: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.overhang = self._overhang()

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
        own = np.array([spec_attr(self.bodies[s].spec, kind, 0.0) for s in supports], dtype=np.float64)
        if kind == "friction":
            return own * piece.friction
        slide = np.array([self.bodies[s].spec.friction for s in supports], dtype=np.float64)
        return own * piece.friction + spec_attr(piece, kind, 0.0) * slide

    def piece_radius(self) -> float:
        """Distance from the piece's centre to its bottom."""
        s = self.piece.spec
        return float(s.radius if s.type == "sphere" else s.height / 2 if s.type == "cylinder" else s.size[2] / 2)

    def piece_reach(self) -> float:
        """Horizontal distance from the piece's centre to its edge."""
        s = self.piece.spec
        return float(s.radius if s.type in ("sphere", "cylinder") else min(s.size[:2]) / 2)

    def _overhang(self) -> float:
        """How far past a support's edge the piece's centre goes before the piece leaves it (m).

        A ball rolls off once its centre is past the edge (0). A flat piece (cylinder, box) tips over the edge the
        same way unless its inertia about a horizontal axis keeps it level: under gravity's torque about the edge,
        m g d at overhang d = v t, its tilt when its centre has crossed its own reach R is m g R³ / (6 I v²). Where
        that stays under ``TIP_ANGLE`` at ``TIP_SPEED``, the piece stays level and supported until its whole
        footprint is off (R): a task file that sets a large ``inertia`` to keep a puck from tipping gets this.
        """
        s = self.piece.spec
        if s.type not in ("cylinder", "box") or not s.mass:
            return 0.0
        reach = self.piece_reach()
        if s.inertia is not None:
            level = min(s.inertia[0], s.inertia[1])
        elif s.type == "cylinder":
            level = s.mass * (3 * s.radius**2 + s.height**2) / 12
        else:
            level = s.mass * min(s.size[0] ** 2, s.size[1] ** 2) / 12 + s.mass * s.size[2] ** 2 / 12
        tilt = s.mass * self.gravity * reach**3 / (6 * level * TIP_SPEED**2)
        return reach if tilt < TIP_ANGLE else 0.0

    def _turn(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Cosine and sine of the object's yaw per row (B,), computed once per world."""
        if name not in self._trig:
            yaw = self.bodies[name].yaw
            self._trig[name] = (np.cos(yaw), np.sin(yaw))
        return self._trig[name]

    def _local_xy(self, name: str, xy: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The two coordinates (R, ...) of points ``xy`` (R, ..., 2) in the object's own frame."""
        b = self.bodies[name]
        cos, sin = self._turn(name)
        shape = (-1,) + (1,) * (xy.ndim - 2)
        c, s = cos[rows].reshape(shape), sin[rows].reshape(shape)
        at = b.position[rows]
        dx, dy = xy[..., 0] - at[:, 0].reshape(shape), xy[..., 1] - at[:, 1].reshape(shape)
        return c * dx + s * dy, -s * dx + c * dy

    def _local(self, name: str, xy: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Points (R, ..., 2) in the object's own frame."""
        return np.stack(self._local_xy(name, xy, rows), axis=-1)

    def contact_height(
        self, name: str, xy: np.ndarray, rows: np.ndarray, radius: float, margin: float = 0.0
    ) -> np.ndarray:
        """Height of the piece's centre when it touches the object's top at ``xy`` (NaN off the footprint, a box's
        or a cylinder's grown by ``margin``: a piece that overhangs the edge by that much still rests on it)."""
        b = self.bodies[name]
        spec, kind = b.spec, b.spec.type
        shape = (-1,) + (1,) * (xy.ndim - 2)
        base = b.position[rows, 2].reshape(shape)
        if kind == "plane":
            return np.broadcast_to(base + radius, xy.shape[:-1]).copy()
        lx, ly = self._local_xy(name, xy, rows)
        if kind == "cylinder":
            inside = np.hypot(lx, ly) <= spec.radius + margin
            top = base + spec.height / 2
        else:
            hx, hy = (spec.size[0] / 2, spec.size[1] / 2)
            if kind == "box" and margin > 0:
                inside = np.hypot(np.maximum(np.abs(lx) - hx, 0.0), np.maximum(np.abs(ly) - hy, 0.0)) <= margin
            else:
                inside = (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
            if kind == "box":
                top = base + spec.size[2] / 2
            elif kind == "goal":
                top = base + spec.thickness
                if spec.wall_height > 0:  # its walls: a piece that clips one touches the goal there
                    floor = np.where(inside, top + radius, np.nan)
                    return np.fmax(floor, self._rim_height(spec, lx, ly, base, radius))
            else:  # wedge: the incline rises toward +y from the base
                top = base + (ly + hy) * math.tan(spec.incline) + radius / math.cos(spec.incline) - radius
        return np.where(inside, top + radius, np.nan)

    @staticmethod
    def _rim_height(spec: Any, lx: np.ndarray, ly: np.ndarray, base: np.ndarray, radius: float) -> np.ndarray:
        """Height of a round piece's centre when it touches the top edge of a goal's walls (NaN beyond reach):
        the walls (``goal_boxes``) fill the band between the footprint's edge and ``wall`` inside it."""
        from phyplan.taskfile.scene import goal_boxes

        (_, (hx, hy, _)), (_, (_, hw, _)) = goal_boxes(spec.size, spec.thickness, spec.wall_height)[:2]
        ax, ay = np.abs(lx), np.abs(ly)
        outside = np.hypot(np.maximum(ax - hx, 0.0), np.maximum(ay - hy, 0.0))
        inner = np.minimum(hx - 2 * hw - ax, hy - 2 * hw - ay)  # > 0 inside the walls
        gap = np.where(inner > 0, inner, outside)  # horizontal distance from the centre to the nearest wall top
        top = base + spec.thickness + spec.wall_height
        with np.errstate(invalid="ignore"):
            return np.where(gap <= radius, top + np.sqrt(np.maximum(radius * radius - gap * gap, 0.0)), np.nan)

    def support(
        self, xy: np.ndarray, z: np.ndarray, rows: np.ndarray, radius: float, tol: float = 5e-3, margin: float = 0.0
    ) -> np.ndarray:
        """The flat object each piece rests on (its centre ``radius`` above the top, within ``margin`` of its
        footprint), or '' (object array): at one point per row (``xy`` (R, 2), ``z`` (R,)) or at several (``xy``
        (R, ..., 2), ``z`` (R, ...))."""
        one = xy.ndim == 2
        points, heights = (xy[:, None, :], z[:, None]) if one else (xy, z)
        out = np.full(points.shape[:-1], "", dtype=object)
        free = np.ones(points.shape[:-1], dtype=bool)
        for name in self.surfaces:
            if self.bodies[name].spec.type == "wedge":
                continue
            hit = free & (np.abs(self.contact_height(name, points, rows, radius, margin) - heights) < tol)
            out[hit] = name
            free &= ~hit
        return out[:, 0] if one else out

    def first_contact(
        self, pos: np.ndarray, rows: np.ndarray, radius: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where each row's stretch of flight ``pos`` (R, T, 3) first comes down on a surface: the sample index k and
        fraction (as :func:`first_crossing`) and the surface; k = -1, 0 and '' where it meets none. Of surfaces met
        at the same point, the first of :attr:`surfaces`."""
        n, m = pos.shape[:2]
        k, f = np.full((1, n), -1), np.zeros((1, n))
        if self.surfaces:
            floors = np.stack([self.contact_height(name, pos[..., :2], rows, radius) for name in self.surfaces])
            heights = np.broadcast_to(pos[..., 2], floors.shape).reshape(-1, m)
            k, f = (a.reshape(len(self.surfaces), n) for a in first_crossing(heights, floors.reshape(-1, m)))
        first = np.argmin(np.where(k > 0, k + f, np.inf), axis=0)
        r = np.arange(n)
        met = k[first, r] > 0
        names = np.array(["", *self.surfaces], dtype=object)[np.where(met, first + 1, 0)]
        return np.where(met, k[first, r], -1), np.where(met, f[first, r], 0.0), names

    def exit_distance(
        self, name: str, xy: np.ndarray, heading: np.ndarray, rows: np.ndarray, margin: float = 0.0
    ) -> np.ndarray:
        """Distance along ``heading`` (unit, (R, 2)) from ``xy`` to the edge of the object's footprint, grown by
        ``margin`` (a box's: a rectangle with rounded corners)."""
        b = self.bodies[name]
        spec = b.spec
        if spec.type == "plane":
            return np.full(len(rows), np.inf)
        p = self._local(name, xy[:, None, :], rows)[:, 0]
        cos, sin = self._turn(name)
        c, s = cos[rows], sin[rows]
        h = np.stack([c * heading[:, 0] + s * heading[:, 1], -s * heading[:, 0] + c * heading[:, 1]], axis=1)
        if spec.type == "cylinder":
            bq = (p * h).sum(axis=1)
            cq = (p * p).sum(axis=1) - (spec.radius + margin) ** 2
            return -bq + np.sqrt(np.maximum(bq * bq - cq, 0.0))
        half = np.array([spec.size[0] / 2, spec.size[1] / 2])
        if margin <= 0 or spec.type != "box":
            return np.maximum(_slabs(p, h, half)[1].min(axis=1), 0.0)
        # the grown footprint is convex, the union of two stretched rectangles and four corner circles: a ray from
        # inside it leaves it where it leaves the last of them it passes through
        hx, hy = half
        exits = [_box_exit(p, h, np.array([hx + margin, hy])), _box_exit(p, h, np.array([hx, hy + margin]))]
        exits += [_circle_exit(p - np.array([cx, cy]), h, margin) for cx in (-hx, hx) for cy in (-hy, hy)]
        return np.maximum(np.nan_to_num(np.fmax.reduce(exits), nan=0.0), 0.0)


def _circle_exit(p: np.ndarray, h: np.ndarray, radius: float) -> np.ndarray:
    """Where rays from ``p`` along unit ``h`` (R, 2) leave a circle of ``radius`` round the origin (NaN: missed)."""
    b = (p * h).sum(axis=1)
    disc = b * b - ((p * p).sum(axis=1) - radius**2)
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, -b + np.sqrt(np.maximum(disc, 0.0)), np.nan)


def _slabs(p: np.ndarray, h: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per axis (R, 2), where rays from ``p`` along unit ``h`` enter and leave the slab |x| <= half."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_out = np.where(h > 0, (half - p) / h, np.where(h < 0, (-half - p) / h, np.inf))
        t_in = np.where(h > 0, (-half - p) / h, np.where(h < 0, (half - p) / h, -np.inf))
    return t_in, t_out


def _box_exit(p: np.ndarray, h: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Where rays from ``p`` along unit ``h`` (R, 2) leave the rectangle |x| <= half (NaN: they miss it)."""
    t_in, t_out = _slabs(p, h, half)
    missed = ((h == 0) & (np.abs(p) > half)).any(axis=1)  # parallel to a side, outside it
    out, into = t_out.min(axis=1), t_in.max(axis=1)
    return np.where((into <= out) & ~missed, out, np.nan)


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
        """Mark ``rows`` as landed at ``position`` (at rest: not moving)."""
        self.position[rows] = position
        if event is LandingEvent.REST:
            self.velocity[rows] = 0.0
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


Inputs = Mapping[str, np.ndarray]


def sweep(skill: Any, batch: PieceBatch, rows: np.ndarray, given: Inputs, t: np.ndarray) -> np.ndarray:
    """The skill's outputs (R, T, n_out) for each of ``rows`` at every time of ``t``: its time input runs over
    ``t``, every other input is the row's value in ``given`` (by input name, (R,) each). Queries are logged."""
    n, m = len(rows), len(t)
    x = np.stack([np.tile(t, n) if k == skill.time_input else np.repeat(given[k], m) for k in skill.inputs], axis=1)
    return batch.query(skill, np.repeat(rows, m), x).reshape(n, m, len(skill.outputs))


def time_grid(skill: Any, grid: int) -> np.ndarray:
    """``grid`` times across the skill's time input's range."""
    lo, hi = skill.input_ranges[skill.time_input]
    return np.linspace(lo, hi, grid)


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


def at_event(values: np.ndarray, k: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Per row, ``values`` (R, T, ...) at its event, ``frac`` of the way from sample k-1 to k (rows with k > 0),
    else its last sample."""
    r, kk = np.arange(len(k)), np.maximum(k, 1)
    shape = (-1,) + (1,) * (values.ndim - 2)
    f, met = frac.reshape(shape), (k > 0).reshape(shape)
    return np.where(met, values[r, kk - 1] + f * (values[r, kk] - values[r, kk - 1]), values[r, -1])


def event_time(t: np.ndarray, k: np.ndarray, frac: np.ndarray, otherwise: np.ndarray | float) -> np.ndarray:
    """Per row, the time on the evenly spaced grid ``t`` of its event (k > 0, as :func:`at_event`), else
    ``otherwise``."""
    kk = np.maximum(k, 1)
    return np.where(k > 0, t[kk - 1] + frac * (t[1] - t[0]), otherwise)


def on_surface(batch: PieceBatch, rows: np.ndarray) -> np.ndarray:
    """The rows whose piece rests or moves on a support, on the one the chain entry names if it names one (pieces
    on another are left for the chain's end)."""
    active = rows[batch.support[rows] != ""]
    if batch.target:
        active = active[batch.support[active] == batch.target]
    return active


def glide(
    skill: Any,
    world: World,
    batch: PieceBatch,
    active: np.ndarray,
    inputs: Callable[[np.ndarray, np.ndarray], Inputs],
    *,
    grid: int = 65,
    distance: str = "s",
    speed: str = "v",
) -> None:
    """Move the pieces ``active`` along their heading through a surface skill (slide, roll, ...) until they rest,
    leave the last support's edge (in flight, for the next skill), or run out of time.

    The skill maps its time input and the per-row values ``inputs(v0, supports)`` returns (by input name; ``v0``
    is each piece's horizontal speed, ``supports`` the names of the objects under it) to the ``distance`` it
    covered and its ``speed``, over ``grid`` times across its time input's range. A piece that crosses onto
    another support of the same height goes on there (its next stretch asks ``inputs`` again), each stretch is
    recorded as a segment, and the batch's time advances. Under gravity g' = scale·g (scale = the world's over the
    skill's), a motion is the trained one at time scale·t with its distances / scale, so real times are t / scale.
    """
    t = time_grid(skill, grid)
    scale = world.gravity / skill.gravity
    col_s, col_v = skill.outputs.index(distance), skill.outputs.index(speed)
    radius = world.piece_radius()
    reach = world.piece_reach()
    m = len(t)
    for _ in range(8 + int(np.ceil(world.max_time * scale / t[-1]))):  # hand-overs between supports
        if len(active) == 0:
            break
        v = batch.velocity[active]
        v0 = np.linalg.norm(v[:, :2], axis=1)
        slow = v0 < STOPPED
        if slow.any():  # at rest where it is
            batch.land(active[slow], batch.position[active[slow]], LandingEvent.REST)
            active, v, v0 = active[~slow], v[~slow], v0[~slow]
        if len(active) == 0:
            break
        heading = v[:, :2] / v0[:, None]
        p = batch.position[active]
        edge = np.empty(len(active))
        for support in set(batch.support[active]):  # one vectorised query per support
            on = batch.support[active] == support
            edge[on] = world.exit_distance(support, p[on, :2], heading[on], active[on], world.overhang)
        n = len(active)
        y = sweep(skill, batch, active, inputs(v0, batch.support[active]), t)
        s, v_t = y[..., col_s] / scale, y[..., col_v]
        crosses = (s >= edge[:, None]) & (np.arange(m)[None, :] > 0)
        k = np.where(crosses.any(axis=1), crosses.argmax(axis=1), -1)
        r = np.arange(n)
        kk = np.maximum(k, 1)
        frac = np.where(k > 0, (edge - s[r, kk - 1]) / np.maximum(s[r, kk] - s[r, kk - 1], 1e-12), 1.0)
        dist = np.where(k > 0, edge, s[:, -1])
        v_end = np.where(k > 0, at_event(v_t, k, frac), 0.0)
        rest = v_t <= STOPPED
        t_end = event_time(t, k, frac, np.where(rest.any(axis=1), t[rest.argmax(axis=1)], t[-1])) / scale
        if batch.record:
            along = np.minimum(s, dist[:, None])
            seg = np.concatenate(
                [p[:, None, :2] + along[..., None] * heading[:, None, :], np.broadcast_to(p[:, None, 2:], (n, m, 1))],
                axis=2,
            )
            seg_v = np.concatenate([v_t[..., None] * heading[:, None, :], np.zeros((n, m, 1))], axis=2)
            batch.add_segment(active, batch.time[active, None] + t / scale, seg, seg_v, last=np.where(k > 0, kk, m - 1))
        end = p.copy()
        end[:, :2] += dist[:, None] * heading
        batch.time[active] += t_end
        stopped = (k < 0) & (v_t[:, -1] < STOPPED)
        still = (k < 0) & ~stopped  # slid past the skill's time range: the next piece starts here, same support
        batch.land(active[stopped], end[stopped], LandingEvent.REST)
        batch.position[active[still]] = end[still]
        batch.velocity[active[still]] = np.concatenate(
            [v_t[still, -1:] * heading[still], np.zeros((int(still.sum()), 1))], axis=1
        )
        stopped |= still
        moving = active[~stopped]
        batch.position[moving] = end[~stopped]
        batch.velocity[moving] = np.concatenate(
            [v_end[~stopped, None] * heading[~stopped], np.zeros((len(moving), 1))], axis=1
        )
        # onto another support of the same height just past the edge, or off into the air; a piece bridges a gap
        # narrower than itself
        current = batch.support[moving]
        look = end[~stopped]
        ahead = look[:, None, :2] + (GAPS * reach)[None, :, None] * heading[~stopped][:, None, :]
        found = world.support(
            ahead, np.broadcast_to(look[:, 2:], ahead.shape[:2]), moving, radius, margin=world.overhang
        )
        nxt = np.full(len(moving), "", dtype=object)
        for j in range(len(GAPS)):
            nxt = np.where((nxt == "") & (found[:, j] != current), found[:, j], nxt)
        batch.support[moving] = nxt
        active = np.concatenate([active[still], moving[nxt != ""]])
