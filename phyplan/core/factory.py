"""Build tasks, simulators, planners, skills and perception by plugin id.

A plugin's options are what its constructor declares: the keyword parameters of ``__init__`` (following ``**kwargs``
up the class hierarchy), typed by their annotations, or a pydantic model in the class attribute ``Options``. Options
given on the command line or in an experiment file are checked against them before anything runs: an unknown name is
refused with the closest declared one, a value of the wrong type (an int given 2.5, a float given nan or inf unless
declared ``Annotated[float, Field(allow_inf_nan=True)]``, a bool or a string where a number is declared) is refused,
and ``Field`` constraints in ``Annotated`` hints (``Annotated[int, Field(ge=0)]``) hold.
"""

from __future__ import annotations

import difflib
import inspect
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, create_model

from phyplan.core.errors import PluginLoadError, short_repr
from phyplan.core.planner import Planner
from phyplan.core.registry import Registry, get_registry
from phyplan.core.simulator import Simulator
from phyplan.core.skill import Skill
from phyplan.core.task import Task
from phyplan.perception.detection import Perception


def load_task(name_or_path: str | Path, registry: Registry | None = None) -> Task:
    """A task by plugin id (``bridge``) or by the path of a task file (``my_task.yaml``)."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or Path(text).is_file():
        return Task.from_file(text)
    return Task.from_file((registry or get_registry()).load("task", text))


_BASES = {"planner": Planner, "simulator": Simulator, "skill": Skill, "perception": Perception}
_POSITIONAL = {"planner": 1}  # arguments the factory passes before the options: a planner's task
_MAX_INT = 10**15


def options_model(cls: type, kind: str) -> type[BaseModel]:
    """The pydantic model of the options ``cls`` declares (see the module docstring)."""
    declared = getattr(cls, "Options", None)
    if isinstance(declared, type) and issubclass(declared, BaseModel):
        return declared
    fields: dict[str, Any] = {}
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        if klass is object or klass in _BASES.values():  # the interfaces take no options
            break
        try:
            params = list(inspect.signature(init).parameters.values())[1 + _POSITIONAL.get(kind, 0) :]
        except (TypeError, ValueError):
            break
        try:
            hints = typing.get_type_hints(init, include_extras=True)
        except Exception:  # an annotation that cannot be resolved here: that parameter is unchecked
            hints = {}
        for p in params:
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in fields:
                default = ... if p.default is p.empty else p.default
                fields[p.name] = (hints.get(p.name, Any), default)
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    config = ConfigDict(extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True)
    return create_model(f"{cls.__name__}Options", __config__=config, **fields)


def _option_problems(model: type[BaseModel], options: dict[str, Any]) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """The validated options (only those given), and (option, message) for each that is wrong."""
    declared = sorted(model.model_fields)
    problems: list[tuple[str, str]] = []
    for name in options:
        if name not in model.model_fields:
            close = difflib.get_close_matches(name, declared, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            listed = f"its options are: {', '.join(declared)}" if declared else "it takes no options"
            problems.append((name, f"unknown option; {hint}{listed}"))
    known = {k: v for k, v in options.items() if k in model.model_fields}
    try:
        values = model.model_validate(known)
    except ValidationError as exc:
        for err in exc.errors():
            if err["type"] == "extra_forbidden":
                continue
            where = ".".join(map(str, err["loc"])) or "?"
            if err["type"] == "missing":
                problems.append((where, "a required option is missing"))
            else:
                problems.append((where, f"{err['msg']}, found {short_repr(err.get('input'))}"))
        return {}, problems
    out = {k: getattr(values, k) for k in known}
    for k, given in known.items():
        got = out[k]
        numeric = isinstance(got, int | float) and not isinstance(got, bool)
        if numeric and isinstance(given, bool | str):
            problems.append((k, f"expected a number, found {short_repr(given)}"))
        elif isinstance(got, int) and not isinstance(got, bool) and abs(got) > _MAX_INT:
            problems.append(
                (k, f"expected an integer of magnitude at most {_MAX_INT:.0e}, found one of {got.bit_length()} bits")
            )
    return out, problems


def check_options(
    kind: str, id: str, options: dict[str, Any], registry: Registry | None = None
) -> list[tuple[str, str]]:
    """(option, message) for each option of ``options`` that plugin ``id`` does not declare or that has a wrong value
    (the plugin's preset defaults included); empty if all are fine. Imports the plugin's class."""
    reg = registry or get_registry()
    cls = reg.load(kind, id)
    if not isinstance(cls, type):
        return []
    return _option_problems(options_model(cls, kind), {**reg.get(kind, id).options, **options})[1]


def _build(kind: str, base: type, id: str, registry: Registry | None, *args: Any, **options: Any) -> Any:
    reg = registry or get_registry()
    cls = reg.load(kind, id)
    options = {**reg.get(kind, id).options, **options}  # a preset's defaults, overridden by the caller
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise PluginLoadError(f"{kind} {id!r}: target {reg.get(kind, id).target!r} is not a {base.__name__} subclass")
    options, problems = _option_problems(options_model(cls, kind), options)
    if problems:
        raise PluginLoadError(f"{kind} {id!r}: " + "; ".join(f"option {k!r}: {m}" for k, m in problems))
    try:
        return cls(*args, **options)
    except (Exception, SystemExit) as exc:  # a plugin's sys.exit() is its failure, not the program's
        raise PluginLoadError(
            f"{kind} {id!r} could not be created with options {short_repr(options)}: {type(exc).__name__}: {exc}"
            + _extra_hint(exc)
        ) from exc


# optional dependencies and the pyproject extra that installs each
EXTRAS = {"gymnasium": "rl", "stable_baselines3": "rl", "ray": "ray", "pandas": "report"}


def _extra_hint(exc: Exception) -> str:
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] in EXTRAS:
        extra = EXTRAS[(exc.name or "").split(".")[0]]
        return f" (an optional dependency: pip install 'phyplan[{extra}]', or -e '.[{extra}]' in a checkout)"
    return ""


def make_simulator(id: str, registry: Registry | None = None, **options: Any) -> Simulator:
    return _build("simulator", Simulator, id, registry, **options)


def make_planner(id: str, task: Task, registry: Registry | None = None, **options: Any) -> Planner:
    return _build("planner", Planner, id, registry, task, **options)


def make_skill(id: str, registry: Registry | None = None, **options: Any) -> Skill:
    return _build("skill", Skill, id, registry, **options)


def make_perception(id: str, registry: Registry | None = None, **options: Any) -> Perception:
    return _build("perception", Perception, id, registry, **options)
