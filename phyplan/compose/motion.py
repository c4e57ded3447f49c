"""The common motions a skill's ``compose()`` is made of, so that a skill chains in a few lines.

A time skill (an ODE in its ``time_input``) is queried over a grid of times across that input's range
(:func:`sweep`) until an event (:func:`first_crossing`: a surface, an edge, the bottom of a swing); its state there
(:func:`at_event`, :func:`event_time`) starts the next stretch when the grid ends first, since these motions do not
depend on the time origin. The motions built from them:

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
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np

from phyplan.compose.world import STOPPED, PieceBatch, World
from phyplan.core.errors import SimulationError
from phyplan.core.types import LandingEvent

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


def groups(keys: np.ndarray, rows: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
    """(name, the rows whose key it is) for each distinct key (an object's name), in order of first appearance."""
    for name in dict.fromkeys(keys):
        yield name, rows[keys == name]


def on_surface(batch: PieceBatch, rows: np.ndarray) -> np.ndarray:
    """The rows whose piece rests or moves on a support, on the one the chain entry names if it names one (pieces
    on another are left for the chain's end)."""
    active = rows[batch.support[rows] != ""]
    if batch.target:
        active = active[batch.support[active] == batch.target]
    return active


def on_contact(world: World, batch: PieceBatch, rows: np.ndarray, kind: str) -> np.ndarray:
    """The rows whose piece just struck an object of type ``kind`` (the previous flight ended on it), the one the
    chain entry names if it names one (pieces that met another are left for the chain's end)."""
    rows = rows[[c != "" and world.bodies[c].spec.type == kind for c in batch.contact[rows]]]
    if batch.target:
        rows = rows[batch.contact[rows] == batch.target]
    return rows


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
            edge[on] = world.exit_distance(support, p[on, :2], heading[on], active[on])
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
        # onto another support of the same height just past the edge, or off into the air
        current = batch.support[moving].copy()
        nxt = np.full(len(moving), "", dtype=object)
        for gap in (0.05, 0.25, 0.5, 0.75, 1.0):  # a piece bridges a gap narrower than itself
            look = end[~stopped].copy()
            look[:, :2] += gap * reach * heading[~stopped]
            found = world.support(look[:, :2], look[:, 2], moving, radius)
            nxt = np.where((nxt == "") & (found != current), found, nxt)
        batch.support[moving] = nxt
        active = np.concatenate([active[still], moving[nxt != ""]])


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
        d = world.exit_distance(support, p[on, :2], heading[on], rows[on])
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
        n = len(go)
        y = sweep(skill, batch, rows[go], inputs(speed[go], vz[go]), tau)
        along, up = y[..., dh : dh + 1] / scale, y[..., dz : dz + 1] / scale
        pos = np.concatenate([p[go, None, :2] + along * heading[go, None, :], p[go, None, 2:] + up], axis=2)
        vel = np.concatenate([y[..., vh : vh + 1] * heading[go, None, :], y[..., vz_ : vz_ + 1]], axis=2)
        best_k, best_f = np.full(n, -1), np.zeros(n)
        best_obj = np.full(n, "", dtype=object)
        for name in world.surfaces:
            k, f = first_crossing(pos[..., 2], world.contact_height(name, pos[..., :2], rows[go], radius))
            sooner = (k > 0) & ((best_k < 0) | (k + f < best_k + best_f))
            best_k[sooner], best_f[sooner], best_obj[sooner] = k[sooner], f[sooner], name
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
