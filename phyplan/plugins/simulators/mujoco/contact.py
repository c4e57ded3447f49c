"""How the task file's friction and restitution become MuJoCo contact parameters.

pybullet combines the two bodies' coefficients by multiplying them (friction μ_a·μ_b, restitution e_a·e_b). MuJoCo would
take the larger friction of the two geoms and has no restitution coefficient at all, so every colliding geom pair is
declared as an explicit ``<pair>`` that carries the product values:

* friction: ``μ_a·μ_b`` for sliding (condim 3: no torsional or rolling friction, as pybullet's are zero);
* restitution: a contact is a spring-damper in MuJoCo (``solref``). The spring is as stiff as the integration step
  allows, ``ω·dt = STIFFNESS`` (ω² = k); its damping ratio ζ sets how much of the normal speed comes back. ζ(e) is read
  off :data:`BOUNCE`, measured by ``python benchmarks/mujoco_contact.py`` (docs/mujoco.md).
"""

from __future__ import annotations

import math

import numpy as np

#: the longest MuJoCo step: every task step is split into substeps no longer than this
MAX_SUBSTEP = 1 / 1200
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


def pair_attributes(a: object, b: object, substep: float) -> dict[str, str]:
    """The ``<pair>`` attributes for a contact between objects (specs) ``a`` and ``b``."""
    mu = getattr(a, "friction", 0.0) * getattr(b, "friction", 0.0)
    e = getattr(a, "restitution", 0.0) * getattr(b, "restitution", 0.0)
    k, d = solref(e, substep)
    return {
        "condim": "3",
        "friction": f"{mu!r} {mu!r} 0 0 0",
        "solref": f"{k!r} {d!r}",
        # friction constrains velocity alone (only the damping acts): pull the slip toward zero by half each step
        "solreffriction": f"{k!r} {-0.5 / substep!r}",
    }
