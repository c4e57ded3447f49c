"""A solid ball rolling without slipping down a ramp of incline alpha: s'' = (5/7)·g·sin(alpha)."""

from __future__ import annotations

import math
from typing import ClassVar

import torch

from phyplan.core import Skill


class RampRoll(Skill):
    id = "ramp-roll"
    inputs = ("t", "alpha", "v0")
    outputs = ("s", "v")
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "t": (0.0, 2.0),
        "alpha": (0.05, math.pi / 3),
        "v0": (0.0, 3.0),
    }

    def __init__(self, gravity: float = 9.8):
        self.gravity = float(gravity)

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        t, alpha, v0 = x.unbind(dim=1)
        a = 5.0 / 7.0 * self.gravity * torch.sin(alpha)
        return torch.stack([v0 * t + 0.5 * a * t * t, v0 + a * t], dim=1)

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        x = x.detach().clone().requires_grad_(True)
        s = self._forward(x)[:, 0]
        (ds,) = torch.autograd.grad(s.sum(), x, create_graph=True)
        (dds,) = torch.autograd.grad(ds[:, 0].sum(), x, create_graph=True)
        return (dds[:, 0] - 5.0 / 7.0 * self.gravity * torch.sin(x[:, 1]))[:, None]

    def config(self) -> dict[str, float]:
        return {"gravity": self.gravity}
