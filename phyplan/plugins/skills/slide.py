"""slide: a puck decelerating on a surface with friction μ: S'' = -μg while v > 0, then at rest.

The network works in dimensionless time τ = t·μg/v0 (1 at the ideal stop), held at 1.25 beyond it, so the puck
stays at rest after it stops. Hard initial conditions: s = τ + τ²·N0 and u = 1 + τ·N1, with S = s·v0²/(μg)
and v = v0·max(u, 0). The residual: dS/dt = v, and dv/dt = -μg while v > 0.

Training data: a puck launched at v0 on a large table of friction μ in the pybullet fine simulator; its track
is read at 20 random times per rollout (after it stops, at its resting place).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from phyplan.pinn import Dataset, NetworkSkill
from phyplan.pinn.data import data_task as scene
from phyplan.pinn.data import observed, rollouts, uniform

SAMPLES = 20
START_X = -15.0
TAU_MAX = 1.25  # past the ideal stop (τ = 1) by more than the fine simulator's one-step lag
STOPPED = 1e-3  # m/s: a piece this slow is at rest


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

    @classmethod
    def _generate(
        cls, rollouts_: int, rng: np.random.Generator, r: Mapping[str, tuple[float, float]], seed: int, simulator: Any
    ) -> Dataset:
        draws = uniform(rng, r, ("v0", "mu"), rollouts_)
        task = scene(
            "slide_data",
            [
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
            "puck",
            [{"name": "v0", "object": "puck", "mode": "vx", "low": 0, "high": 10, "unit": "m/s"}],
            latents=[{"name": "mu", "object": "table", "property": "friction", "low": 0.0, "high": 1.0}],
            landing=["floor"],
            max_time=r["t"][1] + 0.01,
        )
        outcomes = rollouts(task, draws["v0"][:, None], [{"mu": float(m)} for m in draws["mu"]], simulator=simulator)
        xs, ys, ids = [], [], []
        for i, o in enumerate(outcomes):
            if o is None:  # a camera that lost the piece
                continue
            tr = o.piece
            t = rng.uniform(0.0, r["t"][1], SAMPLES)
            if observed(simulator):  # at the nearest frame; past the last the puck is at rest
                k = np.abs(tr.times[None, :] - t[:, None]).argmin(axis=1)
                t = np.where(t <= tr.times[-1], tr.times[k], t)
            else:
                dt = tr.times[1] - tr.times[0]
                t = np.round(t / dt) * dt  # at simulated steps
                k = np.minimum(np.round(t / dt).astype(int), len(tr.times) - 1)  # past the end the puck is at rest
            v = np.where(t <= tr.times[-1], tr.velocities[k, 0], 0.0)
            xs.append(np.stack([t, np.full(SAMPLES, draws["v0"][i]), np.full(SAMPLES, draws["mu"][i])], axis=1))
            ys.append(np.stack([tr.positions[k, 0] - START_X, v], axis=1))
            ids.append(np.full(SAMPLES, i))
        return Dataset.of(xs, ys, ids, rollouts_, seed)

    def compose(self, world: Any, batch: Any, rows: np.ndarray) -> None:
        """The piece slides on its support, and on to any support of the same height it crosses onto, until it
        stops (a landing at rest) or leaves the last one's edge (in flight, for the next skill)."""
        t = np.linspace(*self.input_ranges["t"], 65)
        active = rows[batch.support[rows] != ""]
        if batch.target:  # the chain entry names the surface: pieces on another one are left for the chain's end
            active = active[batch.support[active] == batch.target]
        self._slide(world, batch, active, t, world.gravity / self.gravity)

    def _slide(self, world: Any, batch: Any, active: np.ndarray, t: np.ndarray, scale: float) -> None:
        """Slide ``active`` over the trained time grid ``t``; under g' = scale·g a slide is the trained one at time
        scale·t with its distances / scale (as a flight: see throw), so real times are ``t / scale``."""
        from phyplan.core.types import LandingEvent

        radius, piece = world.piece_radius(), world.piece.spec
        reach = world.piece_reach()
        m = len(t)
        for _ in range(
            8 + int(np.ceil(world.max_time * scale / t[-1]))
        ):  # hand-overs between supports, pieces of a slide
            if len(active) == 0:
                break
            v = batch.velocity[active]
            v0 = np.linalg.norm(v[:, :2], axis=1)
            slow = v0 < STOPPED
            if slow.any():  # at rest where it is
                batch.land(active[slow], batch.position[active[slow]], LandingEvent.REST)
                active, v, v0 = active[~slow], v[~slow], v0[~slow]
            if len(active) == 0:
                break
            heading = v[:, :2] / v0[:, None]
            p = batch.position[active]
            mu = np.array([world.bodies[s].spec.friction for s in batch.support[active]]) * piece.friction
            edge = np.empty(len(active))
            for support in set(batch.support[active]):  # one vectorised query per support
                on = batch.support[active] == support
                edge[on] = world.exit_distance(support, p[on, :2], heading[on], active[on])
            n = len(active)
            x = np.stack([np.tile(t, n), np.repeat(v0, m), np.repeat(mu, m)], axis=1)
            y = batch.query(self, np.repeat(active, m), x).reshape(n, m, 2)
            s, speed = y[..., 0] / scale, y[..., 1]
            crosses = (s >= edge[:, None]) & (np.arange(m)[None, :] > 0)
            k = np.where(crosses.any(axis=1), crosses.argmax(axis=1), -1)
            r = np.arange(n)
            kk = np.maximum(k, 1)
            frac = np.where(k > 0, (edge - s[r, kk - 1]) / np.maximum(s[r, kk] - s[r, kk - 1], 1e-12), 1.0)
            dist = np.where(k > 0, edge, s[:, -1])
            v_end = np.where(k > 0, speed[r, kk - 1] + frac * (speed[r, kk] - speed[r, kk - 1]), 0.0)
            rest = speed <= STOPPED
            t_rest = np.where(rest.any(axis=1), t[rest.argmax(axis=1)], t[-1])
            t_end = np.where(k > 0, t[kk - 1] + frac * (t[1] - t[0]), t_rest) / scale
            end_k = np.where(k > 0, kk, m - 1)
            mask = np.arange(m)[None, :] <= end_k[:, None]
            along = np.minimum(s, dist[:, None])
            seg = np.concatenate(
                [p[:, None, :2] + along[..., None] * heading[:, None, :], np.broadcast_to(p[:, None, 2:], (n, m, 1))],
                axis=2,
            )
            seg_v = np.concatenate([speed[..., None] * heading[:, None, :], np.zeros((n, m, 1))], axis=2)
            batch.add_segment(
                active,
                np.where(mask, batch.time[active, None] + t / scale, np.nan),
                np.where(mask[..., None], seg, np.nan),
                np.where(mask[..., None], seg_v, np.nan),
            )
            end = p.copy()
            end[:, :2] += dist[:, None] * heading
            batch.time[active] += t_end
            stopped = (k < 0) & (speed[:, -1] < STOPPED)
            still = (k < 0) & ~stopped  # slid past the skill's time range: the next piece starts here, same support
            batch.land(active[stopped], end[stopped], LandingEvent.REST)
            batch.position[active[still]] = end[still]
            batch.velocity[active[still]] = np.concatenate(
                [speed[still, -1:] * heading[still], np.zeros((int(still.sum()), 1))], axis=1
            )
            stopped |= still
            moving = active[~stopped]
            batch.position[moving] = end[~stopped]
            batch.velocity[moving] = np.concatenate(
                [v_end[~stopped, None] * heading[~stopped], np.zeros((len(moving), 1))], axis=1
            )
            # onto another support of the same height just past the edge, or off into the air
            current = batch.support[moving].copy()
            nxt = np.full(len(moving), "", dtype=object)
            for gap in (0.05, 0.25, 0.5, 0.75, 1.0):  # a piece bridges a gap narrower than itself
                look = end[~stopped].copy()
                look[:, :2] += gap * reach * heading[~stopped]
                found = world.support(look[:, :2], look[:, 2], moving, radius)
                nxt = np.where((nxt == "") & (found != current), found, nxt)
            batch.support[moving] = nxt
            active = np.concatenate([active[still], moving[nxt != ""]])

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
