"""NetworkSkill: a Skill whose prediction is an MLP inside a hard-constrained ansatz.

A subclass declares the problem, in the spirit of a PDE library's problem class:

* ``inputs``: a mapping {name: (low, high)} of the inputs and their training ranges (or ``inputs`` and
  ``input_ranges`` apart), ``outputs``, ``time_input`` for an ODE skill, ``latents`` (inputs that are hidden
  physical parameters); names are checked when the class is defined;
* ``ansatz(x, n)``: the outputs from the inputs and the raw network output ``n``; initial conditions are built
  in here, so they hold exactly (``features(x)``, the network's inputs, defaults to the inputs scaled to [-1, 1]);
* ``physics(x, y, dy_dt)``: the governing equations' residual as one pure function, scaled to order one (omit it
  for a data-driven skill); ``dy_dt`` is the time derivative of the outputs, by forward-mode automatic
  differentiation;
* ``source``: its training data, a :class:`~phyplan.pinn.source.Rollouts` (a scene and what to measure in it), or
  an override of ``_generate(rollouts, rng, ranges, seed, simulator)``.

The framework does the rest: data generation, training (``phyplan skills train``), validation (``phyplan skills
eval``) and weights discovery (:meth:`NetworkSkill.find_weights`: the ``PHYPLAN_SKILL_WEIGHTS`` search path, then
the ``weights/`` folder beside the skill's module). Three variants share one architecture: ``pinn`` (data +
physics loss), ``nn`` (data only) and ``physics`` (physics only).
"""

from __future__ import annotations

import itertools
import math
import os
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from phyplan.core.errors import PhyPlanError, SimulationError, WeightsError
from phyplan.core.skill import Skill
from phyplan.pinn.dataset import Dataset

VARIANTS = ("pinn", "nn", "physics")


class OutOfRangeWarning(UserWarning):
    """A skill was queried outside the range it was trained on."""


def mlp(n_in: int, n_out: int, hidden: tuple[int, ...], seed: int) -> nn.Sequential:
    """A tanh MLP with Xavier-normal weights and zero biases, initialised from ``seed``."""
    gen = torch.Generator().manual_seed(seed)
    layers: list[nn.Module] = []
    sizes = (n_in, *hidden, n_out)
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        lin = nn.Linear(a, b)
        std = (2.0 / (a + b)) ** 0.5
        with torch.no_grad():
            lin.weight.copy_(torch.randn(b, a, generator=gen) * std)
            lin.bias.zero_()
        layers.append(lin)
        if i < len(sizes) - 2:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


DATA_SOURCES = ("truth", "perception")
WEIGHTS_PATH_VAR = "PHYPLAN_SKILL_WEIGHTS"


def weights_search_path() -> list[Path]:
    """The folders :envvar:`PHYPLAN_SKILL_WEIGHTS` names, in order (empty entries skipped)."""
    return [Path(p).expanduser() for p in os.environ.get(WEIGHTS_PATH_VAR, "").split(os.pathsep) if p]


