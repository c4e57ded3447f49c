"""How the task file's friction and restitution become MuJoCo contact parameters.

pybullet combines the two bodies' coefficients by multiplying them (friction μ_a·μ_b, restitution e_a·e_b). MuJoCo would
take the larger friction of the two geoms and has no restitution coefficient at all, so every colliding geom pair is
declared as an explicit ``<pair>`` that carries the product values:

* friction: ``μ_a·μ_b`` for sliding (condim 3: no torsional or rolling friction, as pybullet's are zero);
* restitution: a contact is a spring-damper in MuJoCo (``solref``). The spring is as stiff as the integration step
  allows, ``ω·dt = STIFFNESS`` (ω² = k); its damping ratio ζ sets how much of the normal speed comes back. ζ(e) is read
  off :data:`BOUNCE`, measured by ``python benchmarks/mujoco_contact.py`` (docs/mujoco.md).

Only a bouncing contact needs the short step: an *elastic* pair (restitution above what a critically damped contact
gives anyway, :data:`MIN_RESTITUTION`) gets the spring of :data:`MAX_SUBSTEP`, and the rollout takes substeps
while such a pair is near (see :mod:`.simulator`). An inelastic pair (a puck resting and sliding on a table) is
critically damped with the spring the task step allows, so it is stable at either step.
"""

from __future__ import annotations

import math

import numpy as np

#: the longest MuJoCo step: every task step is split into substeps no longer than this
MAX_SUBSTEP = 1 / 1200
#: how far (m) the rollout looks for a watched pair's distance (its sensors' cutoff): farther than a body at 10 m/s
#: goes in three task steps; a pair found inside its surface after a task step makes that step be redone
LOOKAHEAD = 0.15
#: how fast (m per task step) an inelastic contact may close and stay at the task step (see :func:`gentle`)
SINK = 1e-3
#: b·dt of the most damped contact: more damping per step turns the damping term itself unstable
DAMPING = 0.9
#: b·dt of an inelastic contact's friction (its pull on the slip per task step). MuJoCo's convex contact lets a slip
#: push the bodies apart in proportion to this pull: at 0.5 a puck sliding at 4 m/s on a table (μ 0.45) hops 31 mm;
#: at 0.1 it stays within 2 mm and still stops within 0.3 % of v²/(2μg) (``benchmarks/mujoco_contact.py --hop``)
FRICTION_DAMPING = 0.1
#: the damping ratio of an inelastic contact (ω·dt = DAMPING / (2 ζ) = 0.3)
INELASTIC_ZETA = 1.5
#: ω·dt of the contact spring: stiffer is unstable at this step, softer lets a ball sink further into what it hits
STIFFNESS = 0.45
#: damping ratio ζ -> the restitution a dropped ball measures with it (ω·dt = 0.45 at 1/1200 s, default solimp), from
#: ``python benchmarks/mujoco_contact.py --calibrate``; above ζ = 1 the damping term itself turns unstable
BOUNCE = (
    (0.0, 0.996),
    (0.1, 0.74),
    (0.2, 0.561),
    (0.3, 0.435),
    (0.4, 0.34),
    (0.5, 0.27),
    (0.6, 0.216),
    (0.7, 0.172),
    (0.8, 0.141),
    (0.9, 0.11),
    (1.0, 0.093),
)
#: the lowest restitution MuJoCo reaches at this stiffness: an inelastic contact (e = 0) bounces this much
MIN_RESTITUTION = BOUNCE[-1][1]
_IMPEDANCE = 0.9  # MuJoCo's default solimp dmin: the share of the spring's force a shallow contact gets
_ZETA, _E = (np.array(column[::-1]) for column in zip(*BOUNCE, strict=True))  # e increasing, for interpolation


def substeps(timestep: float) -> int:
    """How many MuJoCo steps make one task step."""
    return max(1, math.ceil(timestep / MAX_SUBSTEP - 1e-9))


def damping_ratio(restitution: float) -> float:
    """The damping ratio that gives ``restitution`` (clipped to what MuJoCo reaches), by :data:`BOUNCE`."""
    return float(np.interp(min(max(restitution, MIN_RESTITUTION), 1.0), _E, _ZETA))


