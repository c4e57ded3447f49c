"""Experiment files: tasks × planners × seeds × contexts × trials, validated like task files.

    name: paper
    tasks: [launch, slide, bounce, bridge]
    planners:
      - phyplan                                   # a planner plugin id
      - {id: hifi-mcts, contexts: 5}              # fewer contexts for a slow planner
      - {id: phyplan, name: phyplan-k10, options: {iterations: 10}}
    contexts: 50
    trials: 5
    seeds: [0]

The unit of work is an :class:`Episode`: one (task, planner, seed, context) of ``trials`` real trials. Episodes
are independent and seeded, so their results do not depend on which process runs them or in what order.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BeforeValidator, Field, field_validator

from phyplan.core.errors import TaskFileError, UnknownPluginError
from phyplan.taskfile.schema import PluginId, _Strict, read_yaml, validate_model

if TYPE_CHECKING:
    from phyplan.core.registry import Registry

KIND = "experiment file"
PositiveInt = Annotated[int, Field(gt=0)]


def _entry(value: Any) -> Any:
    return {"id": value} if isinstance(value, str) else value


class PlannerEntry(_Strict):
    """One planner of the comparison: a plugin id, the label its results carry, its options."""

    id: PluginId
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")] | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    contexts: PositiveInt | None = None  # overrides the experiment's, e.g. for a slow planner

    @property
    def label(self) -> str:
        return self.name or self.id


class Experiment(_Strict):
    """What ``phyplan bench`` runs."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")]
    description: str = ""
    tasks: Annotated[list[str], Field(min_length=1)]
    planners: Annotated[list[Annotated[PlannerEntry, BeforeValidator(_entry)]], Field(min_length=1)]
    contexts: PositiveInt = 50
    trials: PositiveInt = 5
    seeds: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1)] = Field(default_factory=lambda: [0])
    simulator: PluginId = "pybullet"
    simulator_options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("planners")
    @classmethod
    def _unique_planners(cls, planners: list[PlannerEntry]) -> list[PlannerEntry]:
        _unique([p.label for p in planners], "planner names (give a repeated planner a `name`)")
        return planners

    @field_validator("tasks", "seeds")
    @classmethod
    def _unique_values(cls, values: list[Any]) -> list[Any]:
        _unique(values, "entries")
        return values


def _unique(values: list[Any], what: str) -> None:
    twice = sorted({v for v in values if values.count(v) > 1})
    if twice:
        raise ValueError(f"{what} must be unique; found {twice} more than once")


@dataclass(frozen=True)
class Episode:
    """One (task, planner, seed, context) episode of ``trials`` real trials."""

    task: str
    planner: str  # the label
    planner_id: str
    seed: int
    context: int
    trials: int
    options: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)
    simulator: str = "pybullet"
    simulator_options: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    @property
    def key(self) -> str:
        return f"{self.task}/{self.planner}/seed{self.seed}/context{self.context}"


def episodes(experiment: Experiment) -> list[Episode]:
    """Every episode of the experiment, ordered by seed and context, then task and planner: a sweep stopped early
    has run (nearly) the same contexts for every task and planner."""
    every = [
        Episode(
            task,
            p.label,
            p.id,
            seed,
            c,
            experiment.trials,
            dict(p.options),
            experiment.simulator,
            dict(experiment.simulator_options),
        )
        for task in experiment.tasks
        for p in experiment.planners
        for seed in experiment.seeds
        for c in range(p.contexts or experiment.contexts)
    ]
    return sorted(every, key=lambda e: (experiment.seeds.index(e.seed), e.context))  # stable: task, planner within


def _unknown(kind: str, name: str, known: list[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else f"; installed: {', '.join(known)}"
    return f"unknown {kind} {name!r}{hint}"


def load_experiment(path: str | Path, registry: Any = None) -> Experiment:
    """Read and validate an experiment file; plugins must be installed (tasks may also be task files).

    Schema problems and unknown plugins are reported together, in one error."""
    from phyplan.core.registry import get_registry

    data = read_yaml(path, KIND)
    reg = registry or get_registry()
    base = Path(path).parent
    problems: list[tuple[str, str]] = []
    try:
        experiment = validate_model(Experiment, data, str(path), KIND)
    except TaskFileError as exc:
        problems, experiment = list(exc.problems), None
    problems += [p for p in _unknown_plugins(data, reg, base) if p not in problems]
    if experiment is not None and not problems:
        problems += _option_problems(experiment, reg)
    if problems or experiment is None:
        raise TaskFileError(str(path), problems, KIND)
    # task files are named relative to the experiment file
    tasks = [str(base / t) if t not in reg.ids("task") and (base / t).is_file() else t for t in experiment.tasks]
    return experiment.model_copy(update={"tasks": tasks})


def check_options(
    kind: str, id: str, options: dict[str, Any], registry: Registry | None = None
) -> list[tuple[str, str]]:
    """(option, message) for each option of ``options`` that plugin ``id`` does not declare or that has a wrong value
    (the plugin's preset defaults included); empty if all are fine. Imports the plugin's class."""
    from phyplan.core.factory import options_model
    from phyplan.core.options import option_problems
    from phyplan.core.registry import get_registry

    reg = registry or get_registry()
    cls = reg.load(kind, id)
    if not isinstance(cls, type):
        return []
    return option_problems(options_model(cls, kind), {**reg.get(kind, id).options, **options})[1]


def _option_problems(experiment: Experiment, reg: Any) -> list[tuple[str, str]]:
    """Options that a planner or the simulator does not declare, or whose values are wrong: found before a sweep."""
    from phyplan.core.errors import PluginLoadError

    wanted = [(f"planners[{i}].options", "planner", p.id, p.options) for i, p in enumerate(experiment.planners)]
    wanted.append(("simulator_options", "simulator", experiment.simulator, experiment.simulator_options))
    problems = []
    for where, kind, pid, options in wanted:
        try:
            problems += [(f"{where}.{k}", f"{kind} {pid!r}: {m}") for k, m in check_options(kind, pid, options, reg)]
        except PluginLoadError as exc:
            problems.append((where, str(exc)))
    return problems


def _unknown_plugins(data: Any, reg: Any, base: Path) -> list[tuple[str, str]]:
    """The plugin ids the file names that are not installed, wherever the entry is well-formed enough to tell."""
    if not isinstance(data, dict):
        return []
    problems = []
    tasks = data.get("tasks")
    for i, task in enumerate(tasks if isinstance(tasks, list) else []):
        known = isinstance(task, str) and (task in reg.ids("task") or (base / task).is_file() or Path(task).is_file())
        if isinstance(task, str) and not known:
            problems.append((f"tasks[{i}]", _unknown("task", task, reg.ids("task")) + " (or a task file)"))
    planners = data.get("planners")
    for i, entry in enumerate(planners if isinstance(planners, list) else []):
        pid = entry if isinstance(entry, str) else entry.get("id") if isinstance(entry, dict) else None
        if isinstance(pid, str):
            try:
                reg.get("planner", pid)
            except UnknownPluginError:
                problems.append((f"planners[{i}].id", _unknown("planner", pid, reg.ids("planner"))))
    simulator = data.get("simulator", Experiment.model_fields["simulator"].default)
    if isinstance(simulator, str) and simulator not in reg.ids("simulator"):
        problems.append(("simulator", _unknown("simulator", simulator, reg.ids("simulator"))))
    return problems