class NetworkSkill(Skill):
    """A learned skill. ``weights="shipped"`` loads the package's weights for ``variant``, trained on ``data``:
    the fine simulator's ground truth, or what a camera perceives of its rollouts; ``None`` starts untrained."""

    variants: ClassVar[tuple[str, ...]] = VARIANTS
    hidden: ClassVar[tuple[int, ...]] = (48, 48, 48)
    time_input: ClassVar[str | None] = None
    net_outputs: ClassVar[int | None] = None  # width of the raw network output; default len(outputs)
    weights_dir: ClassVar[Path | None] = None
    #: inputs sampled just outside the training range, for the extrapolation benchmark
    extrapolation_ranges: ClassVar[dict[str, tuple[float, float]]] = {}
    default_rollouts: ClassVar[int] = 100  # rollouts the shipped weights were trained on
    eps: ClassVar[float] = 1.0  # weight of the physics loss in the pinn variant
    #: the training data: a :class:`phyplan.pinn.source.Rollouts` (a scene and what to measure), or None where
    #: the class overrides :meth:`_generate`
    source: ClassVar[Any] = None
    steps: ClassVar[int] = 2000  # Adam steps of `phyplan skills train` (its --steps overrides them)
    lbfgs_steps: ClassVar[int] = 500  # L-BFGS iterations after Adam (--lbfgs-steps)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.weights_dir is None and "weights_dir" not in cls.__dict__:
            module = sys.modules.get(cls.__module__)
            where = getattr(module, "__file__", None)
            if where and cls.id:  # by default, the weights/ folder beside the skill's module
                cls.weights_dir = Path(where).parent / "weights"

    def __init__(
        self,
        variant: str = "pinn",
        weights: str | Path | None = "shipped",
        gravity: float = 9.8,
        seed: int = 0,
        data: str = "truth",
    ):
        if data not in DATA_SOURCES:
            raise ValueError(f"skill {self.id!r}: data must be one of {list(DATA_SOURCES)}, not {data!r}")
        if variant not in self.variants:
            raise ValueError(f"skill {self.id!r} has variants {list(self.variants)}, not {variant!r}")
        if variant == "physics" and not self.has_physics():
            raise ValueError(f"skill {self.id!r} is data-driven: it has no physics-only variant")
        self.variant = variant
        self.gravity = float(gravity)
        self.seed = seed
        self.net = mlp(len(self.inputs), self.net_outputs or len(self.outputs), self.hidden, seed)
        self.net.requires_grad_(False)  # inference by default; the trainer switches gradients on while it fits
        self.output_scale = torch.ones(len(self.outputs))
        self.training: dict[str, Any] = {}
        self._lo = torch.tensor([self.input_ranges[n][0] for n in self.inputs])
        self._hi = torch.tensor([self.input_ranges[n][1] for n in self.inputs])
        self._t = self.inputs.index(self.time_input) if self.time_input else None
        hint = None
        if weights == "shipped":
            weights = self.find_weights(variant, data)
            flag = " --perception" if data == "perception" else ""
            hint = f"regenerate it with `phyplan skills train --skill {self.id} --variant {variant}{flag}`"
            if data == "perception":
                hint += ", or plan with the ground-truth-trained skills (planner option skill_data=truth)"
        if weights is not None:
            meta, state = self._read(Path(weights), hint)
            config = meta.get("config", {})
            if config.get("variant") != variant:
                raise WeightsError(f"{weights}: holds variant {config.get('variant')!r}, not {variant!r}")
            self._restore(Path(weights), config, state)

    @classmethod
    def shipped_weights(cls, variant: str, data: str = "truth") -> Path:
        """The package's weights file for ``variant`` trained on ``data`` (perception: in ``perception/``)."""
        if cls.weights_dir is None:
            raise WeightsError(
                f"skill {cls.id!r} has no weights folder (its class sets weights_dir = None); train it with "
                f"`phyplan skills train --skill {cls.id} --out DIR` and put DIR on PHYPLAN_SKILL_WEIGHTS"
            )
        folder = cls.weights_dir / "perception" if data == "perception" else cls.weights_dir
        return folder / f"{cls.id}-{variant}.pt"

    @classmethod
    def find_weights(cls, variant: str, data: str = "truth") -> Path:
        """The weights file a run loads: the first folder of the search path :envvar:`PHYPLAN_SKILL_WEIGHTS`
        (folders separated by ``os.pathsep``, e.g. those ``phyplan skills train --out`` wrote) that holds
        ``<id>-<variant>.pt``, else the skill's own weights (:meth:`shipped_weights`)."""
        name = f"{cls.id}-{variant}.pt"
        for folder in weights_search_path():
            found = folder / "perception" / name if data == "perception" else folder / name
            if found.is_file():
                return found
        return cls.shipped_weights(variant, data)

    @classmethod
    def has_physics(cls) -> bool:
        return cls.physics is not NetworkSkill.physics

    # -- the problem a subclass states ------------------------------------------------------------------
    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Network inputs; by default each input mapped from its training range to [-1, 1]."""
        return 2 * (x - self._lo) / (self._hi - self._lo) - 1

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        """Outputs from inputs and the raw network output; by default the network output itself."""
        return n

    def physics(self, x: torch.Tensor, y: torch.Tensor, dy: torch.Tensor | None) -> torch.Tensor:
        """Residual of the governing equations, (B, k), scaled to order one."""
        raise NotImplementedError

    @classmethod
    def generate(
        cls, rollouts: int, seed: int, ranges: Mapping[str, tuple[float, float]] | None = None, simulator: Any = None
    ) -> Dataset:
        """Training data from ``rollouts`` fine-simulator rollouts, inputs drawn from ``seed`` within the training
        range (or ``ranges`` where given, e.g. just outside it for extrapolation)."""
        try:
            return cls._generate(
                rollouts, np.random.default_rng(seed), {**cls.input_ranges, **(ranges or {})}, seed, simulator
            )
        except SimulationError as exc:
            raise SimulationError(f"skill {cls.id!r}: {exc} (give more rollouts, or check the simulator)") from None

    @classmethod
    def _generate(
        cls,
        rollouts: int,
        rng: np.random.Generator,
        ranges: Mapping[str, tuple[float, float]],
        seed: int,
        simulator: Any,
    ) -> Dataset:
        """The rollouts and their measurement (by default, from the class's ``source``); ``seed`` only labels the
        dataset. Override it for data a :class:`~phyplan.pinn.source.Rollouts` cannot describe."""
        if cls.source is None:
            raise NotImplementedError(
                f"skill {cls.id!r} has no training data: set `source = Rollouts(scene, measure)` or override _generate"
            )
        return cls.source.generate(cls, rollouts, rng, ranges, seed, simulator)

    # -- the Skill interface ----------------------------------------------------------------------------
    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.to(torch.float32)
        return self.ansatz(x, self.net(self.features(x)))

    def _infer(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`_forward` for inference: layer by layer, without the modules' call machinery, each activation in
        place, and tanh as 1 - 2 / (exp(2x) + 1), which torch's CPU kernels run in about 60% of the time of its
        tanh (equal within 2e-7). Each of its steps gives an element the same value wherever the element lies in a
        tensor (torch's sigmoid does not: a row's answer would depend on the rows beside it)."""
        x = x.to(torch.float32)
        y = self.features(x)
        fresh = False  # whether ``y`` is this pass's own tensor (an activation may overwrite it)
        for layer in self.net:
            if type(layer) is nn.Linear:
                y, fresh = torch.nn.functional.linear(y, layer.weight, layer.bias), True
            elif type(layer) is nn.Tanh and fresh:
                y = y.mul_(2.0).exp_().add_(1.0).reciprocal_().mul_(-2.0).add_(1.0)
            else:
                y, fresh = layer(y), False
        return self.ansatz(x, y)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Batched prediction; warns with OutOfRangeWarning for rows outside the training range."""
        outside = self._outside(x)
        if bool(outside.any()):
            cols = [self.inputs[i] for i in outside.any(dim=0).nonzero().flatten().tolist()]
            warnings.warn(
                f"skill {self.id!r}: {int(outside.any(dim=1).sum())} of {len(x)} queries lie outside the training "
                f"range in {cols} ({ {c: self.input_ranges[c] for c in cols} }); predictions there are extrapolated",
                OutOfRangeWarning,
                stacklevel=2,
            )
        return super().forward(x)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Batched prediction on a numpy array (for skill chains), silent outside the training range.

        A chain asks about states it cannot choose (e.g. the speed a hit produced); outside the training range
        the skill's own extrapolation answers (its hard-constrained ansatz keeps that close to the physics), and
        the chain logs such queries (:meth:`phyplan.compose.world.PieceBatch.query`); :meth:`in_range` tells them
        beforehand. Nothing is clamped.
        """
        own = type(self)._forward is _NETWORK_FORWARD  # a forward pass of a subclass's own (or patched) answers
        with torch.inference_mode():
            y = (self._infer if own else self._forward)(torch.as_tensor(x, dtype=torch.float32))
        out = y.numpy().astype(np.float64)
        if not np.isfinite(out).all():  # the chain's next step would carry it on silently
            row = int(np.argwhere(~np.isfinite(out))[0, 0])
            raise PhyPlanError(f"skill {self.id!r} predicted a non-finite value for input row {row}: {x[row].tolist()}")
        return out

    @property
    def trained_ranges(self) -> dict[str, tuple[float, float]]:
        """The input ranges the training data covered: ``input_ranges``, or wider for weights trained with
        ``phyplan skills train --cover`` (which records them in the weights' ``training.ranges``)."""
        wider = self.training.get("ranges") or {}
        return {k: tuple(wider.get(k, v)) for k, v in self.input_ranges.items()}  # type: ignore[misc]

    def _outside(self, x: torch.Tensor) -> torch.Tensor:
        return (x < self._lo - 1e-6) | (x > self._hi + 1e-6)

    def in_range(self, x: torch.Tensor) -> torch.Tensor:
        """A (B,) mask: True where a query is finite and inside the training range."""
        return ~self._outside(x).any(dim=1) & x.isfinite().all(dim=1)

    def residual(self, x: torch.Tensor) -> torch.Tensor | None:
        if not self.has_physics():
            return None
        x = x.to(torch.float32)
        if self._t is None:
            return self.physics(x, self._forward(x), None)
        tangent = torch.zeros_like(x)
        tangent[:, self._t] = 1.0
        y, dy = torch.func.jvp(self._forward, (x,), (tangent,))[:2]
        return self.physics(x, y, dy)

    def parameters(self) -> Any:
        return self.net.parameters()

    def config(self) -> dict[str, Any]:
        return {
            "variant": self.variant,
            "hidden": list(self.hidden),
            "gravity": self.gravity,
            "seed": self.seed,
            "input_ranges": {k: list(v) for k, v in self.input_ranges.items()},
            "output_scale": self.output_scale.tolist(),
            "training": self.training,
        }

    def state_dict(self) -> dict[str, torch.Tensor]:
        return self.net.state_dict()

    @classmethod
    def from_config(cls, config: dict[str, Any], state: dict[str, torch.Tensor]) -> Skill:
        skill = cls(
            variant=config.get("variant", "pinn"),
            weights=None,
            gravity=config.get("gravity", 9.8),
            seed=config.get("seed", 0),
        )
        skill._restore(None, config, state)
        return skill

    def _restore(self, path: Path | None, config: dict[str, Any], state: dict[str, torch.Tensor]) -> None:
        where = str(path) if path is not None else f"skill {self.id!r}"
        try:
            self._restore_checked(where, config, state)
        except (TypeError, AttributeError, ValueError, KeyError) as exc:  # a config field of the wrong type
            raise WeightsError(f"{where}: corrupt weights config ({type(exc).__name__}: {exc})") from None

    def _restore_checked(self, where: str, config: dict[str, Any], state: dict[str, torch.Tensor]) -> None:
        if list(config.get("hidden", [])) != list(self.hidden):
            raise WeightsError(
                f"{where}: hidden layers {config.get('hidden')} do not match the code's {list(self.hidden)}"
            )
        ranges = {k: tuple(v) for k, v in config.get("input_ranges", {}).items()}
        if ranges != {k: tuple(v) for k, v in self.input_ranges.items()}:
            raise WeightsError(f"{where}: trained on input ranges {ranges}, but the code declares {self.input_ranges}")
        try:
            self.net.load_state_dict(state)
            self.output_scale = torch.tensor(config["output_scale"], dtype=torch.float32).reshape(len(self.outputs))
            self.gravity = float(config.get("gravity", self.gravity))
        except (RuntimeError, TypeError, KeyError, ValueError) as exc:
            raise WeightsError(f"{where}: does not fit the network ({type(exc).__name__}: {exc})") from None
        self.training = dict(config.get("training", {}))

    def estimate_latents(
        self,
        x: torch.Tensor,
        observed: dict[str, torch.Tensor],
        latents: dict[str, tuple[float, float]] | None = None,
        *,
        candidates: int = 256,
        steps: int = 60,
        restarts: int = 3,
    ) -> dict[str, float]:
        """Estimate input parameters that are constant over an observation (e.g. friction) from observed outputs.

        ``x`` holds the query rows (the latent columns' values are ignored), ``observed`` maps output names to
        (B,) observed values, ``latents`` maps the input names to estimate to the range to search (default: the
        skill's ``latents`` over their ``input_ranges``). The fit minimises
        the squared error between the skill's predictions and the observation: a batched search over
        grid of ``candidates`` points, then L-BFGS through the skill from the best ``restarts`` of them.
        """
        if latents is None:
            latents = {n: self.input_ranges[n] for n in self.latents}
        if not latents:
            raise PhyPlanError(f"skill {self.id!r} has no latent parameters to estimate")
        cols = [self.inputs.index(n) for n in latents]
        outs = [self.outputs.index(n) for n in observed]
        target = torch.stack([observed[n].to(torch.float32) for n in observed], dim=1)
        lo = torch.tensor([latents[n][0] for n in latents], dtype=torch.float32)
        hi = torch.tensor([latents[n][1] for n in latents], dtype=torch.float32)
        scale = target.abs().mean(dim=0).clamp_min(1e-6)

        def loss_of(values: torch.Tensor) -> torch.Tensor:  # values: (K, n_latents) -> (K,)
            k, b = len(values), len(x)
            rows = x.to(torch.float32).repeat(k, 1)
            rows[:, cols] = values.repeat_interleave(b, dim=0)
            pred = self._forward(rows)[:, outs].reshape(k, b, len(outs))
            return (((pred - target) / scale) ** 2).mean(dim=(1, 2))

        side = max(2, round(candidates ** (1 / len(cols))))  # a regular grid over the box of ranges
        axes = torch.meshgrid(*[torch.linspace(0, 1, side)] * len(cols), indexing="ij")
        grid = torch.stack([a.flatten() for a in axes], dim=1)
        with torch.no_grad():
            starts = grid[torch.argsort(loss_of(lo + grid * (hi - lo)))[:restarts]]
        best, best_loss = lo + starts[0] * (hi - lo), math.inf
        for start in starts:  # refine the best few grid points by L-BFGS, keep the best fit
            u = torch.logit(start.clamp(1e-3, 1 - 1e-3)).clone().requires_grad_(True)
            opt = torch.optim.LBFGS([u], lr=1.0, max_iter=steps, line_search_fn="strong_wolfe")

            def closure(u: torch.Tensor = u, opt: torch.optim.LBFGS = opt) -> torch.Tensor:
                opt.zero_grad()
                loss = loss_of(lo + torch.sigmoid(u)[None] * (hi - lo))[0]
                loss.backward()
                return loss

            opt.step(closure)
            with torch.no_grad():
                value = lo + torch.sigmoid(u) * (hi - lo)
                loss = float(loss_of(value[None])[0])
            if loss < best_loss:
                best, best_loss = value, loss
        return {n: float(v) for n, v in zip(latents, best, strict=True)}


#: the network's own forward pass: where a skill keeps it, :meth:`NetworkSkill.predict` answers with the lighter
#: :meth:`~NetworkSkill._infer`
_NETWORK_FORWARD = NetworkSkill._forward
