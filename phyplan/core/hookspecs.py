"""The hooks a PhyPlan plugin implements, and the spec type they return.

A plugin is a module (or object) with ``@hookimpl`` functions, published under the entry-point group
``phyplan``::

    [project.entry-points.phyplan]
    my_plugin = "my_package.plugin"

Each hook returns a list of :class:`PluginSpec`. ``target`` is a lazy reference, so listing plugins
imports neither torch nor pybullet: ``"module:Attribute"`` for code, ``"package:file.yaml"`` for a task.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import pluggy

PROJECT = "phyplan"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@dataclass(frozen=True, slots=True)
class PluginSpec:
    """One plugin: its id, where to find it, a one-line summary, and default options for its constructor.

    ``options`` makes presets: several ids for one class with different defaults (e.g. a planner's ablations).
    ``variant_of`` names the plugin this one is a variant of, and which: ``("pybullet", "robot")`` is pybullet with
    the trials carried out by robot arms, what ``phyplan run --robot`` picks for ``--simulator pybullet``.
    """

    id: str
    target: str
    summary: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)
    variant_of: tuple[str, str] | None = None


@hookspec
def phyplan_skills() -> list[PluginSpec]:
    """Skills: targets are :class:`phyplan.core.Skill` subclasses."""


@hookspec
def phyplan_tasks() -> list[PluginSpec]:
    """Tasks: targets are task files, ``"package:file.yaml"``."""


@hookspec
def phyplan_simulators() -> list[PluginSpec]:
    """Simulators: targets are :class:`phyplan.core.Simulator` subclasses."""


@hookspec
def phyplan_planners() -> list[PluginSpec]:
    """Planners: targets are :class:`phyplan.core.Planner` subclasses."""


@hookspec
def phyplan_perceptions() -> list[PluginSpec]:
    """Perception: targets are :class:`phyplan.perception.detection.Perception` subclasses (object poses from RGB-D)."""
