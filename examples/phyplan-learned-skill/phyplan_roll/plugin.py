"""The hooks PhyPlan calls. Targets are strings, so nothing heavy is imported until a plugin is used."""

from phyplan.core import PluginSpec, hookimpl


@hookimpl
def phyplan_skills() -> list[PluginSpec]:
    return [PluginSpec("roll", "phyplan_roll.skill:Roll", "a ball that slips, then rolls, on a surface (learned)")]


@hookimpl
def phyplan_tasks() -> list[PluginSpec]:
    return [PluginSpec("roll_off", "phyplan_roll:tasks/roll_off.yaml", "strike a ball to roll off a table into a goal")]
