"""The Simulator interface: a batch of actions in, a batch of outcomes out."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import ClassVar, Literal, Protocol

import numpy as np

from phyplan.core.errors import SimulationError
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome


class CameraLike(Protocol):
    """What a :class:`Studio` films through: a calibrated pinhole camera (OpenGL's conventions), of which
    :class:`phyplan.perception.calibration.Camera` is the one implementation (core does not import perception)."""

    @property
    def name(self) -> str: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def near(self) -> float: ...
    @property
    def far(self) -> float: ...
    @property
    def rotation(self) -> np.ndarray: ...  # (3, 3) world -> camera
    @property
    def position(self) -> np.ndarray: ...  # (3,) the optical centre in the world
    def view_matrix(self) -> list[float]: ...
    def projection_matrix(self) -> list[float]: ...
    def depth_from_buffer(self, buffer: np.ndarray) -> np.ndarray: ...
    def add_noise(
        self, rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator | None
    ) -> tuple[np.ndarray, np.ndarray]: ...


class Studio(ABC):
    """A task's scene set up for cameras: built for a context (and an action), its bodies posed where a rollout's
    tracks put them, filmed as RGB-D frames. What perception films through (:class:`phyplan.perception.Perceiver`);
    a simulator that can draw offers one (:meth:`Simulator.studio`)."""

    @abstractmethod
    def stage(self, context: Context, action: np.ndarray | None = None) -> None:
        """Build the scene of ``context`` as ``action`` sets it up (None: before anything is placed)."""

    @abstractmethod
    def pose(self, positions: Mapping[str, np.ndarray]) -> None:
        """Put bodies where a track says: a pendulum by its bob's position, anything else by its base position.
        Names the scene has no body for (a robot's links, say) are not drawn and are skipped."""

    @abstractmethod
    def capture(self, camera: CameraLike, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The staged scene through ``camera``: RGB (H, W, 3) uint8 and depth (H, W) float32 metres along the
        optical axis, with the camera's noise drawn from ``rng``. Nothing else: no segmentation, no poses."""

    def close(self) -> None:
        """Release the renderer. Safe to call twice."""

    def __enter__(self) -> Studio:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Simulator(ABC):
    """Turns a (B, n) batch of actions for one context into B outcomes.

    The fine simulator (pybullet) and the coarse one (composed skill networks) implement the same
    interface. Subclasses implement :meth:`_rollout`; :meth:`rollout` checks the actions first.
    """

    id: ClassVar[str] = ""
    fidelity: ClassVar[Literal["fine", "coarse"]] = "fine"
    #: True where tracks are a camera's observations (positions at frame times, velocities differentiated from
    #: them, gaps where unseen) rather than the simulator's own state at every step; data generators measure
    #: events (impacts, hits) from such tracks by fitting free flight to the frames either side
    observed: ClassVar[bool] = False

    def rollout(self, task: Task, context: Context, actions: Sequence[float] | np.ndarray) -> list[Outcome]:
        """Simulate each action from the context's initial state; actions are checked against the bounds."""
        batch = task.check_actions(actions)
        outcomes = self._rollout(task, context, batch)
        who = f"simulator {self.id or type(self).__name__!r}"
        if not isinstance(outcomes, Sequence) or len(outcomes) != len(batch):
            got = f"{len(outcomes)} outcomes" if isinstance(outcomes, Sequence) else f"a {type(outcomes).__name__}"
            raise SimulationError(f"{who} returned {got} for {len(batch)} actions")
        for i, o in enumerate(outcomes):
            if not isinstance(o, Outcome):
                raise SimulationError(f"{who} returned a {type(o).__name__} for action {i}; expected an Outcome")
            try:
                landing = np.asarray(o.landing, dtype=np.float64)
                ok = landing.shape == (3,) and bool(np.isfinite(landing).all()) and math.isfinite(o.time)
            except (TypeError, ValueError, OverflowError):
                ok = False
            if not ok or not isinstance(o.event, LandingEvent):
                raise SimulationError(
                    f"{who} returned landing {o.landing!r:.200}, event {o.event!r:.40}, time {o.time!r:.40} for action "
                    f"{i}; expected 3 finite numbers, a LandingEvent and a finite time"
                )
        return outcomes

    @abstractmethod
    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]: ...

    def landings(self, task: Task, context: Context, actions: Sequence[float] | np.ndarray) -> np.ndarray:
        """Only the landing points, (B, 3): what a planner's inner loop needs. Override where it can be faster."""
        return np.array([o.landing for o in self.rollout(task, context, actions)])

    def prepare(self, task: Task) -> None:
        """Check that this simulator can run ``task`` and build what it needs, before any trial; raise if not."""

    def render(self, task: Task, context: Context, size: int = 64) -> np.ndarray:
        """A top-down RGB image (size, size, 3), uint8, of the scene before the robot acts (what an image-based
        planner sees). Simulators that cannot draw raise SimulationError."""
        raise SimulationError(f"simulator {self.id!r} cannot render images; use one that can, e.g. 'pybullet'")

    def studio(self, task: Task) -> Studio:
        """A :class:`Studio` for ``task``'s scene, for cameras. Simulators that cannot draw raise SimulationError."""
        raise SimulationError(f"simulator {self.id!r} cannot film a scene; use one that can, e.g. 'pybullet'")

    def infer_latents(self, task: Task, context: Context, action: np.ndarray, outcome: Outcome) -> dict[str, float]:
        """Estimates of the task's latent parameters from one observed outcome; {} if this simulator cannot."""
        return {}

    def close(self) -> None:
        """Release clients and worker processes. Safe to call twice."""

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
