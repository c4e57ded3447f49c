"""bounce: the ball's velocity just after it strikes an incline, from its velocity just before.

Velocities are in the vertical plane of the incline's downhill direction: ``vh`` along downhill, ``v_in`` the
downward speed before, ``vz_out`` the upward velocity after. Data-driven, with an optional physics prior for the
pinn variant: the normal component reverses with restitution e, v_n' = -e·v_n, for the incline normal
n = (sin α, cos α). Friction μ acts on the tangential component and is learned from data. The ansatz is the
frictionless reflection plus a learned correction scaled by μ·v_in, for every variant: a frictionless contact is
the reflection exactly.

Training data: a ball dropped with a horizontal velocity onto a fixed wedge of incline α, restitution e and
friction μ in the pybullet fine simulator at a 1/960 s step (a quarter of the rollouts at e = 1 and a quarter at
μ = 0, the ideal contacts the built-in Bounce uses); the velocities just before and after the first contact are measured
from the track (the inputs are the measured ones), from a camera's frames by fitting free flights either side.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.compose.motion import groups, on_contact
from phyplan.compose.world import PieceBatch, World
from phyplan.core.types import Track
from phyplan.pinn import Dataset, NetworkSkill
from phyplan.pinn.data import data_task, first_impact, observed, rollouts

G = 9.8
DEPTH = 0.2  # the wedge's extent along its slope direction
RADIUS = 0.02
EDGE_SHARE = 0.25  # of the rollouts at e's upper and at μ's lower edge
#: the data scenes' physics step: the built-in Bounce's (at pybullet's 1/240 s the ball strikes the incline and
#: the floor up to a step late, and the bounce sends it 1-6% too far; docs/explanation/tasks.md, departures)
STEP = 1 / 960


def _first_contact(track: Track, v_in: float, seen: bool) -> tuple[np.ndarray, np.ndarray] | None:
    """The ball's velocities just before and just after its first contact; None if the track shows none.

    From the simulator's state at every step: the first step whose velocity change is not gravity's, and the
    velocity three steps later with those steps of gravity undone. From a camera (``seen``): free flights fitted
    to the frames either side of the impact (:func:`~phyplan.pinn.data.first_impact`)."""
    if seen:
        hit = first_impact(track.times, track.positions, gravity=G)
        return None if hit is None else (hit[1], hit[2])
    dt = float(track.times[1] - track.times[0])
    v = track.velocities
    jump = np.linalg.norm(np.diff(v, axis=0) - np.array([0, 0, -G * dt]), axis=1)
    hits = np.nonzero(jump > 0.02 * v_in)[0]
    if len(hits) == 0 or hits[0] + 4 >= len(v):
        return None
    k = int(hits[0])  # v[k] is the last velocity before the contact
    return v[k], v[k + 4] + np.array([0, 0, G * 3 * dt])


class Bounce(NetworkSkill):
    id = "bounce"
    inputs = ("v_in", "vh_in", "alpha", "e", "mu")
    outputs = ("vh_out", "vz_out")
    needs = ("wedge",)
    infers = (("wedge", "restitution"),)
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "v_in": (1.0, 5.5),
        "vh_in": (-1.0, 1.0),
        "alpha": (math.pi / 12, 5 * math.pi / 12),
        "e": (0.5, 1.0),
        "mu": (0.0, 0.5),
    }
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {"v_in": (5.5, 6.5), "alpha": (1.31, 1.4)}
    weights_dir = Path(__file__).parent / "weights"
    default_rollouts = 1000
    eps = 0.1
    # the one residual fixes only the normal component, so physics alone does not determine the bounce
    variants = ("pinn", "nn")

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        # the frictionless reflection (normal component reversed with e, tangential kept) plus a learned correction
        v_in, vh_in, alpha, e, _ = x.unbind(dim=1)
        s, c = torch.sin(alpha), torch.cos(alpha)
        vn = -e * (vh_in * s - v_in * c)
        vt = vh_in * c + v_in * s
        # friction's part vanishes with μ (its tangential impulse is at most μ times the normal one): a frictionless
        # contact is the reflection exactly, the e = 1, μ = 0 corner that Bounce uses included
        return torch.stack([vt * c + vn * s, -vt * s + vn * c], dim=1) + (x[:, :1] * x[:, 4:5]) * n

    def physics(self, x: torch.Tensor, y: torch.Tensor, dy: torch.Tensor | None) -> torch.Tensor:
        v_in, vh_in, alpha, e, _ = x.unbind(dim=1)
        s, c = torch.sin(alpha), torch.cos(alpha)
        vn_in = vh_in * s - v_in * c
        vn_out = y[:, 0] * s + y[:, 1] * c
        return ((vn_out + e * vn_in) / v_in)[:, None]

    @classmethod
    def _generate(
        cls, rollouts_: int, rng: np.random.Generator, r: Mapping[str, tuple[float, float]], seed: int, simulator: Any
    ) -> Dataset:
        rows, outs = [], []
        for _ in range(rollouts_):
            v_in, vh_in, alpha, e, mu = (rng.uniform(*r[k]) for k in cls.inputs)
            # the idealised contact scenes often use, an elastic (e = 1) or frictionless (μ = 0) one, lies on the
            # range's edge, where a network fitted to uniform draws is least sure: give each edge its own share
            e = r["e"][1] if rng.random() < EDGE_SHARE else e
            mu = r["mu"][0] if rng.random() < EDGE_SHARE else mu
            fall = v_in / G
            z_contact = (DEPTH / 2) * math.tan(alpha) + RADIUS / math.cos(alpha)
            task = data_task(
                "bounce_data",
                [
                    {"name": "floor", "type": "plane"},
                    {
                        "name": "wedge",
                        "type": "wedge",
                        "size": [0.3, DEPTH],
                        "incline": alpha,
                        "fixed": True,
                        "restitution": e,
                        "friction": mu,
                    },
                    {
                        "name": "ball",
                        "type": "sphere",
                        "radius": RADIUS,
                        "mass": 0.0335,
                        "restitution": 1.0,
                        "friction": 1.0,
                        "position": [0, vh_in * fall, z_contact + v_in**2 / (2 * G)],
                    },
                ],
                "ball",
                [{"name": "vy", "object": "ball", "mode": "vy", "low": -5, "high": 5, "unit": "m/s"}],
                landing=["floor"],
                physics={"max_time": fall + 0.3, "timestep": STEP},
            )
            (o,) = rollouts(task, np.array([[-vh_in]]), simulator=simulator)
            measured = None if o is None else _first_contact(o.piece, v_in, observed(simulator))
            if measured is None:
                continue
            before, after = measured
            rows.append([-before[2], -before[1], alpha, e, mu])
            outs.append([-after[1], after[2]])
        # the measured inputs can stray past the range's edge: keep only rows inside it
        return Dataset.of([np.array(rows)], [np.array(outs)], [np.arange(len(rows))], rollouts_, seed, r, cls.inputs)

    def compose(self, world: World, batch: PieceBatch, rows: np.ndarray) -> None:
        """A piece that struck a wedge (the previous flight ended on its incline) leaves it with a new velocity."""
        rows = on_contact(world, batch, rows, "wedge")
        for name, on in groups(batch.contact[rows], rows):
            x, downhill, lateral = self._inputs(world, name, world.bodies[name].yaw[on], batch.velocity[on])
            y = batch.query(self, on, x)
            batch.velocity[on] = np.concatenate([y[:, :1] * downhill + lateral, y[:, 1:2]], axis=1)
            batch.contact[on] = ""

    @staticmethod
    def _inputs(
        world: Any, name: str, yaw: np.ndarray, before: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The skill's inputs for velocities ``before`` (R, 3) striking wedge ``name`` turned to ``yaw`` (R,), its
        downhill directions (R, 2) and the velocities' lateral parts (R, 2)."""
        body, piece = world.bodies[name], world.piece.spec
        downhill = np.stack([np.sin(yaw), -np.cos(yaw)], axis=1)  # R(yaw)·(0, -1)
        vh = (before[:, :2] * downhill).sum(axis=1)
        n = len(before)
        x = np.stack(
            [
                -before[:, 2],
                vh,
                np.full(n, body.spec.incline),
                np.full(n, piece.restitution * body.spec.restitution),
                np.full(n, piece.friction * body.spec.friction),
            ],
            axis=1,
        )
        return x, downhill, before[:, :2] - vh[:, None] * downhill

    def infer(self, world: Any, track: Track) -> dict[tuple[str, str], float]:
        """The restitution of the wedge the piece was seen to strike: e fitted to the velocities just before and
        after the first impact on it (from the track's velocities), divided by the piece's own restitution
        (pybullet multiplies the two)."""
        g = world.gravity
        v, t = track.velocities, track.times
        if len(t) < 6:
            return {}
        dt = np.diff(t)[:, None]
        jump = np.linalg.norm(np.diff(v, axis=0) - np.array([0.0, 0.0, -g]) * dt, axis=1)
        speed = np.linalg.norm(v[:-1], axis=1)
        hits = np.nonzero(jump > 0.02 * np.maximum(speed, 0.5))[0]
        if len(hits) == 0 or hits[0] + 4 >= len(v):
            return {}
        k = int(hits[0])
        before = v[k]
        after = v[k + 4] + np.array([0.0, 0.0, g * float(t[k + 4] - t[k + 1])])
        where = track.positions[k]
        radius = world.piece_radius()
        for name in world.of_type("wedge"):
            h = world.contact_height(name, where[None, None, :2], np.array([0]), radius)[0, 0]
            if np.isnan(h) or abs(h - where[2]) > 0.03:
                continue
            x, downhill, _ = self._inputs(world, name, world.bodies[name].yaw[:1], before[None])
            observed = {
                "vh_out": torch.tensor([float(after[:2] @ downhill[0])]),
                "vz_out": torch.tensor([float(after[2])]),
            }
            est = self.estimate_latents(torch.as_tensor(x, dtype=torch.float32), observed, {"e": (0.05, 1.2)})
            piece_e = world.piece.spec.restitution
            return {(name, "restitution"): est["e"] / max(piece_e, 1e-9)}
        return {}
