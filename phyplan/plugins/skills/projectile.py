"""The closed-form projectile: the first built-in skill, and an oracle for learned throwing skills."""

from __future__ import annotations

from typing import ClassVar

import torch

from phyplan.core.skill import Skill


class Projectile(Skill):
    """Drag-free flight in a vertical plane: x = x0 + vx0·t, z = z0 + vz0·t - g·t²/2.

    Governing equations (the residual): z'' + g = 0, x'' = 0.
    """

    id = "projectile"
    inputs = ("t", "x0", "z0", "vx0", "vz0")
    outputs = ("x", "z", "vx", "vz")
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "t": (0.0, 2.0),
        "x0": (-1.0, 1.0),
        "z0": (0.0, 2.0),
        "vx0": (-5.0, 5.0),
        "vz0": (-5.0, 5.0),
    }

    def __init__(self, gravity: float = 9.8):
        if not gravity > 0:
            raise ValueError(f"gravity must be positive, got {gravity!r}")
        self.gravity = float(gravity)

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        t, x0, z0, vx0, vz0 = x.unbind(dim=1)
        g = self.gravity
        return torch.stack([x0 + vx0 * t, z0 + vz0 * t - 0.5 * g * t * t, vx0, vz0 - g * t], dim=1)

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        """(z_tt + g, x_tt) at each input row, by automatic differentiation."""
        x = x.detach().clone().requires_grad_(True)
        y = self._forward(x)
        out = []
        for col in (1, 0):  # z, x
            (dt,) = torch.autograd.grad(y[:, col].sum(), x, create_graph=True)
            (dtt,) = torch.autograd.grad(dt[:, 0].sum(), x, create_graph=True)
            out.append(dtt[:, 0] + (self.gravity if col == 1 else 0.0))
        return torch.stack(out, dim=1)

    def config(self) -> dict[str, float]:
        return {"gravity": self.gravity}
