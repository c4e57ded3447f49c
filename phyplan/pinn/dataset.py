"""A dataset of fine-simulator rollouts: the rows a network skill generates and trains on."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from phyplan.core.errors import SimulationError


@dataclass(frozen=True)
class Dataset:
    """Rows of (inputs, outputs) from ``rollouts`` fine-simulator rollouts; ``rollout`` says which row is whose."""

    x: torch.Tensor
    y: torch.Tensor
    rollout: torch.Tensor
    rollouts: int
    seed: int

    @classmethod
    def of(
        cls,
        xs: list[Any],
        ys: list[Any],
        ids: list[Any],
        rollouts: int,
        seed: int,
        within: Mapping[str, tuple[float, float]] | None = None,
        inputs: tuple[str, ...] = (),
    ) -> Dataset:
        """A dataset from per-rollout numpy blocks; with ``within``, rows whose (measured) inputs stray outside those
        ranges are dropped."""
        if not any(len(block) for block in xs):
            raise SimulationError(f"none of the {rollouts} rollouts gave a usable measurement")
        x = torch.tensor(np.concatenate(xs), dtype=torch.float32)
        y = torch.tensor(np.concatenate(ys), dtype=torch.float32)
        rollout = torch.tensor(np.concatenate(ids))
        if within is not None:
            lo = torch.tensor([within[k][0] for k in inputs])
            hi = torch.tensor([within[k][1] for k in inputs])
            keep = ((x >= lo) & (x <= hi)).all(dim=1)
            x, y, rollout = x[keep], y[keep], rollout[keep]
        return cls(x, y, rollout, rollouts, seed)

    def first(self, n: int) -> Dataset:
        """The rows of the first ``n`` rollouts (the data-efficiency curve trains on growing prefixes)."""
        keep = self.rollout < n
        return Dataset(self.x[keep], self.y[keep], self.rollout[keep], min(n, self.rollouts), self.seed)

    def __len__(self) -> int:
        return len(self.x)
