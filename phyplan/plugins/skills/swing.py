"""swing: a pendulum's angle and angular velocity over time, θ'' + (g/L)·sin θ = 0.

The network works in dimensionless time τ = t·√(g/L), so g and L stay explicit and one set of weights serves
every length in the training range. Hard initial conditions: θ = θ0 + τ·ω̃0 + τ²·N0, ω̃ = ω̃0 + τ·N1, with
ω̃ = ω·√(L/g).

Training data: a hinged bob released at θ0 with angular velocity ω0 in the pybullet fine simulator, for
L in [0.2, 1.5] m (the long pendulums of composed tasks); the bob's angle and angular velocity are read off its
track at 20 random times per rollout.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.compose.motion import swing_to_bottom
from phyplan.compose.world import PieceBatch, World
from phyplan.pinn import Dataset, NetworkSkill
from phyplan.pinn.data import data_task, rollouts, uniform

SAMPLES = 20  # times sampled per rollout
PIVOT = (0.0, 0.0, 2.0)  # high enough for the longest pendulum to clear the floor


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
        "length": (0.2, 1.5),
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
            task = data_task(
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

    def compose(self, world: World, batch: PieceBatch, rows: np.ndarray) -> None:
        """A pendulum swings from its release to the bottom, where it strikes the piece (see :func:`swing_to_bottom`:
        the pendulum the chain entry names, else per action the one nearest the piece)."""

        def inputs(theta: np.ndarray, omega: np.ndarray, spec: Any) -> dict[str, np.ndarray]:
            return {"theta0": theta, "omega0": omega, "length": np.full(len(theta), spec.length)}

        swing_to_bottom(self, world, batch, rows, inputs)
