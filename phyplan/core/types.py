"""Value types that plugins exchange: contexts, tracks, outcomes, scores, observations and plan reports."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True, slots=True)
class Context:
    """One sampled instance of a task.

    ``goal`` and ``piece_start`` are observable; ``latents`` are the hidden physical parameters
    (e.g. table friction) that only a fine simulator may read. Planners get ``public()``.
    """

    index: int
    goal: tuple[float, float, float]
    piece_start: tuple[float, float, float]
    init_distance: float
    latents: Mapping[str, float] = field(default_factory=dict)

    def public(self) -> Context:
        """The context as a planner may see it: latent parameters removed."""
        return replace(self, latents={})

    def with_latents(self, latents: Mapping[str, float]) -> Context:
        """A copy conditioned on (estimated) latent parameters, e.g. for a coarse simulator."""
        return replace(self, latents=dict(latents))


@dataclass(frozen=True, slots=True)
class Track:
    """Positions and velocities of one body at the times of a rollout."""

    times: np.ndarray  # (n,)
    positions: np.ndarray  # (n, 3)
    velocities: np.ndarray  # (n, 3)


class LandingEvent(StrEnum):
    """How a rollout ended. The landing point is the piece's position at that moment."""

    CONTACT = "contact"  # the piece first touched one of the task's landing surfaces
    REST = "rest"  # the piece came to rest after it had moved
    TIMEOUT = "timeout"  # neither happened within the task's time limit


class RerunLoggable(Protocol):
    """A record that logs itself into a trial's Rerun recording (``rec``: a ``rerun.RecordingStream``)."""

    def log_to(self, rec: Any) -> None: ...


class ExecutionRecord(RerunLoggable, Protocol):
    """What robots did to carry out an action: the scene where they left it (name -> placed object, as
    :func:`phyplan.taskfile.scene.place` gives it) and when in their motion they released the piece (the rollout's
    time 0)."""

    def log_to(self, rec: Any, meshes: bool = True) -> None: ...
    @property
    def placed(self) -> Mapping[str, Any]: ...
    @property
    def release_time(self) -> float: ...


class SeenFrame(Protocol):
    """An RGB-D frame as the recording shows it: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) metres."""

    @property
    def rgb(self) -> np.ndarray: ...
    @property
    def depth(self) -> np.ndarray: ...


class SeenObject(Protocol):
    """A detected object: its position (world, m) and its box (u0, v0, u1, v1 in pixels)."""

    @property
    def position(self) -> np.ndarray: ...
    @property
    def box(self) -> tuple[int, int, int, int]: ...


class PerceptionStep(Protocol):
    """What a planner's camera showed in one perception step: the frame, the detections, the piece's track if a
    rollout was filmed (:class:`phyplan.perception.Seen`)."""

    @property
    def frame(self) -> SeenFrame: ...
    @property
    def detections(self) -> Mapping[str, SeenObject]: ...
    @property
    def track(self) -> Track | None: ...


@dataclass(frozen=True, slots=True)
class Outcome:
    """What one action did: the piece's track, where and how it landed, and other moving bodies."""

    piece: Track
    landing: tuple[float, float, float]
    event: LandingEvent
    time: float
    surface: str | None = None  # the landing surface touched, for CONTACT
    tracks: Mapping[str, Track] = field(default_factory=dict)  # other moving bodies, for logging
    # robot execution: the action as the arms carried it out (measured at release), where it may differ from
    # the commanded one, and what the arms did
    realised: np.ndarray | None = None
    execution: ExecutionRecord | None = None


@dataclass(frozen=True, slots=True)
class Score:
    """The task's score of one outcome: r = 1 - d_final / d_init, and whether it landed in the goal."""

    reward: float
    distance: float
    success: bool


@dataclass(frozen=True, slots=True)
class Observation:
    """What a planner learns after a real trial."""

    action: np.ndarray
    outcome: Outcome
    score: Score


@dataclass(frozen=True, slots=True)
class PlanReport:
    """What a planner considered for one trial, for logging: scored candidates, the chosen one, diagnostics."""

    candidates: np.ndarray  # (N, n) actions the planner's model evaluated
    values: np.ndarray  # (N,) the planner's value of each
    chosen: int  # index of the executed action among the candidates
    predicted_reward: float  # the model's reward for it, before any correction
    landings: np.ndarray | None = None  # (N, 3) the model's predicted landing points, if it predicts them
    images: Mapping[str, np.ndarray] = field(default_factory=dict)  # what the planner looked at, (H, W, 3) uint8
    scalars: Mapping[str, float] = field(default_factory=dict)  # e.g. gp_mean, gp_std
    latents: Mapping[str, float] = field(default_factory=dict)  # the planner's estimates of latent parameters
    predicted: Outcome | None = None  # the model's predicted outcome of the chosen action
    notes: str = ""  # what happened while planning, in words (e.g. a language model's unusable replies)
    perception: Mapping[str, PerceptionStep] = field(default_factory=dict)  # what the planner's camera showed
