"""The action space: named, bounded, unit-labelled parameters, each setting one mode of one object."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from phyplan.core.errors import ActionError, short_repr


@dataclass(frozen=True, slots=True)
class ActionParam:
    """One action parameter: the paper's M(o), a mode of an object, with its bounds and unit."""

    name: str
    object: str
    mode: str
    low: float
    high: float
    unit: str
    description: str = ""


@dataclass(frozen=True, slots=True)
class ActionSpace:
    """An ordered tuple of parameters; an action is a float vector in this order."""

    params: tuple[ActionParam, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def low(self) -> np.ndarray:
        return np.array([p.low for p in self.params], dtype=np.float64)

    @property
    def high(self) -> np.ndarray:
        return np.array([p.high for p in self.params], dtype=np.float64)

    @property
    def dim(self) -> int:
        return len(self.params)

    def sample(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        """Uniform samples in bounds: shape (n) or (n, dim)."""
        u = rng.random((1 if n is None else n, self.dim))
        a = self.low + u * (self.high - self.low)
        return a[0] if n is None else a

    def normalise(self, actions: np.ndarray) -> np.ndarray:
        """Map actions to [0, 1]^dim."""
        return (np.asarray(actions, dtype=np.float64) - self.low) / (self.high - self.low)

    def denormalise(self, unit: np.ndarray) -> np.ndarray:
        """Map points of [0, 1]^dim back to actions."""
        return self.low + np.asarray(unit, dtype=np.float64) * (self.high - self.low)

    def check(self, actions: Sequence[float] | np.ndarray, *, who: str = "action") -> np.ndarray:
        """Return the actions as a float (B, dim) array, or raise ActionError naming the bad value."""
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):  # text, objects, ragged lists, an int beyond any float
            raise ActionError(
                f"{who}: expected numbers for parameters {list(self.names)}, got {short_repr(actions)}"
            ) from None
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2 or a.shape[1] != self.dim:
            raise ActionError(f"{who}: expected shape (B, {self.dim}) for parameters {list(self.names)}, got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            row, col = map(int, np.argwhere(bad)[0])
            raise ActionError(f"{who}[{row}]: {self.names[col]} is {a[row, col]}, expected a finite number")
        tol = 1e-9 * np.maximum(1.0, np.abs(self.high - self.low))
        out = (a < self.low - tol) | (a > self.high + tol)
        if out.any():
            row, col = map(int, np.argwhere(out)[0])
            p = self.params[col]
            raise ActionError(
                f"{who}[{row}]: {p.name} = {a[row, col]:.6g} {p.unit} is outside its bounds "
                f"[{p.low:.6g}, {p.high:.6g}] {p.unit}"
            )
        return np.clip(a, self.low, self.high)

    def to_dict(self, action: np.ndarray) -> dict[str, float]:
        """An action vector as {name: value}."""
        return {n: float(v) for n, v in zip(self.names, np.asarray(action, dtype=np.float64), strict=True)}

    def from_dict(self, values: Mapping[str, float]) -> np.ndarray:
        """{name: value} as an action vector; every name must be given."""
        missing = [n for n in self.names if n not in values]
        if missing:
            raise ActionError(f"action is missing parameters {missing}; expected {list(self.names)}")
        return np.array([float(values[n]) for n in self.names], dtype=np.float64)
