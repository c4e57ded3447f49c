"""hit: the piece's speed after the pendulum bob strikes it at rest, and the bob's speed after.

Data-driven, with an optional physics prior for the pinn variant: momentum, m_b·u = m_b·v_b + m_p·v_p, and
restitution, v_p - v_b = e·u (an idealised point impact; the fine simulator's box bob departs from it by a few
percent on a flat-sided piece, so the prior is weighted lightly). The ansatz is that ideal impact plus a learned
correction scaled by u (so nothing moves when u = 0), for every variant.

Training data, in the pybullet fine simulator, over bob speed u at impact, bob mass, piece mass, restitution e
(the product of the two bodies' values, as pybullet combines them) and the piece's shape, ``flat``: half the
rollouts strike a ball at rest on a frictionless pillar (Launch, ``flat`` = 0), half a puck at rest on a table
(Slide, Bridge: a cylinder, whose side meets the bob's face along a line, ``flat`` = 1; a box piece is queried as
flat too). The bob's lowest point touches the piece; above 2.4 m/s the data's pendulum is longer than 0.3 m, so
that u up to 5.5 m/s (a 1.5 m pendulum released at 90°) is reached from a release of at most 90°. Speeds are
measured from the tracks (see :func:`_strike` for a camera's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.compose.motion import strikes
from phyplan.compose.world import PieceBatch, World
from phyplan.core.types import Track
from phyplan.pinn import Dataset, NetworkSkill
from phyplan.pinn.data import data_task, observed, rollouts

G = 9.8
LENGTH = 0.3  # the data pendulum's length up to the speed it reaches from 90°; longer beyond
PIECE_Z = 0.32  # the piece's centre in the data scenes (the top of the pillar / table plus its half height)


def _strike(ball: Track, bob: Track | None, seen: bool, bottom: float = PIECE_Z) -> tuple[float, float, float] | None:
    """The bob's speed as it strikes, the ball's speed after and the bob's velocity after; None if no strike shows.

    From the simulator's state at every step: the steps either side of the first that moves the ball. From a
    camera (``seen``): the strike lies before the first of two frames in a row that show the ball moved (by 5 mm);
    the ball's speed is the slope of a line through its frames from there on (it flies with constant horizontal
    velocity), and the bob's speeds at the lowest point of its arc follow by energy conservation from its last
    frame before and its first after the strike whose central differences do not straddle it (``bottom``: the
    height of the bob's centre there)."""
    if bob is None:
        return None
    if not seen:
        moving = np.nonzero(np.abs(ball.velocities[:, 0]) > 1e-3)[0]  # horizontal: the ball settles first
        if len(moving) == 0 or moving[0] + 2 >= len(bob.times):
            return None
        k = int(moving[0])
        return (
            float(np.linalg.norm(bob.velocities[k - 1])),
            float(np.max(-ball.velocities[:, 0])),
            float(-bob.velocities[k + 1, 0]),
        )
    away = np.abs(ball.positions[:, 0] - ball.positions[0, 0]) > 0.005
    moved = np.nonzero(away[:-1] & away[1:])[0]  # two frames in a row: one noisy frame is not a strike
    if len(moved) == 0:
        return None
    k = int(moved[0])
    slope = np.polyfit(ball.times[k:], ball.positions[k:, 0], 1)[0]
    v_piece = float(-slope)
    if v_piece <= 0:
        return None
    t_hit = ball.times[k] - (ball.positions[0, 0] - ball.positions[k, 0]) / v_piece
    pre = np.nonzero(bob.times[1:] < t_hit)[0]  # frame j's central difference reaches frame j + 1 only
    post = np.nonzero(bob.times[:-1] > t_hit)[0] + 1
    if len(pre) == 0 or len(post) == 0:
        return None
    j, i = int(pre[-1]), int(post[0])

    def at_bottom(n: int) -> float:
        return float(np.sqrt(max(bob.velocities[n] @ bob.velocities[n] + 2 * G * (bob.positions[n, 2] - bottom), 0)))

    return at_bottom(j), v_piece, float(np.sign(-bob.velocities[i, 0])) * at_bottom(i)


def flatness(piece: Any) -> float:
    """The ``flat`` input of a piece: 0 for a sphere, 1 for a piece with upright sides."""
    return 0.0 if piece.type == "sphere" else 1.0


def _scene(mb: float, mp: float, e: float, flat: int, length: float) -> Any:
    """A training scene: the bob's lowest point touching a ball on a pillar, or a puck on a table (``flat``)."""
    if flat:
        support = {
            "name": "table",
            "type": "box",
            "size": [1.0, 1.0, PIECE_Z - 0.005],
            "position": [-0.4, 0, (PIECE_Z - 0.005) / 2],
            "fixed": True,
            "friction": 0.3,
            "restitution": 0.0,
        }
        piece = {
            "name": "piece",
            "type": "cylinder",
            "radius": 0.02,
            "height": 0.01,
            "inertia": [1, 1, 1],
            "friction": 1.0,
        }
    else:
        support = {
            "name": "table",
            "type": "box",
            "size": [0.05, 0.05, PIECE_Z - 0.02],
            "position": [0, 0, (PIECE_Z - 0.02) / 2],
            "fixed": True,
            "friction": 0.0,
            "restitution": 1.0,
        }
        piece = {"name": "piece", "type": "sphere", "radius": 0.02, "friction": 0.0}
    bob = {
        "name": "pendulum",
        "type": "pendulum",
        "pivot": [0.035, 0, PIECE_Z + length],
        "length": length,
        "bob_size": 0.03,
        "bob_mass": mb,
        "restitution": 1.0,
    }
    release = {"name": "theta", "object": "pendulum", "mode": "release_angle", "low": 0, "high": 3.2, "unit": "rad"}
    return data_task(
        "hit_data",
        [
            {"name": "floor", "type": "plane"},
            support,
            {**piece, "mass": mp, "position": [0, 0, PIECE_Z], "restitution": e},
            bob,
        ],
        "piece",
        [release],
        landing=["floor"],
        max_time=0.4 + 0.6 * math.sqrt(length),  # past the strike: a quarter period is about 0.59·√L s
        ignore=[("pendulum", "table")] if flat else [],
    )


class Hit(NetworkSkill):
    id = "hit"
    inputs = ("u", "m_bob", "m_piece", "e", "flat")
    outputs = ("v_piece", "v_bob")
    follows = ("swing",)
    infers = (("sphere", "mass"), ("cylinder", "mass"), ("box", "mass"))  # the piece's
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "u": (0.3, 5.5),
        "m_bob": (0.1, 2.0),
        "m_piece": (1e-5, 0.05),
        "e": (0.5, 1.0),
        "flat": (0.0, 1.0),  # 0: a sphere, 1: a piece with upright sides (cylinder, box); drawn as 0 or 1 only
    }
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {"u": (5.5, 6.0), "m_piece": (0.05, 0.08)}
    weights_dir = Path(__file__).parent / "weights"
    default_rollouts = 500
    eps = 0.1

    def features(self, x: torch.Tensor) -> torch.Tensor:
        logs = torch.log(x[:, 1:3])
        lo, hi = torch.log(self._lo[1:3]), torch.log(self._hi[1:3])
        base = super().features(x)
        return torch.cat([base[:, :1], 2 * (logs - lo) / (hi - lo) - 1, base[:, 3:]], dim=1)

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        # the ideal point impact plus a learned correction scaled by u, for every variant
        u, mb, mp, e = x[:, :4].unbind(dim=1)
        ideal = torch.stack([(1 + e) * mb / (mb + mp), (mb - e * mp) / (mb + mp)], dim=1)
        return u[:, None] * (ideal + n)

    def physics(self, x: torch.Tensor, y: torch.Tensor, dy: torch.Tensor | None) -> torch.Tensor:
        u, mb, mp, e = x[:, :4].unbind(dim=1)
        vp, vb = y.unbind(dim=1)
        return torch.stack([(mb * (u - vb) - mp * vp) / (mb * u), (vp - vb - e * u) / u], dim=1)

    @classmethod
    def _generate(
        cls, rollouts_: int, rng: np.random.Generator, r: Mapping[str, tuple[float, float]], seed: int, simulator: Any
    ) -> Dataset:
        rows, outs = [], []
        for i in range(rollouts_):
            u = rng.uniform(*r["u"])
            mb, mp = (float(np.exp(rng.uniform(np.log(r[k][0]), np.log(r[k][1])))) for k in ("m_bob", "m_piece"))
            e = rng.uniform(*r["e"])
            flat = i % 2  # alternate: a ball on a pillar, a puck on a table
            length = max(LENGTH, 1.02 * u * u / (2 * G))  # u is reached from a release below 90°
            theta = math.acos(max(-1.0, 1 - u * u / (2 * G * length)))
            (o,) = rollouts(_scene(mb, mp, e, flat, length), np.array([[theta]]), simulator=simulator)
            seen = observed(simulator)
            measured = None if o is None else _strike(o.piece, o.tracks.get("pendulum"), seen)
            if measured is None:
                continue
            rows.append([measured[0], mb, mp, e, flat])
            outs.append(list(measured[1:]))
        # the measured inputs can stray past the range's edge: keep only rows inside it
        return Dataset.of([np.array(rows)], [np.array(outs)], [np.arange(len(rows))], rollouts_, seed, r, cls.inputs)

    def compose(self, world: World, batch: PieceBatch, rows: np.ndarray) -> None:
        """The striking tool (from the previous skill, per row) sets the piece moving along its own velocity."""
        piece = world.piece.spec
        for bob, on, u, direction in strikes(self, world, batch, rows):
            e = np.full(len(on), piece.restitution * bob.restitution)
            x = np.stack([u, np.full(len(on), bob.bob_mass), np.full(len(on), piece.mass), e], 1)
            x = np.concatenate([x, np.full((len(on), 1), flatness(piece))], axis=1)
            moving, v_piece = u > 1e-9, np.zeros(len(on))
            if moving.any():
                v_piece[moving] = batch.query(self, on[moving], x[moving])[:, 0]
            batch.velocity[on] = v_piece[:, None] * direction

    def infer(self, world: Any, track: Track) -> dict[tuple[str, str], float]:
        """The piece's mass, from its speed just after the strike: the bob's speed u at the bottom of its swing
        follows from its release by energy (a frictionless pendulum), and m_piece is fitted so that the skill
        predicts the observed speed. Nothing if the track shows no strike of a piece at rest."""
        if not world.of_type("pendulum"):
            return {}
        v = np.linalg.norm(track.velocities[:, :2], axis=1)
        moving = np.nonzero(v > 1e-3)[0]
        if len(moving) == 0 or moving[0] == 0:
            return {}
        k = int(moving[0])
        v_piece = float(v[k : k + 12].max())  # as the training data measured it: the fastest just after the strike
        name = world.nearest_pendulum(np.array([0]))[0]
        body = world.bodies[name]
        length, theta, omega = body.spec.length, float(body.angle[0]), float(body.spin[0])
        u = math.sqrt((length * omega) ** 2 + 2 * world.gravity * length * (1 - math.cos(theta)))
        piece = world.piece.spec
        x = torch.tensor([[u, body.spec.bob_mass, 0.0, piece.restitution * body.spec.restitution, flatness(piece)]])
        est = self.estimate_latents(x, {"v_piece": torch.tensor([v_piece])}, {"m_piece": (1e-5, 0.1)})
        return {(world.task.spec.piece, "mass"): est["m_piece"]}
