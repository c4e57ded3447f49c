"""The trainer shared by every network skill, and the validation metric."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import torch

from phyplan.pinn.dataset import Dataset
from phyplan.pinn.skill import NetworkSkill


def relative_l2(skill: NetworkSkill, data: Dataset) -> float:
    """Relative L2 error ||pred - y|| / ||y|| per output column, averaged over the columns."""
    with torch.no_grad():
        pred = skill._forward(data.x)
    err = torch.linalg.vector_norm(pred - data.y, dim=0) / torch.linalg.vector_norm(data.y, dim=0).clamp_min(1e-9)
    return float(err.mean())


def sample_inputs(skill: NetworkSkill, n: int, gen: torch.Generator) -> torch.Tensor:
    """``n`` points uniform in the skill's training range (collocation points)."""
    lo = torch.tensor([skill.input_ranges[k][0] for k in skill.inputs])
    hi = torch.tensor([skill.input_ranges[k][1] for k in skill.inputs])
    return lo + torch.rand(n, len(skill.inputs), generator=gen) * (hi - lo)


def fit(
    skill: NetworkSkill,
    data: Dataset | None,
    *,
    steps: int = 2000,
    lbfgs_steps: int = 500,
    lr: float = 1e-2,
    eps: float = 1.0,
    collocation: int = 4,
    min_collocation: int = 2000,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Train ``skill`` in place on L = L_D + eps·L_P: full-batch Adam, then L-BFGS, the usual PINN recipe.

    ``pinn`` uses both terms, ``nn`` the data term only, ``physics`` the physics term only. L_D is the mean squared
    error with each output scaled by its spread in the data; L_P the mean squared residual at
    ``max(collocation · N_u, min_collocation)`` points drawn uniformly in the training range.
    ``progress(done, total)`` is called as steps finish.
    """
    variant = skill.variant
    use_data, use_physics = variant in ("pinn", "nn"), variant in ("pinn", "physics")
    if use_data and (data is None or len(data) == 0):
        raise ValueError(f"variant {variant!r} of skill {skill.id!r} needs training data")
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    n_u = len(data) if data is not None and use_data else 0
    if data is not None and len(data) > 1:
        skill.output_scale = data.y.std(dim=0).clamp_min(1e-3)
    xc = sample_inputs(skill, max(collocation * n_u, min_collocation), gen) if use_physics else None
    terms: dict[str, float] = {}

    def objective() -> torch.Tensor:
        loss = torch.zeros(())
        if use_data:
            assert data is not None
            loss_d = (((skill._forward(data.x) - data.y) / skill.output_scale) ** 2).mean()
            terms["data_loss"] = float(loss_d.detach())
            loss = loss + loss_d
        if use_physics:
            assert xc is not None
            res = skill.residual(xc)
            assert res is not None
            loss_p = (res**2).mean()
            terms["physics_loss"] = float(loss_p.detach())
            loss = loss + (eps if use_data else 1.0) * loss_p
        return loss

    total = steps + lbfgs_steps
    started = time.perf_counter()
    skill.net.requires_grad_(True)
    opt = torch.optim.Adam(skill.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=math.exp(math.log(0.02) / max(steps, 1)))
    for step in range(steps):
        opt.zero_grad()
        objective().backward()
        opt.step()
        sched.step()
        if progress is not None and step % 50 == 0:
            progress(step, total)
    if lbfgs_steps:
        lbfgs = torch.optim.LBFGS(
            skill.parameters(), lr=1.0, max_iter=20, history_size=50, line_search_fn="strong_wolfe"
        )

        def closure() -> torch.Tensor:
            lbfgs.zero_grad()
            loss = objective()
            loss.backward()
            return loss

        for done in range(0, lbfgs_steps, 20):
            lbfgs.step(closure)
            if progress is not None:
                progress(steps + done, total)
    skill.net.requires_grad_(False)
    with torch.no_grad() if not use_physics else torch.enable_grad():
        objective()  # the final terms
    if progress is not None:
        progress(total, total)
    report = {
        "variant": variant,
        "rollouts": data.rollouts if data is not None and use_data else 0,
        "data_rows": n_u,
        "data_seed": data.seed if data is not None and use_data else None,
        "collocation_points": len(xc) if xc is not None else 0,
        "adam_steps": steps,
        "lbfgs_steps": lbfgs_steps,
        "lr": lr,
        "eps": eps,
        "seed": seed,
        "data_loss": terms.get("data_loss", 0.0),
        "physics_loss": terms.get("physics_loss", 0.0),
        "seconds": round(time.perf_counter() - started, 2),
    }
    skill.training = report
    return report


VALIDATION_SEED = 10_000  # held-out rollouts: never the seeds that training data is drawn from
EXTRAPOLATION_SEED = 20_000
SHIPPED_VARIANTS = ("pinn", "nn")


def train_skill(
    cls: type[NetworkSkill],
    variant: str,
    *,
    rollouts: int | None = None,
    seed: int = 0,
    steps: int = 2000,
    lbfgs_steps: int = 500,
    data: Dataset | None = None,
    progress: Callable[[int, int], None] | None = None,
    simulator: Any = None,
) -> NetworkSkill:
    """Generate data from the fine simulator (unless given) and train one variant of a skill from scratch.

    ``simulator`` generates the data (default pybullet; ``pybullet-perceived`` for data as a camera sees it).
    """
    skill = cls(variant, weights=None, seed=seed)
    if data is None and variant != "physics":
        data = cls.generate(rollouts or cls.default_rollouts, seed, simulator=simulator)
    fit(skill, data, steps=steps, lbfgs_steps=lbfgs_steps, eps=cls.eps, seed=seed, progress=progress)
    return skill


def validation_data(cls: type[NetworkSkill], rollouts: int = 50) -> tuple[Dataset, Dataset]:
    """Held-out fine-simulator data: in the training range, and just outside it."""
    return (
        cls.generate(rollouts, VALIDATION_SEED),
        cls.generate(rollouts, EXTRAPOLATION_SEED, cls.extrapolation_ranges),
    )
