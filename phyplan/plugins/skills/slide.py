"""slide: a puck decelerating on a surface with friction μ: S'' = -μg while v > 0, then at rest.

The network works in dimensionless time τ = t·μg/v0 (1 at the ideal stop), held at 1.25 beyond it, so the puck
stays at rest after it stops. Hard initial conditions: s = τ + τ²·N0 and u = 1 + τ·N1, with S = s·v0²/(μg)
and v = v0·max(u, 0). The residual: dS/dt = v, and dv/dt = -μg while v > 0.

Training data (declared, :class:`~phyplan.pinn.source.Rollouts`): a puck launched at v0 on a large table of
friction μ in the pybullet fine simulator; its track is read at 20 random times per rollout (after it stops, at its
resting place).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.compose.motion import glide, on_surface
from phyplan.compose.world import PieceBatch, World
from phyplan.pinn import NetworkSkill
from phyplan.pinn.source import Rollouts

START_X = -15.0
TAU_MAX = 1.25  # past the ideal stop (τ = 1) by more than the fine simulator's one-step lag


class Slide(NetworkSkill):
    id = "slide"
    inputs = ("t", "v0", "mu")
    outputs = ("s", "v")
    time_input = "t"
    latents = ("mu",)
    needs = ("box", "cylinder", "plane")
    infers = (("box", "friction"), ("cylinder", "friction"), ("plane", "friction"))
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {"t": (0.0, 4.0), "v0": (0.2, 5.5), "mu": (0.1, 0.5)}
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {"v0": (5.5, 6.5), "mu": (0.5, 0.6)}
    weights_dir = Path(__file__).parent / "weights"
    source = Rollouts(
        {
            "objects": [
                {"name": "floor", "type": "plane"},
                {"name": "table", "type": "box", "size": [60, 4, 0.2], "position": [0, 0, 0.1], "fixed": True},
                {
                    "name": "puck",
                    "type": "cylinder",
                    "radius": 0.02,
                    "height": 0.01,
                    "mass": 0.0025,
                    "position": [START_X, 0, 0.205],
                    "friction": 1.0,
                    "restitution": 0.0,
                    "inertia": [1, 1, 1],
                },
            ],
            "piece": "puck",
            "actions": [{"name": "v0", "object": "puck", "mode": "vx", "low": 0, "high": 10, "unit": "m/s"}],
            "latents": [{"name": "mu", "object": "table", "property": "friction", "low": 0.0, "high": 1.0}],
            "landing": ["floor"],
        },
        measure={"s": "x", "v": "vx"},
    )

    def _tau(self, x: torch.Tensor) -> torch.Tensor:
        return torch.clamp(x[:, 0] * x[:, 2] * self.gravity / x[:, 1], max=TAU_MAX)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        base = super().features(x)
        return torch.stack([2 * self._tau(x) / TAU_MAX - 1, base[:, 1], base[:, 2]], dim=1)

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        tau, v0, mu = self._tau(x), x[:, 1], x[:, 2]
        s = tau + tau * tau * n[:, 0]
        u = 1 + tau * n[:, 1]
        return torch.stack([s * v0 * v0 / (mu * self.gravity), v0 * torch.relu(u)], dim=1)

    def physics(self, x: torch.Tensor, y: torch.Tensor, dy: torch.Tensor | None) -> torch.Tensor:
        assert dy is not None
        v0, mug = x[:, 1], x[:, 2] * self.gravity
        moving = (y[:, 1] > 0).to(y.dtype)
        return torch.stack([(dy[:, 0] - y[:, 1]) / v0, dy[:, 1] / mug + moving], dim=1)

    def compose(self, world: World, batch: PieceBatch, rows: np.ndarray) -> None:
        """The piece slides on its support, and on to any support of the same height it crosses onto, until it
        stops (a landing at rest) or leaves the last one's edge (in flight, for the next skill)."""
        glide(self, world, batch, on_surface(batch, rows), lambda v0, on: {"v0": v0, "mu": world.friction(on)})

    def infer(self, world: Any, track: Any) -> dict[tuple[str, str], float]:
        """The friction of each surface the piece was seen sliding on: (v0, mu) fitted to its distance over time,
        divided by the piece's own friction (pybullet multiplies the two)."""
        radius, piece = world.piece_radius(), world.piece.spec
        speed = np.linalg.norm(track.velocities[:, :2], axis=1)
        out: dict[tuple[str, str], float] = {}
        for name in world.surfaces:
            if world.bodies[name].spec.type == "wedge":
                continue
            h = world.contact_height(name, track.positions[None, :, :2], np.array([0]), radius)[0]
            idx = np.nonzero((np.abs(track.positions[:, 2] - h) < 5e-3) & (speed > 0.05))[0]
            if len(idx) == 0:
                continue
            idx = idx[: np.argmax(np.diff(idx, append=idx[-1] + 2) > 1) + 1]  # the first stretch on this surface
            if len(idx) < 8:
                continue
            t = track.times[idx] - track.times[idx[0]]
            s = np.linalg.norm(track.positions[idx, :2] - track.positions[idx[0], :2], axis=1)
            x = torch.zeros(len(t), len(self.inputs))  # v0 and mu are the unknowns; their columns are ignored
            x[:, 0] = torch.tensor(t, dtype=torch.float32)
            est = self.estimate_latents(
                x,
                {"s": torch.tensor(s, dtype=torch.float32)},
                {"v0": self.input_ranges["v0"], "mu": self.input_ranges["mu"]},
            )
            out[(name, "friction")] = est["mu"] / max(piece.friction, 1e-9)
        return out
