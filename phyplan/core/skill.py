"""The Skill interface: a batched, named model of one physical interaction (throw, slide, swing, ...)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar

from phyplan.core.errors import PhyPlanError, WeightsError
from phyplan.core.weights import load_weights, save_weights

if TYPE_CHECKING:
    import numpy as np
    import torch

    from phyplan.core.types import Track


class Skill(ABC):
    """Predicts named outputs from named inputs for a whole batch at once: ``(B, n_in) -> (B, n_out)``.

    ``residual`` returns the governing equation's residual at the inputs (zero where the physics holds),
    or ``None`` for a data-driven skill. ``config`` and ``state_dict`` are what :meth:`save` writes: a JSON
    config beside a tensor file, both replaced atomically and read back with ``weights_only=True``.
    """

    id: ClassVar[str] = ""
    version: ClassVar[int] = 1
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[str, ...]] = ()
    #: the range of each input the skill is meant for (its training range for a learned skill)
    input_ranges: ClassVar[dict[str, tuple[float, float]]] = {}
    #: inputs that are hidden physical parameters (a learned skill recovers them from observed outputs)
    latents: ClassVar[tuple[str, ...]] = ()
    #: for chaining: the scene must hold an object of one of these types (e.g. a pendulum to swing)
    needs: ClassVar[tuple[str, ...]] = ()
    #: for chaining: one of these skills must come earlier in the chain (e.g. a swing before a hit)
    follows: ClassVar[tuple[str, ...]] = ()
    #: (object type, property) pairs that :meth:`infer` estimates from an observed track
    infers: ClassVar[tuple[tuple[str, str], ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Check the declaration when the class is defined: ``inputs`` may be a mapping {name: (low, high)}, e.g.
        from :func:`ranges` (it becomes ``inputs`` and ``input_ranges``), and every name the class gives (ranges,
        latents) is one of its inputs; a mistake is a PhyPlanError naming the skill."""
        super().__init_subclass__(**kwargs)
        if isinstance(cls.__dict__.get("inputs"), Mapping):
            ranges = cls.__dict__["inputs"]
            cls.inputs = tuple(ranges)
            cls.input_ranges = {k: (float(v[0]), float(v[1])) for k, v in ranges.items()}
        if cls.inputs:
            declaration_errors(cls)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Evaluate a batch; raises PhyPlanError on a wrong shape or a non-finite prediction."""
        if x.ndim != 2 or x.shape[1] != len(self.inputs):
            raise PhyPlanError(
                f"skill {self.id!r}: expected inputs of shape (B, {len(self.inputs)}) for {list(self.inputs)}, "
                f"got {tuple(x.shape)}"
            )
        y = self._forward(x)
        if not bool(y.isfinite().all()):
            row = int((~y.isfinite()).any(dim=1).nonzero()[0, 0])
            raise PhyPlanError(
                f"skill {self.id!r} predicted a non-finite value for input row {row}: "
                f"{dict(zip(self.inputs, x[row].tolist(), strict=True))}"
            )
        return y

    @abstractmethod
    def _forward(self, x: torch.Tensor) -> torch.Tensor: ...

    def residual(self, x: torch.Tensor) -> torch.Tensor | None:
        """Residual of the governing equations at ``x``; ``None`` for a data-driven skill."""
        return None

    def compose(self, world: Any, batch: Any, rows: np.ndarray) -> None:
        """Advance the pieces in ``rows`` through this skill: one step of a coarse simulator's skill chain.

        Read the scene from ``world`` (a :class:`phyplan.compose.world.World`), move the pieces in ``batch`` (a
        :class:`phyplan.compose.world.PieceBatch`; both belong to the composition package, which core does not import:
        a composing skill annotates its override with them) and mark those that land; :mod:`phyplan.compose.motion`
        has the common motions. A skill without this method can be trained and queried but not chained.
        """
        raise NotImplementedError(f"skill {self.id!r} cannot be chained: it does not implement compose()")

    def infer(self, world: Any, track: Track) -> dict[tuple[str, str], float]:
        """Estimate scene properties, {(object, property): value}, from the part of an observed piece track that
        this skill models (e.g. a slide's friction). Skills that infer nothing return {}."""
        return {}

    def config(self) -> dict[str, Any]:
        """Everything needed to rebuild this skill besides its tensors (JSON-serialisable)."""
        return {}

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The skill's tensors (empty for an analytic skill)."""
        return {}

    @classmethod
    def from_config(cls, config: dict[str, Any], state: dict[str, torch.Tensor]) -> Skill:
        """Rebuild a skill from what :meth:`save` wrote."""
        if state:
            raise WeightsError(f"skill {cls.id!r} has no tensors but the file holds {sorted(state)}")
        return cls(**config)

    def save(self, path: str | Path) -> None:
        """Write ``path`` (tensors) and ``path.json`` (config), each atomically."""
        meta = {
            "skill": self.id,
            "version": self.version,
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "config": self.config(),
        }
        save_weights(path, meta, self.state_dict())

    @classmethod
    def _read(cls, path: Path, hint: str | None = None) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
        """The config and tensors :meth:`save` wrote; every failure names the file and what was wrong (and
        ``hint``, how to regenerate it, where the file is missing)."""
        expected = {"skill": cls.id, "version": cls.version, "inputs": list(cls.inputs), "outputs": list(cls.outputs)}
        return load_weights(path, expected, hint=hint)

    @classmethod
    def load(cls, path: str | Path) -> Skill:
        """Read what :meth:`save` wrote; every failure names the file and what was wrong."""
        path = Path(path)
        meta, state = cls._read(path)
        try:
            return cls.from_config(meta.get("config", {}), state)
        except WeightsError:
            raise
        except Exception as exc:
            raise WeightsError(f"{path}: weights do not match skill {cls.id!r} ({exc})") from None
def ranges(**named: tuple[float, float]) -> Mapping[str, tuple[float, float]]:
    """A skill's inputs with their ranges, in order: ``inputs = ranges(t=(0, 3), v0=(0.2, 4.5))``."""
    return MappingProxyType({k: (float(lo), float(hi)) for k, (lo, hi) in named.items()})


def declaration_errors(cls: type[Skill]) -> None:
    """Raise a PhyPlanError naming the skill class for names its declaration gets wrong."""
    who = f"skill {cls.id!r} ({cls.__module__}.{cls.__qualname__})"
    inputs = tuple(cls.inputs)

    def unknown(names: Any, what: str) -> None:
        wrong = [n for n in names if n not in inputs]
        if wrong:
            raise PhyPlanError(f"{who}: {what} names {wrong}, which are not among its inputs {list(inputs)}")

    for names, what in ((cls.inputs, "inputs"), (cls.outputs, "outputs")):
        if len(set(names)) != len(names):
            raise PhyPlanError(f"{who}: {what} {list(names)} repeat a name")
    unknown(cls.input_ranges, "input_ranges")
    missing = [n for n in inputs if n not in cls.input_ranges]
    if missing:
        raise PhyPlanError(f"{who}: input_ranges gives no (low, high) for inputs {missing}")
    for name, (lo, hi) in cls.input_ranges.items():
        if not lo <= hi:
            raise PhyPlanError(f"{who}: input_ranges[{name!r}] = ({lo}, {hi}); expected low <= high")
    unknown(cls.latents, "latents")
    for attr in ("time_input",):
        value = getattr(cls, attr, None)
        if value is not None:
            unknown([value], attr)
    unknown(getattr(cls, "extrapolation_ranges", {}), "extrapolation_ranges")
