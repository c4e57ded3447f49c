"""Landing-point feedback for model-free baselines: the signal PhyPlan adapts on (``correct="landing"``), for planners
that have no model of where an action lands.

Two GPs over normalised actions learn where the real trials of a context landed (x and y, around their mean). A
candidate's reward under this model is the reward of its predicted landing point, with a standard deviation of
σ_landing / d_init, so the baselines can compare on the same feedback as PhyPlan rather than the scalar reward only.
Far from the trials the GP knows only the mean landing point, so :meth:`LandingGP.fuse` weighs its reward against the
planner's own prior reward by precision: near a trial the landing model decides, far from them the prior does.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field

from phyplan.core.errors import WeightsError
from phyplan.core.options import PluginOptions
from phyplan.core.types import Context, Observation
from phyplan.gp import DiscrepancyGP

if TYPE_CHECKING:
    from collections.abc import Mapping

    import torch


class BaselineOptions(PluginOptions):
    """The options the learned baselines share (each adds ``samples``, its number of candidates per trial)."""

    adapt: bool = Field(True, description="rank the candidates with a GP of the real trials so far")
    beta: float = Field(0.25, ge=0, description="exploration bonus: sqrt(beta) times the GP's std")
    feedback: Literal["reward", "landing"] = Field(
        "reward", description="adapt on the reward, or on the landing points (PhyPlan's signal)"
    )
    weights: str | None = Field(None, description="a weights file (default: the shipped one for the task)")


class LandingGP:
    """Where the real trials landed, as a function of the normalised action; ``reward`` scores candidates by it."""

    def __init__(self, dim: int):
        self.gps = [DiscrepancyGP(dim), DiscrepancyGP(dim)]
        self.centre = np.zeros(2)

    def __len__(self) -> int:
        return len(self.gps[0])

    def reset(self) -> None:
        for gp in self.gps:
            gp.reset()
        self.centre = np.zeros(2)

    def set_data(self, unit: np.ndarray, history: list[Observation]) -> None:
        """Refit on the normalised actions ``unit`` and the landing points of the observations ``history``."""
        landing = np.array([o.outcome.landing[:2] for o in history], dtype=np.float64)
        self.centre = landing.mean(axis=0)
        for axis, gp in enumerate(self.gps):
            gp.set_data(unit, landing[:, axis] - self.centre[axis])

    def reward(self, unit: np.ndarray, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(reward, std) of each candidate: the reward of its predicted landing point and the spread in reward units."""
        (mx, sx), (my, sy) = (gp.predict(unit) for gp in self.gps)
        x, y = self.centre[0] + mx, self.centre[1] + my
        d0 = context.init_distance
        return 1.0 - np.hypot(x - context.goal[0], y - context.goal[1]) / d0, np.hypot(sx, sy) / d0

    def fuse(
        self, unit: np.ndarray, context: Context, prior: np.ndarray, prior_var: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) of each candidate's reward: ``prior`` (of variance ``prior_var``) and :meth:`reward` fused."""
        reward, spread = self.reward(unit, context)
        var = spread**2 + 1e-12
        weight = prior_var / (prior_var + var)
        return prior + weight * (reward - prior), np.sqrt(prior_var * var / (prior_var + var))


def restore(module: torch.nn.Module, state: Mapping[str, torch.Tensor], path: str | Path, what: str) -> Any:
    """``module`` with ``state`` loaded, in eval mode; a state that does not fit names the file and ``what``."""
    try:
        module.load_state_dict(state)
    except RuntimeError as exc:
        raise WeightsError(f"{path}: weights do not match {what} ({exc})") from None
    return module.eval()
