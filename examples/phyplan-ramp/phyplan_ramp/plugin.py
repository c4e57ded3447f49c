"""The hooks PhyPlan calls. Targets are strings, so nothing heavy is imported until a plugin is used."""

from phyplan.core import PluginSpec, hookimpl


@hookimpl
def phyplan_skills() -> list[PluginSpec]:
    return [PluginSpec("ramp-roll", "phyplan_ramp.skill:RampRoll", "a ball rolling down a ramp (analytic)")]


@hookimpl
def phyplan_tasks() -> list[PluginSpec]:
    return [PluginSpec("ramp_throw", "phyplan_ramp:tasks/ramp_throw.yaml", "roll down a ramp, then fly into the goal")]


@hookimpl
def phyplan_planners() -> list[PluginSpec]:
    return [
        PluginSpec(
            "hill-climb", "phyplan_ramp.planner:HillClimb", "perturb the best action so far, with a shrinking step"
        )
    ]
