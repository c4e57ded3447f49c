"""A belief over a task's hidden parameters: a grid per latent, from its prior range to a posterior.

Before any trial each latent is known only by its prior, uniform over the task file's [low, high]. Each real trial
multiplies in likelihoods: of the skills' inverse-model estimates (a latent read off the observed track), and of the
observed landing point under the coarse model's prediction at each grid value. The grids are independent (a
product of marginals: the latents of the built-in tasks are read off separate stretches of the track), which keeps
the belief small enough to update and sample in a planner's inner loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


class LatentBelief:
    """Per latent, ``points`` cell centres of its prior range and their log-weights."""

    def __init__(self, latents: Sequence[Any], points: int = 40):
        self.names = [lat.name for lat in latents]
        self.grids = [lat.low + (np.arange(points) + 0.5) / points * (lat.high - lat.low) for lat in latents]
        self.ranges = [(float(lat.low), float(lat.high)) for lat in latents]
        self.logw = [np.zeros(points) for _ in latents]

    def __bool__(self) -> bool:
        return bool(self.names)

    def reset(self) -> None:
        """Back to the prior."""
        for lw in self.logw:
            lw[:] = 0.0

    def weights(self, i: int) -> np.ndarray:
        w = np.exp(self.logw[i] - self.logw[i].max())
        return w / w.sum()

    def mean(self) -> dict[str, float]:
        return {n: float(self.weights(i) @ g) for i, (n, g) in enumerate(zip(self.names, self.grids, strict=True))}

    def std(self) -> dict[str, float]:
        out = {}
        for i, (n, g) in enumerate(zip(self.names, self.grids, strict=True)):
            w = self.weights(i)
            out[n] = float(np.sqrt(max(w @ (g * g) - (w @ g) ** 2, 0.0)))
        return out

    def observe_estimate(self, name: str, value: float, sigma: float) -> None:
        """Multiply in a Gaussian likelihood of an estimate ``value`` (std ``sigma``) of latent ``name``."""
        i = self.names.index(name)
        self.logw[i] += -0.5 * ((self.grids[i] - value) / sigma) ** 2

    def observe_landing(
        self, predict: Callable[[dict[str, float]], np.ndarray], observed: np.ndarray, sigma: float
    ) -> None:
        """Multiply in the likelihood of an observed landing point (x, y): along each latent's grid, the others at
        their posterior mean, ``predict(latents)`` gives the model's landing; the error is Gaussian with ``sigma``.
        Grid values the belief already rules out (weight < 1e-4 of the largest) are not evaluated."""
        centre = self.mean()
        updates = []
        for i, (name, grid) in enumerate(zip(self.names, self.grids, strict=True)):
            live = np.nonzero(self.weights(i) > 1e-4 * self.weights(i).max())[0]
            pred = np.array([predict({**centre, name: float(grid[j])})[:2] for j in live])
            d2 = ((pred - np.asarray(observed)[:2]) ** 2).sum(axis=1)
            update = np.full(len(grid), -np.inf)
            update[live] = -0.5 * d2 / sigma**2
            updates.append(update)
        for lw, up in zip(self.logw, updates, strict=True):
            lw += up

    def particles(self, k: int) -> tuple[list[dict[str, float]], np.ndarray]:
        """``k`` equally weighted latent settings that stand for the belief: each latent at its quantiles
        (j + 0.5)/k, paired across latents in a Latin-hypercube order; settings within 1% of the prior range of
        each other are merged (their weights add)."""
        cols = []
        for i, grid in enumerate(self.grids):
            w = self.weights(i)
            cdf = np.cumsum(w)
            q = (np.arange(k) + 0.5) / k
            j = np.minimum(np.searchsorted(cdf, q), len(grid) - 1)
            # within the cell, where the quantile falls (the density is uniform over each cell)
            below = np.where(j > 0, cdf[np.maximum(j - 1, 0)], 0.0)
            frac = np.clip((q - below) / np.maximum(w[j], 1e-300), 0.0, 1.0)
            width = grid[1] - grid[0] if len(grid) > 1 else 0.0
            values = grid[j] + (frac - 0.5) * width
            stride = [1, 3, 5, 7, 11, 13][i % 6]
            order = (np.arange(k) * stride + i) % k if np.gcd(stride, k) == 1 else np.arange(k)
            lo, hi = self.ranges[i]
            step = 0.01 * (hi - lo) if hi > lo else 1.0  # settings closer than 1% of the prior range are one
            cols.append(np.round(values[order] / step) * step)
        settings: dict[tuple[float, ...], float] = {}
        for row in zip(*cols, strict=True):
            settings[row] = settings.get(row, 0.0) + 1.0 / k
        return [dict(zip(self.names, row, strict=True)) for row in settings], np.array(list(settings.values()))
