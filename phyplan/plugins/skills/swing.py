"""swing: a pendulum's angle and angular velocity over time, θ'' + (g/L)·sin θ = 0.

The network works in dimensionless time τ = t·√(g/L), so g and L stay explicit and one set of weights serves
every length in the training range. Hard initial conditions: θ = θ0 + τ·ω̃0 + τ²·N0, ω̃ = ω̃0 + τ·N1, with
ω̃ = ω·√(L/g).

Training data: a hinged bob released at θ0 with angular velocity ω0 in the pybullet fine simulator, for
L in [0.2, 1.0] m; the bob's angle and angular velocity are read off its track at 20 random times per rollout.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.pinn import Dataset, NetworkSkill
from phyplan.pinn.data import data_task as scene
from phyplan.pinn.data import rollouts, uniform

SAMPLES = 20  # times sampled per rollout
PIVOT = (0.0, 0.0, 1.5)


class Swing(NetworkSkill):
    id = "swing"
    inputs = ("t", "theta0", "omega0", "length")
    outputs = ("theta", "omega")
    time_input = "t"
    needs = ("pendulum",)
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "t": (0.0, 0.6),
        "theta0": (-math.pi / 2, math.pi / 2),
        "omega0": (-2.0, 2.0),
        "length": (0.2, 1.0),
    }
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "theta0": (math.pi / 2, 1.8),
        "omega0": (2.0, 2.5),
    }
    weights_dir = Path(__file__).parent / "weights"

    def _scales(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        s = torch.sqrt(self.gravity / x[:, 3])  # √(g/L)
        return s, x[:, 0] * s, x[:, 2] / s  # √(g/L), τ, ω̃0

    def features(self, x: torch.Tensor) -> torch.Tensor:
        _, tau, w0 = self._scales(x)
        base = super().features(x)
        return torch.stack([tau / 2 - 1, base[:, 1], w0 / 0.65, base[:, 3]], dim=1)

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        s, tau, w0 = self._scales(x)
        theta = x[:, 1] + tau * w0 + tau**2 * n[:, 0]
        omega = (w0 + tau * n[:, 1]) * s
        return torch.stack([theta, omega], dim=1)

    def physics(self, x: torch.Tensor, y: torch.Tensor, dy: torch.Tensor | None) -> torch.Tensor:
        assert dy is not None
        s = torch.sqrt(self.gravity / x[:, 3])
        # dθ/dτ = ω̃ and dω̃/dτ = -sin θ, written with d/dt = √(g/L)·d/dτ
        return torch.stack([(dy[:, 0] - y[:, 1]) / s, dy[:, 1] / s**2 + torch.sin(y[:, 0])], dim=1)

    @classmethod
    def _generate(
        cls, rollouts_: int, rng: np.random.Generator, r: Mapping[str, tuple[float, float]], seed: int, simulator: Any
    ) -> Dataset:
        draws = uniform(rng, r, ("theta0", "omega0", "length"), rollouts_)
        xs, ys, ids = [], [], []
        for i in range(rollouts_):
            length = float(draws["length"][i])
            task = scene(
                "swing_data",
                [
                    {"name": "floor", "type": "plane"},
                    {
                        "name": "pendulum",
                        "type": "pendulum",
                        "pivot": list(PIVOT),
                        "length": length,
                        "bob_size": 0.03,
                        "bob_mass": 0.5,
                    },
                    {"name": "marker", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [0.6, 0.6, 0.02]},
                ],
                "marker",
                [
                    {
                        "name": "theta0",
                        "object": "pendulum",
                        "mode": "release_angle",
                        "low": -2,
                        "high": 2,
                        "unit": "rad",
                    },
                    {
                        "name": "omega0",
                        "object": "pendulum",
                        "mode": "release_velocity",
                        "low": -5,
                        "high": 5,
                        "unit": "rad/s",
                    },
                ],
                max_time=r["t"][1] + 0.01,
            )
            (outcome,) = rollouts(task, np.array([[draws["theta0"][i], draws["omega0"][i]]]), simulator=simulator)
            track = None if outcome is None else outcome.tracks.get("pendulum")
            if track is None:  # a camera that lost the bob
                continue
            k = rng.integers(0, len(track.times), SAMPLES)
            k = k[track.times[k] <= r["t"][1]]
            dx, dz = track.positions[k, 0] - PIVOT[0], track.positions[k, 2] - PIVOT[2]
            theta = np.arctan2(dx, -dz)
            omega = (track.velocities[k, 0] * np.cos(theta) + track.velocities[k, 2] * np.sin(theta)) / length
            xs.append(
                np.stack(
                    [
                        track.times[k],
                        np.full(len(k), draws["theta0"][i]),
                        np.full(len(k), draws["omega0"][i]),
                        np.full(len(k), length),
                    ],
                    axis=1,
                )
            )
            ys.append(np.stack([theta, omega], axis=1))
            ids.append(np.full(len(k), i))
        return Dataset.of(xs, ys, ids, rollouts_, seed)

    def compose(self, world: Any, batch: Any, rows: np.ndarray) -> None:
        """A pendulum swings from its release to the bottom, where it strikes the piece.

        The pendulum is the one the chain entry names (``{skill: swing, object: ...}``), else, per action, the one
        whose bob at the bottom of its swing is nearest the piece. A swing longer than the skill's time range is
        chained piecewise from the state at its end (the pendulum's equation does not depend on time).
        """
        from phyplan.core.errors import SimulationError

        names = world.of_type("pendulum")
        if not names:
            raise SimulationError("skill 'swing' needs a pendulum in the scene")
        which = np.full(len(rows), batch.target, dtype=object) if batch.target else world.nearest_pendulum(rows)
        for name in dict.fromkeys(which):
            self._swing(world, batch, rows[which == name], name)

    def _swing(self, world: Any, batch: Any, rows: np.ndarray, name: str) -> None:
        body = world.bodies[name]
        length = body.spec.length
        # any gravity by rescaling time: under g' = s²·g the swing is the trained one at time s·t, with ω / s
        s = math.sqrt(world.gravity / self.gravity)
        t = np.linspace(*self.input_ranges["t"], 41)
        theta, omega = body.angle[rows].astype(np.float64), body.spin[rows].astype(np.float64) / s
        side = np.where(theta > 0, 1.0, np.where(theta < 0, -1.0, 0.0))
        hit_omega = np.where(side == 0, omega, np.nan)  # released at the bottom: it strikes at once
        elapsed = np.zeros(len(rows))
        for _ in range(int(np.ceil(world.max_time * s / t[-1]))):
            go = np.nonzero(np.isnan(hit_omega))[0]
            if len(go) == 0:
                break
            n, m = len(go), len(t)
            x = np.stack([np.tile(t, n), np.repeat(theta[go], m), np.repeat(omega[go], m), np.full(n * m, length)], 1)
            y = batch.query(self, np.repeat(rows[go], m), x).reshape(n, m, 2)
            gap = y[..., 0] * side[go, None]
            below = gap <= 0
            below[:, 0] = False
            k = np.where(below.any(axis=1), below.argmax(axis=1), -1)
            r = np.arange(n)
            kk = np.maximum(k, 1)
            frac = np.clip(gap[r, kk - 1] / np.maximum(gap[r, kk - 1] - gap[r, kk], 1e-12), 0.0, 1.0)
            reached = k > 0
            w = y[r, kk - 1, 1] + frac * (y[r, kk, 1] - y[r, kk - 1, 1])
            hit_omega[go[reached]] = w[reached]
            elapsed[go] += np.where(reached, t[kk - 1] + frac * (t[1] - t[0]), t[-1]) / s
            theta[go], omega[go] = y[:, -1, 0], y[:, -1, 1]  # rows that go on start from here
        reached = ~np.isnan(hit_omega)
        n = len(rows)
        heading = np.stack([np.cos(body.yaw[rows]), np.sin(body.yaw[rows]), np.zeros(n)], axis=1)
        speed = length * np.nan_to_num(hit_omega) * s
        batch.striker[rows] = np.where(reached[:, None], speed[:, None] * heading, 0.0)
        batch.striker_body[rows] = name
        batch.time[rows] += elapsed
