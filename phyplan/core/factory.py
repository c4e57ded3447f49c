"""Build simulators, planners and skills by plugin id (:func:`make_plugin` builds a plugin of any kind).

Options given on the command line or in an experiment file are checked against the plugin's declared options
(:mod:`phyplan.core.options`) before anything is built: an unknown name is refused with the closest declared one,
and a value of the wrong type or out of range is refused with what was expected.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from phyplan.core.errors import PluginLoadError, short_repr
from phyplan.core.options import PluginOptions, option_problems
from phyplan.core.options import options_model as _declared
from phyplan.core.planner import Planner
from phyplan.core.registry import Registry, get_registry
from phyplan.core.simulator import Simulator
from phyplan.core.skill import Skill
from phyplan.core.task import Task

_BASES = {"planner": Planner, "simulator": Simulator, "skill": Skill}


def options_model(cls: type, kind: str) -> type[BaseModel]:
    """The options model plugin class ``cls`` of ``kind`` declares (see :mod:`phyplan.core.options`)."""
    return _declared(cls, kind, tuple(_BASES.values()))  # the interfaces take no options


def options_of(kind: str, id: str, registry: Registry | None = None) -> type[BaseModel]:
    """The options model of plugin ``id`` (its class's; a preset's defaults are in its :class:`PluginInfo`)."""
    cls = (registry or get_registry()).load(kind, id)
    return options_model(cls, kind) if isinstance(cls, type) else PluginOptions


def make_plugin(kind: str, base: type, id: str, registry: Registry | None, *args: Any, **options: Any) -> Any:
    """Plugin ``id`` of ``kind``, a subclass of ``base``, built with ``args`` and its checked ``options``."""
    reg = registry or get_registry()
    cls = reg.load(kind, id)
    options = {**reg.get(kind, id).options, **options}  # a preset's defaults, overridden by the caller
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise PluginLoadError(f"{kind} {id!r}: target {reg.get(kind, id).target!r} is not a {base.__name__} subclass")
    options, problems = option_problems(options_model(cls, kind), options)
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


def _extra_hint(exc: BaseException) -> str:
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] in EXTRAS:
        extra = EXTRAS[(exc.name or "").split(".")[0]]
        return f" (an optional dependency: pip install 'phyplan[{extra}]', or -e '.[{extra}]' in a checkout)"
    return ""


def make_simulator(id: str, registry: Registry | None = None, **options: Any) -> Simulator:
    return make_plugin("simulator", Simulator, id, registry, **options)


def make_planner(id: str, task: Task, registry: Registry | None = None, **options: Any) -> Planner:
    return make_plugin("planner", Planner, id, registry, task, **options)


def make_skill(id: str, registry: Registry | None = None, **options: Any) -> Skill:
    return make_plugin("skill", Skill, id, registry, **options)
