"""throw: drag-free flight from an initial velocity, z'' = -g and h'' = 0 (h: horizontal, along the heading).

Hard initial conditions: Δh = t·vh0 + t²·N0, Δz = t·vz0 + t²·N1, vh = vh0 + t·N2, vz = vz0 + t·N3. Translation
invariance keeps the start position out of the inputs: the outputs are displacements.

Training data: a ball launched at (vh0, vz0) high above the floor in the pybullet fine simulator; its track is
read at 20 random times per rollout.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.compose.world import first_crossing
from phyplan.core.types import LandingEvent
from phyplan.pinn import Dataset, NetworkSkill
from phyplan.pinn.data import data_task, rollouts, uniform

SAMPLES = 20
START_Z = 20.0


class Throw(NetworkSkill):
    id = "throw"
    inputs = ("t", "vh0", "vz0")
    outputs = ("dh", "dz", "vh", "vz")
    time_input = "t"
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {"t": (0.0, 1.0), "vh0": (0.0, 6.0), "vz0": (-6.0, 6.0)}
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {"vh0": (6.0, 7.0), "vz0": (6.0, 7.0)}
    weights_dir = Path(__file__).parent / "weights"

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

    @classmethod
    def _generate(
        cls, rollouts_: int, rng: np.random.Generator, r: Mapping[str, tuple[float, float]], seed: int, simulator: Any
    ) -> Dataset:
        draws = uniform(rng, r, ("vh0", "vz0"), rollouts_)
        task = data_task(
            "throw_data",
            [
                {"name": "floor", "type": "plane"},
                {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.03, "position": [0, 0, START_Z]},
            ],
            "ball",
            [
                {"name": "vh0", "object": "ball", "mode": "vx", "low": -10, "high": 10, "unit": "m/s"},
                {"name": "vz0", "object": "ball", "mode": "vz", "low": -10, "high": 10, "unit": "m/s"},
            ],
            landing=["floor"],
            max_time=r["t"][1] + 0.01,
        )
        outcomes = rollouts(task, np.stack([draws["vh0"], draws["vz0"]], axis=1), simulator=simulator)
        xs, ys, ids = [], [], []
        for i, o in enumerate(outcomes):
            if o is None:  # a camera that lost the piece
                continue
            tr = o.piece
            k = rng.integers(0, len(tr.times), SAMPLES)
            k = k[tr.times[k] <= r["t"][1]]
            xs.append(np.stack([tr.times[k], np.full(len(k), draws["vh0"][i]), np.full(len(k), draws["vz0"][i])], 1))
            ys.append(
                np.stack(
                    [tr.positions[k, 0], tr.positions[k, 2] - START_Z, tr.velocities[k, 0], tr.velocities[k, 2]], axis=1
                )
            )
            ids.append(np.full(len(k), i))
        return Dataset.of(xs, ys, ids, rollouts_, seed)

    def compose(self, world: Any, batch: Any, rows: np.ndarray) -> None:
        """Flight until the piece meets a surface: a landing surface ends the rollout, a wedge hands over to bounce,
        any other surface (a ledge, a table) becomes the piece's support for the next skill.

        A piece that starts on a support (a ball on its pillar) first glides to the support's edge. A flight longer
        than the skill's time range is chained piecewise (free flight does not depend on time), and any gravity is
        served by rescaling time: under g' = s·g a flight is the trained one at time s·t, its displacements / s.
        """
        radius = world.piece_radius()
        p, v = batch.position[rows].copy(), batch.velocity[rows].copy()
        speed = np.linalg.norm(v[:, :2], axis=1)
        heading = np.where(speed[:, None] > 1e-9, v[:, :2] / np.maximum(speed, 1e-9)[:, None], 0.0)
        for support in set(batch.support[rows]) - {""}:
            on = (batch.support[rows] == support) & (speed > 1e-9) & (v[:, 2] <= 1e-9)
            d = world.exit_distance(support, p[on, :2], heading[on], rows[on])
            p[on, :2] += heading[on] * d[:, None]
            batch.time[rows[on]] += d / speed[on]
        batch.support[rows] = ""
        batch.contact[rows] = ""
        scale = world.gravity / self.gravity
        tau = np.linspace(*self.input_ranges["t"], 65)
        t = tau / scale
        m = len(tau)
        vz = v[:, 2].copy()
        go = np.arange(len(rows))
        while len(go):
            n = len(go)
            x = np.stack([np.tile(tau, n), np.repeat(speed[go], m), np.repeat(vz[go], m)], axis=1)
            y = batch.query(self, np.repeat(rows[go], m), x).reshape(n, m, 4)
            pos = np.concatenate(
                [p[go, None, :2] + y[..., :1] / scale * heading[go, None, :], p[go, None, 2:] + y[..., 1:2] / scale],
                axis=2,
            )
            vel = np.concatenate([y[..., 2:3] * heading[go, None, :], y[..., 3:4]], axis=2)
            best_k, best_f = np.full(n, -1), np.zeros(n)
            best_obj = np.full(n, "", dtype=object)
            for name in world.surfaces:
                k, f = first_crossing(pos[..., 2], world.contact_height(name, pos[..., :2], rows[go], radius))
                sooner = (k > 0) & ((best_k < 0) | (k + f < best_k + best_f))
                best_k[sooner], best_f[sooner], best_obj[sooner] = k[sooner], f[sooner], name
            r = np.arange(n)
            kk = np.maximum(best_k, 1)
            f = np.where(best_k > 0, best_f, 1.0)[:, None]
            met = best_k > 0
            end_k = np.where(met, kk, m - 1)
            at = np.where(met[:, None], pos[r, kk - 1] + f * (pos[r, kk] - pos[r, kk - 1]), pos[r, -1])
            v_at = np.where(met[:, None], vel[r, kk - 1] + f * (vel[r, kk] - vel[r, kk - 1]), vel[r, -1])
            batch.add_segment(rows[go], batch.time[rows[go], None] + t, pos, vel, last=end_k)
            batch.time[rows[go]] += np.where(met, t[kk - 1] + f[:, 0] * (t[1] - t[0]), t[-1])
            batch.position[rows[go]], batch.velocity[rows[go]] = at, v_at
            late = ~met & (batch.time[rows[go]] >= world.max_time)
            if late.any():
                batch.land(rows[go[late]], at[late], LandingEvent.TIMEOUT)
            self._meet(world, batch, rows[go[met]], best_obj[met])
            on = ~met & ~late  # still in flight: the next piece of the flight starts where this one ended
            p[go[on]], speed[go[on]], vz[go[on]] = at[on], np.linalg.norm(v_at[on, :2], axis=1), v_at[on, 2]
            go = go[on]

    @staticmethod
    def _meet(world: Any, batch: Any, rows: np.ndarray, objects: np.ndarray) -> None:
        """The pieces in ``rows`` reached ``objects``: land, strike a wedge, or come down on a support."""
        for name in dict.fromkeys(objects):
            on = rows[objects == name]
            if world.bodies[name].spec.type == "wedge":
                batch.contact[on] = name
            elif name in world.landing_surfaces:
                batch.land(on, batch.position[on], LandingEvent.CONTACT, name)
            else:  # a ledge or table: it carries on from there along the surface (slide), or rests on it
                batch.support[on] = name
                batch.velocity[on, 2] = 0.0
