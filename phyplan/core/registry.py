"""Plugin discovery: entry points of the group ``phyplan``, loaded with pluggy.

Environment variables:

* ``PHYPLAN_DISABLE_PLUGIN_AUTOLOAD=1``: load only this distribution's own (built-in) entry points.
* ``PHYPLAN_BLOCKED_PLUGINS=a,b``: skip these entry-point names or plugin ids.

A plugin that fails to import, register or answer a hook is recorded in :attr:`Registry.failures`
(shown by ``phyplan plugins``) and the others still load.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import importlib.resources
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pluggy

from phyplan.core import hookspecs
from phyplan.core.errors import PluginLoadError, UnknownPluginError
from phyplan.core.hookspecs import PROJECT, PluginSpec

KINDS = ("skill", "task", "simulator", "planner", "perception")
_HOOKS = {
    "skill": "phyplan_skills",
    "task": "phyplan_tasks",
    "simulator": "phyplan_simulators",
    "planner": "phyplan_planners",
    "perception": "phyplan_perceptions",
}
ENTRY_POINT_GROUP = PROJECT
ENV_DISABLE_AUTOLOAD = "PHYPLAN_DISABLE_PLUGIN_AUTOLOAD"
ENV_BLOCKED = "PHYPLAN_BLOCKED_PLUGINS"


@dataclass(frozen=True, slots=True)
class PluginInfo:
    """A registered plugin: what ``phyplan plugins`` prints."""

    kind: str
    id: str
    target: str
    summary: str
    plugin: str  # the entry-point (or registration) name that provided it
    distribution: str
    version: str
    options: Mapping[str, Any] = field(default_factory=dict)
    variant_of: tuple[str, str] | None = None  # (the plugin id this one is a variant of, which variant)


@dataclass(frozen=True, slots=True)
class PluginFailure:
    """A plugin that could not be loaded, and why."""

    plugin: str
    distribution: str
    stage: str  # import | register | hook | duplicate
    error: str


class Registry:
    """The plugins of this process. Built by :func:`get_registry`; tests build their own."""

    def __init__(self, *, autoload: bool | None = None, blocked: Iterable[str] | None = None):
        if autoload is None:
            autoload = os.environ.get(ENV_DISABLE_AUTOLOAD, "") in ("", "0")
        if blocked is None:
            blocked = [b.strip() for b in os.environ.get(ENV_BLOCKED, "").split(",") if b.strip()]
        self.blocked = frozenset(blocked)
        self.failures: list[PluginFailure] = []
        self._pm = pluggy.PluginManager(PROJECT)
        self._pm.add_hookspecs(hookspecs)
        self._origin: dict[str, tuple[str, str]] = {}  # plugin name -> (distribution, version)
        self._entries: dict[str, dict[str, PluginInfo]] | None = None
        self._load_entry_points(autoload)

    def _load_entry_points(self, autoload: bool) -> None:
        seen: set[tuple[str, str]] = set()
        for ep in md.entry_points(group=ENTRY_POINT_GROUP):
            dist = ep.dist.name if ep.dist is not None else "?"
            version = ep.dist.version if ep.dist is not None else "?"
            if (ep.name, dist) in seen:  # the same distribution seen twice on sys.path
                continue
            seen.add((ep.name, dist))
            if ep.name in self.blocked or (not autoload and dist != PROJECT):
                continue
            try:
                plugin = ep.load()
            except (Exception, SystemExit) as exc:  # a plugin that calls sys.exit() fails alone
                self.failures.append(PluginFailure(ep.name, dist, "import", f"{type(exc).__name__}: {exc}"))
                continue
            self.register(plugin, name=ep.name, distribution=dist, version=version)

    def register(self, plugin: Any, *, name: str, distribution: str = "(in code)", version: str = "") -> None:
        """Register a plugin module or object directly (no entry point needed)."""
        try:
            self._pm.register(plugin, name=name)
            self._pm.check_pending()
        except (Exception, SystemExit) as exc:
            if self._pm.get_plugin(name) is plugin:
                self._pm.unregister(plugin)
            self.failures.append(PluginFailure(name, distribution, "register", f"{type(exc).__name__}: {exc}"))
            return
        self._origin[name] = (distribution, version)
        self._entries = None

    @property
    def entries(self) -> dict[str, dict[str, PluginInfo]]:
        if self._entries is None:
            self._entries = self._collect()
        return self._entries

    def _collect(self) -> dict[str, dict[str, PluginInfo]]:
        entries: dict[str, dict[str, PluginInfo]] = {kind: {} for kind in KINDS}
        for kind in KINDS:
            # call each implementation on its own, so one broken plugin cannot hide the others
            # registration order, PhyPlan's own plugins first: on a duplicate id the first one wins
            impls = list(reversed(getattr(self._pm.hook, _HOOKS[kind]).get_hookimpls()))
            impls.sort(key=lambda impl: self._origin.get(impl.plugin_name, ("?", "?"))[0] != PROJECT)
            for impl in impls:
                dist, version = self._origin.get(impl.plugin_name, ("?", "?"))
                try:
                    specs = list(impl.function())
                    bad = [s for s in specs if not isinstance(s, PluginSpec)]
                    if bad:
                        raise TypeError(f"{_HOOKS[kind]}() must return PluginSpec objects, got {bad[0]!r}")
                except (Exception, SystemExit) as exc:
                    self.failures.append(
                        PluginFailure(impl.plugin_name, dist, "hook", f"{_HOOKS[kind]}: {type(exc).__name__}: {exc}")
                    )
                    continue
                for spec in specs:
                    if spec.id in self.blocked:
                        continue
                    if spec.id in entries[kind]:
                        first = entries[kind][spec.id]
                        self.failures.append(
                            PluginFailure(
                                impl.plugin_name,
                                dist,
                                "duplicate",
                                f"{kind} {spec.id!r} is already provided by {first.plugin!r} ({first.distribution}); "
                                "this one is ignored",
                            )
                        )
                        continue
                    entries[kind][spec.id] = PluginInfo(
                        kind,
                        spec.id,
                        spec.target,
                        spec.summary,
                        impl.plugin_name,
                        dist,
                        version,
                        dict(spec.options),
                        spec.variant_of,
                    )
        return entries

    def ids(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def all(self) -> list[PluginInfo]:
        return [info for kind in KINDS for _, info in sorted(self.entries[kind].items())]

    def get(self, kind: str, id: str) -> PluginInfo:
        """The plugin of ``kind`` called ``id``, or UnknownPluginError suggesting the closest id."""
        try:
            return self.entries[kind][id]
        except KeyError:
            raise UnknownPluginError(kind, id, self.entries[kind]) from None

    def load(self, kind: str, id: str) -> Any:
        """Import a plugin's target: a class, or a Path for a task file."""
        info = self.get(kind, id)
        where = f"{kind} {id!r} (target {info.target!r}, from {info.distribution})"
        module_name, sep, attr = info.target.partition(":")
        if not sep or not attr:
            raise PluginLoadError(f"{where}: target must look like 'module:Name' or 'package:file.yaml'")
        if kind == "task":
            try:
                path = Path(str(importlib.resources.files(module_name) / attr))
            except (ImportError, TypeError) as exc:
                raise PluginLoadError(f"{where}: cannot find package {module_name!r}: {exc}") from None
            if not path.is_file():
                raise PluginLoadError(f"{where}: task file {path} does not exist")
            return path
        try:
            obj = importlib.import_module(module_name)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (Exception, SystemExit) as exc:
            raise PluginLoadError(f"{where} failed to import: {type(exc).__name__}: {exc}") from exc
        return obj


_REGISTRY: Registry | None = None


def get_registry() -> Registry:
    """The process-wide registry, built on first use."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = Registry()
    return _REGISTRY


def reset_registry() -> None:
    """Forget the process-wide registry (tests, or after installing a plugin)."""
    global _REGISTRY
    _REGISTRY = None
