"""A solid ball rolling without slipping down a ramp of incline alpha: s'' = (5/7)·g·sin(alpha)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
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

    def compose(self, world, batch, rows: np.ndarray) -> None:
        """A piece resting on a wedge rolls down it and leaves its lower edge (in flight, for the next skill)."""
        radius = world.piece_radius()
        for name in world.of_type("wedge"):
            body = world.bodies[name]
            h = world.contact_height(name, batch.position[rows, None, :2], rows, radius)[:, 0]
            on = rows[np.abs(h - batch.position[rows, 2]) < 5e-3]
            if len(on) == 0:
                continue
            alpha, half = body.spec.incline, body.spec.size[1] / 2
            yaw = body.yaw[on]
            rel = batch.position[on, :2] - body.position[on, :2]
            up = -np.sin(yaw) * rel[:, 0] + np.cos(yaw) * rel[:, 1]  # along the slope, from the centre
            length = (up + half) / math.cos(alpha)  # distance down the incline to the lower edge
            t = np.linspace(*self.input_ranges["t"], 201)
            x = torch.tensor(
                np.stack([np.tile(t, len(on)), np.full(len(on) * len(t), alpha), np.zeros(len(on) * len(t))], axis=1),
                dtype=torch.float32,
            )
            s, v = self.forward(x).numpy().reshape(len(on), len(t), 2).transpose(2, 0, 1)
            k = np.clip((s < length[:, None]).sum(axis=1), 1, len(t) - 1)
            speed = v[np.arange(len(on)), k]
            down = np.stack([np.sin(yaw), -np.cos(yaw)], axis=1)
            batch.position[on, :2] += (length * math.cos(alpha))[:, None] * down
            batch.position[on, 2] -= length * math.sin(alpha)
            batch.velocity[on] = np.concatenate(
                [(speed * math.cos(alpha))[:, None] * down, (-speed * math.sin(alpha))[:, None]], axis=1
            )
            batch.time[on] += t[k]
            batch.support[on] = ""

    def config(self) -> dict[str, float]:
        return {"gravity": self.gravity}
