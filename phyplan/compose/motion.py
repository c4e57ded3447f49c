"""The common motions a skill's ``compose()`` is made of, so that a skill chains in a few lines.

A time skill (an ODE in its ``time_input``) is queried over a grid of times across that input's range
(:func:`sweep`) until an event (:func:`first_crossing`: a surface, an edge, the bottom of a swing); its state there
(:func:`at_event`, :func:`event_time`) starts the next stretch when the grid ends first, since these motions do not
depend on the time origin. These primitives, :func:`glide` and :func:`on_surface` are defined beside
:class:`~phyplan.compose.world.World` (skills written against ``phyplan.compose.world`` find them there) and are
re-exported here, so that every motion imports from this module. The motions built from them:

* :func:`glide`: along a surface (slide, roll) until the piece rests, leaves the last support's edge or runs out of
  time; :func:`on_surface` picks the pieces on a support.
* :func:`fly`: through the air (throw) until the piece meets a surface, then :func:`meet`: it lands, strikes a wedge
  (for a bounce) or comes down on a ledge (for a slide).
* :func:`swing_to_bottom`: a pendulum from its release to the bottom of its swing, where its bob strikes the piece
  (for a hit).
* instantaneous skills (hit, bounce) set a velocity per object the piece met: :func:`on_contact` picks the pieces
  that struck an object of a type, :func:`groups` splits rows by the object.

Every stretch is recorded as a trajectory segment and the batch's time advances. Gravity reaches each skill by
rescaling time: under g' = scale·g a flight or a slide is the trained one at time scale·t with its distances
divided by scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from phyplan.compose.world import (
    Inputs,
    PieceBatch,
    World,
    at_event,
    event_time,
    first_crossing,
    glide,
    on_surface,
    sweep,
    time_grid,
)
from phyplan.core.errors import SimulationError
from phyplan.core.types import LandingEvent

__all__ = [
    "at_event",
    "event_time",
    "first_crossing",
    "fly",
    "glide",
    "groups",
    "meet",
    "on_contact",
    "on_surface",
    "strikes",
    "sweep",
    "swing_to_bottom",
    "time_grid",
]


def groups(keys: np.ndarray, rows: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
    """(name, the rows whose key it is) for each distinct key (an object's name), in order of first appearance."""
    for name in dict.fromkeys(keys):
        yield name, rows[keys == name]


def on_contact(world: World, batch: PieceBatch, rows: np.ndarray, kind: str) -> np.ndarray:
    """The rows whose piece just struck an object of type ``kind`` (the previous flight ended on it), the one the
    chain entry names if it names one (pieces that met another are left for the chain's end)."""
    rows = rows[[c != "" and world.bodies[c].spec.type == kind for c in batch.contact[rows]]]
    if batch.target:
        rows = rows[batch.contact[rows] == batch.target]
    return rows


def fly(
    skill: Any,
    world: World,
    batch: PieceBatch,
    rows: np.ndarray,
    inputs: Callable[[np.ndarray, np.ndarray], Inputs],
    *,
    grid: int = 65,
    outputs: tuple[str, str, str, str] = ("dh", "dz", "vh", "vz"),
) -> None:
    """Move the pieces ``rows`` through the air along their heading through a flight skill until each meets a
    surface (:func:`meet`) or the world's time runs out (a TIMEOUT landing where it is).

    The skill maps its time input and the per-row values ``inputs(vh, vz)`` returns (by input name; the piece's
    horizontal speed and vertical velocity) to the horizontal and vertical displacements and velocities
    ``outputs`` names, over ``grid`` times across its time input's range. A piece that starts on a support with a
    horizontal velocity first glides to the support's edge. A flight longer than the time range is chained
    piecewise from the state at its end.
    """
    radius = world.piece_radius()
    p, v = batch.position[rows].copy(), batch.velocity[rows].copy()
    speed = np.linalg.norm(v[:, :2], axis=1)
    heading = np.where(speed[:, None] > 1e-9, v[:, :2] / np.maximum(speed, 1e-9)[:, None], 0.0)
    for support in set(batch.support[rows]) - {""}:
        on = (batch.support[rows] == support) & (speed > 1e-9) & (v[:, 2] <= 1e-9)
        d = world.exit_distance(support, p[on, :2], heading[on], rows[on], world.overhang)
        p[on, :2] += heading[on] * d[:, None]
        batch.time[rows[on]] += d / speed[on]
    batch.support[rows] = ""
    batch.contact[rows] = ""
    scale = world.gravity / skill.gravity
    tau = time_grid(skill, grid)
    t = tau / scale
    dh, dz, vh, vz_ = (skill.outputs.index(name) for name in outputs)
    vz = v[:, 2].copy()
    go = np.arange(len(rows))
    while len(go):
        y = sweep(skill, batch, rows[go], inputs(speed[go], vz[go]), tau)
        along, up = y[..., dh : dh + 1] / scale, y[..., dz : dz + 1] / scale
        pos = np.concatenate([p[go, None, :2] + along * heading[go, None, :], p[go, None, 2:] + up], axis=2)
        vel = np.concatenate([y[..., vh : vh + 1] * heading[go, None, :], y[..., vz_ : vz_ + 1]], axis=2)
        best_k, best_f, best_obj = world.first_contact(pos, rows[go], radius)
        met = best_k > 0
        at, v_at = at_event(pos, best_k, best_f), at_event(vel, best_k, best_f)
        batch.add_segment(rows[go], batch.time[rows[go], None] + t, pos, vel, last=np.where(met, best_k, len(t) - 1))
        batch.time[rows[go]] += event_time(t, best_k, best_f, t[-1])
        batch.position[rows[go]], batch.velocity[rows[go]] = at, v_at
        late = ~met & (batch.time[rows[go]] >= world.max_time)
        if late.any():
            batch.land(rows[go[late]], at[late], LandingEvent.TIMEOUT)
        meet(world, batch, rows[go[met]], best_obj[met])
        on = ~met & ~late  # still in flight: the next piece of the flight starts where this one ended
        p[go[on]], speed[go[on]], vz[go[on]] = at[on], np.linalg.norm(v_at[on, :2], axis=1), v_at[on, 2]
        go = go[on]


def meet(world: World, batch: PieceBatch, rows: np.ndarray, objects: np.ndarray) -> None:
    """The pieces in ``rows`` reached ``objects``: a landing surface ends the rollout, a wedge becomes the piece's
    ``contact`` (for a bounce), any other surface its support (for a slide; vertical velocity dropped)."""
    for name, on in groups(objects, rows):
        if world.bodies[name].spec.type == "wedge":
            batch.contact[on] = name
        elif name in world.landing_surfaces:
            batch.land(on, batch.position[on], LandingEvent.CONTACT, name)
        else:  # a ledge or table: it carries on from there along the surface (slide), or rests on it
            batch.support[on] = name
            batch.velocity[on, 2] = 0.0


def swing_to_bottom(
    skill: Any,
    world: World,
    batch: PieceBatch,
    rows: np.ndarray,
    inputs: Callable[[np.ndarray, np.ndarray, Any], Inputs],
    *,
    grid: int = 41,
    angle: str = "theta",
    rate: str = "omega",
) -> None:
    """A pendulum swings from its release to the bottom of its swing, where its bob strikes the piece: the bob's
    velocity there becomes the batch's ``striker`` (for a hit) and the swing's duration passes.

    The pendulum is the one the chain entry names, else, per row, :meth:`World.nearest_pendulum`. The skill maps its
    time input and ``inputs(theta, omega, spec)`` (by input name, per row: the angle and angular velocity the swing
    starts from, and the pendulum's spec) to the ``angle`` and angular ``rate``, over ``grid`` times across its time
    input's range. A swing longer than that range is chained piecewise from the state at its end. Under gravity
    g' = s²·g (s² the world's over the skill's) the swing is the trained one at time s·t with angular velocities
    divided by s.
    """
    if not world.of_type("pendulum"):
        raise SimulationError(f"skill {skill.id!r} needs a pendulum in the scene")
    which = np.full(len(rows), batch.target, dtype=object) if batch.target else world.nearest_pendulum(rows)
    s = math.sqrt(world.gravity / skill.gravity)
    t = time_grid(skill, grid)
    col_a, col_w = skill.outputs.index(angle), skill.outputs.index(rate)
    for name, on in groups(which, rows):
        body = world.bodies[name]
        theta, omega = body.angle[on].astype(np.float64), body.spin[on].astype(np.float64) / s
        side = np.where(theta > 0, 1.0, np.where(theta < 0, -1.0, 0.0))
        hit_omega = np.where(side == 0, omega, np.nan)  # released at the bottom: it strikes at once
        elapsed = np.zeros(len(on))
        for _ in range(int(np.ceil(world.max_time * s / t[-1]))):
            go = np.nonzero(np.isnan(hit_omega))[0]
            if len(go) == 0:
                break
            y = sweep(skill, batch, on[go], inputs(theta[go], omega[go], body.spec), t)
            k, frac = first_crossing(y[..., col_a] * side[go, None], np.zeros(y.shape[:2]))
            reached = k > 0
            hit_omega[go[reached]] = at_event(y[..., col_w], k, frac)[reached]
            elapsed[go] += event_time(t, k, frac, t[-1]) / s
            theta[go], omega[go] = y[:, -1, col_a], y[:, -1, col_w]  # rows that go on start from here
        reached = ~np.isnan(hit_omega)
        heading = np.stack([np.cos(body.yaw[on]), np.sin(body.yaw[on]), np.zeros(len(on))], axis=1)
        speed = body.spec.length * np.nan_to_num(hit_omega) * s
        batch.striker[on] = np.where(reached[:, None], speed[:, None] * heading, 0.0)
        batch.striker_body[on] = name
        batch.time[on] += elapsed


def strikes(
    skill: Any, world: World, batch: PieceBatch, rows: np.ndarray
) -> Iterator[tuple[Any, np.ndarray, np.ndarray, np.ndarray]]:
    """Per striking tool (the batch's ``striker_body``, from a skill before, e.g. a swing): its spec, its rows, and
    per row the speed (R,) and direction (R, 3) it strikes the piece with (zero where it does not move)."""
    if not (batch.striker_body[rows] != "").all():
        raise SimulationError(f"skill {skill.id!r} needs a striking tool before it in the chain (e.g. swing)")
    for name, on in groups(batch.striker_body[rows], rows):
        strike = batch.striker[on]
        u = np.linalg.norm(strike, axis=1)
        yield world.bodies[name].spec, on, u, np.where(u[:, None] > 1e-9, strike / np.maximum(u, 1e-9)[:, None], 0.0)