def solref(restitution: float, substep: float) -> tuple[float, float]:
    """MuJoCo's direct ``solref`` (-stiffness, -damping) for a contact of ``restitution`` at step ``substep``."""
    omega = STIFFNESS / substep
    return -omega * omega, -2.0 * damping_ratio(restitution) * omega


def restitution(a: object, b: object) -> float:
    """The restitution of a contact between objects (specs) ``a`` and ``b``: the product, as in pybullet."""
    return getattr(a, "restitution", 0.0) * getattr(b, "restitution", 0.0)


def elastic(a: object, b: object) -> bool:
    """Whether a contact between ``a`` and ``b`` bounces more than an inelastic one: it needs the substep."""
    return restitution(a, b) > MIN_RESTITUTION


def spring(restitution: float, step: float, gravity: float) -> tuple[float, float, float, float, float]:
    """A contact's spring at ``step``: ``solref`` (-k, -b), ``margin``, ``solreffriction`` (-k, -b).

    The margin is the depth at which the spring holds a body at rest against ``gravity`` (MuJoCo's impedance at its
    lowest, 0.9): a body placed touching a surface starts at rest instead of falling into it for a step, and a body
    resting on a surface rests at the same place whichever step its springs are for. Friction constrains velocity
    alone (only its damping acts): it pulls the slip toward zero by half each step."""
    k, b = solref(restitution, step)
    return k, b, (1 - _IMPEDANCE) / _IMPEDANCE * gravity / -k, k, -0.5 / step


def gentle(step: float) -> float:
    """The fastest (m/s) an inelastic contact may close and stay at the task ``step``: :data:`SINK` per step."""
    return SINK / step


def resting(step: float, gravity: float) -> tuple[float, float, float, float, float]:
    """An inelastic contact's spring (every pair's, while the rollout takes task steps): as much damping as the step
    allows (b·dt = :data:`DAMPING`), overdamped (ζ = :data:`INELASTIC_ZETA`), so that it neither bounces nor sinks
    (``python benchmarks/mujoco_contact.py --inelastic``: e ≤ 0.022, sink ≤ 0.25 mm at 1 m/s), in the same
    ``spring`` form (solref, margin, solreffriction)."""
    omega = DAMPING / (2 * INELASTIC_ZETA * step)
    k = -omega * omega
    return k, -DAMPING / step, (1 - _IMPEDANCE) / _IMPEDANCE * gravity / -k, k, -FRICTION_DAMPING / step


def pair_attributes(
    a: object, b: object, substep: float, step: float | None = None, gravity: float = 9.8
) -> dict[str, str]:
    """The ``<pair>`` attributes for a contact between objects (specs) ``a`` and ``b``, for the substep.

    An elastic pair's spring is tied to ``substep``; an inelastic one's to ``step`` (the task step, default
    ``substep``), critically damped, so that it is stable at both steps (see :func:`spring`)."""
    fa, fb = getattr(a, "friction", 0.0), getattr(b, "friction", 0.0)
    mu = fa * fb
    # rolling and spinning resistance (m) combine as in pybullet: one body's value times the other's friction,
    # summed both ways; MuJoCo only solves them with the larger contact dimensions, which a pair takes if it has any
    roll = getattr(a, "rolling_friction", 0.0) * fb + getattr(b, "rolling_friction", 0.0) * fa
    spin = getattr(a, "spinning_friction", 0.0) * fb + getattr(b, "spinning_friction", 0.0) * fa
    e = restitution(a, b)
    k, d, margin, kf, df = spring(e, substep, gravity) if elastic(a, b) or step is None else resting(step, gravity)
    return {
        "margin": repr(margin),
        "condim": "6" if roll else ("4" if spin else "3"),
        "friction": f"{mu!r} {mu!r} {spin!r} {roll!r} {roll!r}" if roll or spin else f"{mu!r} {mu!r} 0 0 0",
        "solref": f"{k!r} {d!r}",
        "solreffriction": f"{kf!r} {df!r}",
    }
