"""roll: a ball struck without spin slips on a surface, then rolls, then stops (a solid ball of radius R).

While it slips, friction mu decelerates it at mu·g and spins it up until v = omega·R; then the surface's rolling
friction c (metres, combined as pybullet does) decelerates it at g·c / (1.4·R). The ansatz builds the initial
conditions in (s = 0, v = v0 at t = 0); the residual is that motion; the data are pybullet rollouts of
roll_data.yaml, read at 20 random times each.
"""

import torch

from phyplan.compose.world import glide, on_surface
from phyplan.pinn import NetworkSkill, ranges
from phyplan.pinn.source import Rollouts

R = 0.02  # m: the ball's radius


class Roll(NetworkSkill):
    id = "roll"
    inputs = ranges(t=(0.0, 3.0), v0=(0.2, 4.5), mu=(0.1, 0.5), c=(0.0, 0.002))
    outputs = ("s", "v")
    time_input, latents, needs = "t", ("c",), ("box", "plane")
    source = Rollouts("roll_data.yaml", measure={"s": "distance", "v": "speed"})
    steps, lbfgs_steps, hidden = 800, 100, (32, 32)

    def ansatz(self, x, n):
        t, v0 = x[:, 0], x[:, 1]
        return torch.stack([t * (v0 + t * n[:, 0]), torch.relu(v0 + t * n[:, 1])], dim=1)

    def physics(self, x, y, dy):
        t, v0, mu, c = x.unbind(dim=1)
        g = self.gravity
        slipping = t < v0 / (g * (3.5 * mu - 2.5 * c / R))
        a = torch.where(slipping, mu * g, g * c / (1.4 * R)) * (y[:, 1] > 0)
        return torch.stack([(dy[:, 0] - y[:, 1]) / v0, (dy[:, 1] + a) / g], dim=1)

    def compose(self, world, batch, rows):
        def inputs(v0, on):  # per row: the ball's speed and the frictions of the surface under it
            return {"v0": v0, "mu": world.friction(on), "c": world.friction(on, "rolling_friction")}

        glide(self, world, batch, on_surface(batch, rows), inputs)
