"""throw: drag-free flight from an initial velocity, z'' = -g and h'' = 0 (h: horizontal, along the heading).

Hard initial conditions: Δh = t·vh0 + t²·N0, Δz = t·vz0 + t²·N1, vh = vh0 + t·N2, vz = vz0 + t·N3. Translation
invariance keeps the start position out of the inputs: the outputs are displacements.

Training data (declared, :class:`~phyplan.pinn.source.Rollouts`): a ball launched at (vh0, vz0) high above the
floor in the pybullet fine simulator; its track is read at 20 random steps per rollout.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from phyplan.compose.motion import fly
from phyplan.compose.world import PieceBatch, World
from phyplan.pinn import NetworkSkill
from phyplan.pinn.source import Rollouts

START_Z = 20.0


class Throw(NetworkSkill):
    id = "throw"
    inputs = ("t", "vh0", "vz0")
    outputs = ("dh", "dz", "vh", "vz")
    time_input = "t"
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {"t": (0.0, 1.0), "vh0": (0.0, 11.0), "vz0": (-6.0, 6.0)}
    # vh0 up to 11 m/s: a light piece struck by a 1.5 m pendulum released at 90° (the widest hit range)
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {"vh0": (11.0, 12.0), "vz0": (6.0, 7.0)}
    weights_dir = Path(__file__).parent / "weights"
    source = Rollouts(
        {
            "objects": [
                {"name": "floor", "type": "plane"},
                {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.03, "position": [0, 0, START_Z]},
            ],
            "piece": "ball",
            "actions": [
                {"name": "vh0", "object": "ball", "mode": "vx", "low": -13, "high": 13, "unit": "m/s"},
                {"name": "vz0", "object": "ball", "mode": "vz", "low": -10, "high": 10, "unit": "m/s"},
            ],
            "landing": ["floor"],
        },
        measure={"dh": "x", "dz": "z", "vh": "vx", "vz": "vz"},
        at="steps",
    )

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        t, vh0, vz0 = x.unbind(dim=1)
        return torch.stack(
            [t * vh0 + t * t * n[:, 0], t * vz0 + t * t * n[:, 1], vh0 + t * n[:, 2], vz0 + t * n[:, 3]], dim=1
        )

    def physics(self, x: torch.Tensor, y: torch.Tensor, dy: torch.Tensor | None) -> torch.Tensor:
        assert dy is not None
        g = self.gravity
        return torch.stack(
            [(dy[:, 0] - y[:, 2]) / 6.0, (dy[:, 1] - y[:, 3]) / 6.0, dy[:, 2] / g, dy[:, 3] / g + 1], dim=1
        )

    def compose(self, world: World, batch: PieceBatch, rows: np.ndarray) -> None:
        """Flight until the piece meets a surface: a landing surface ends the rollout, a wedge hands over to bounce,
        any other surface (a ledge, a table) becomes the piece's support for the next skill (see :func:`fly`)."""
        fly(self, world, batch, rows, lambda vh, vz: {"vh0": vh, "vz0": vz})
