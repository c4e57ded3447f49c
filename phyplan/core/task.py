"""A task: a validated task file plus its action space, context sampler and scoring."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from phyplan.core.errors import PhyPlanError
from phyplan.core.space import ActionParam, ActionSpace
from phyplan.core.types import Context, Outcome, Score

_CONTEXT_STREAM = 0x7A5C  # keeps context draws independent of any other use of the same seed
MIN_INIT_DISTANCE = 1e-3  # m: a goal closer to the piece's start makes r = 1 - d / d_init meaningless
_GOAL_DRAWS = 100


class TaskSpecLike(Protocol):
    """What a task file holds, as a :class:`Task` and plugins read it; :class:`phyplan.taskfile.schema.TaskSpec` is
    the one implementation (core does not import the schema: :func:`phyplan.taskfile.task.load_task` builds tasks).
    The nested specs (objects, actions, context sampler, ...) are read by attribute."""

    name: str
    description: str
    piece: str
    goal: str
    skill_weights: str | None
    physics: Any
    objects: Any
    actions: Any
    context: Any
    latents: Any
    ignore_collisions: Any
    skills: Any
    scoring: Any
    robots: Any
    cameras: Any

    @property
    def skill_ids(self) -> list[str]: ...
    def object(self, name: str) -> Any: ...
    def model_dump_json(self) -> str: ...  # the canonical JSON: a task's identity in run.json


class Task:
    """One physical reasoning task, built from a validated task file (:class:`TaskSpecLike`).

    Contexts depend on ``(seed, index)`` alone, so every planner given the same seed sees the same contexts,
    and asking for more contexts extends the list without changing the first ones.
    """

    def __init__(self, spec: TaskSpecLike, source: str = "<memory>"):
        self.spec = spec
        self.source = source
        self.action_space = ActionSpace(
            tuple(ActionParam(a.name, a.object, a.mode, a.low, a.high, a.unit, a.description) for a in spec.actions)
        )
        piece = spec.object(spec.piece)
        self.piece_start: tuple[float, float, float] = tuple(map(float, piece.position))  # type: ignore[assignment]
        self.goal_size = tuple(spec.object(spec.goal).size)

    @property
    def id(self) -> str:
        return self.spec.name

    def __repr__(self) -> str:
        return f"Task({self.id!r}, source={self.source!r})"

    def context(self, seed: int, index: int) -> Context:
        """The ``index``-th context drawn from ``seed``."""
        rng = np.random.default_rng([_CONTEXT_STREAM, seed, index])
        start = self.piece_start
        for _ in range(_GOAL_DRAWS):  # a goal on the piece's start is drawn again (its reward is undefined)
            goal_xy = self.spec.context.goal.sample(rng)
            init_distance = float(math.hypot(goal_xy[0] - start[0], goal_xy[1] - start[1]))
            if init_distance >= MIN_INIT_DISTANCE:
                break
        else:
            raise PhyPlanError(
                f"{self.source}: context.goal: {_GOAL_DRAWS} goals drawn for seed {seed}, context {index} all lie "
                f"within {MIN_INIT_DISTANCE} m of the piece's start {start[:2]}, where the reward "
                "1 - d/d_init is undefined; move the goal sampler's region away from the piece"
            )
        goal_z = float(self.spec.object(self.spec.goal).z)
        latents = {lat.name: float(rng.uniform(lat.low, lat.high)) for lat in self.spec.latents}
        return Context(
            index=index,
            goal=(float(goal_xy[0]), float(goal_xy[1]), goal_z),
            piece_start=start,
            init_distance=init_distance,
            latents=latents,
        )

    def contexts(self, seed: int, n: int) -> list[Context]:
        return [self.context(seed, i) for i in range(n)]

    def score(self, context: Context, outcome: Outcome) -> Score:
        """Reward r = 1 - d_final / d_init at the landing point; success if it lies in the goal's footprint."""
        dx = outcome.landing[0] - context.goal[0]
        dy = outcome.landing[1] - context.goal[1]
        distance = math.hypot(dx, dy)
        hx, hy = self.goal_size[0] / 2, self.goal_size[1] / 2
        return Score(
            reward=1.0 - distance / context.init_distance,
            distance=distance,
            success=abs(dx) <= hx and abs(dy) <= hy,
        )

    def nominal_latents(self) -> dict[str, float]:
        """Each latent parameter's value in the task file: a planner's prior guess before it has observed any."""
        return {lat.name: float(getattr(self.spec.object(lat.object), lat.property)) for lat in self.spec.latents}

    def check_actions(self, actions: Sequence[float] | np.ndarray, who: str | None = None) -> np.ndarray:
        """Actions as a (B, n) array within bounds, or an ActionError naming the parameter (and ``who``)."""
        return self.action_space.check(actions, who=f"{who}: {self.id} action" if who else f"{self.id} action")
