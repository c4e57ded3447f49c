"""PhyPlan's built-in plugins, registered through the package's own ``phyplan`` entry point.

Targets are strings, so listing plugins imports neither torch nor pybullet.
"""

from phyplan.core.hookspecs import PluginSpec, hookimpl

_TASKS = {
    "launch": "swing a pendulum into a ball so that it flies into a goal box",
    "slide": "swing a pendulum into a puck so that it slides onto a goal patch (hidden friction)",
    "bounce": "drop a ball onto a wedge so that it bounces into a goal box",
    "bridge": "strike a puck across a placed bridge and off the edge into the goal (hidden frictions)",
}


@hookimpl
def phyplan_tasks() -> list[PluginSpec]:
    return [PluginSpec(name, f"phyplan.plugins.tasks:{name}.yaml", summary) for name, summary in _TASKS.items()]


@hookimpl
def phyplan_simulators() -> list[PluginSpec]:
    return [
        PluginSpec(
            "pybullet",
            "phyplan.plugins.simulators.pybullet_sim:PybulletSimulator",
            "fine simulator: pybullet, DIRECT mode, 240 Hz",
        )
    ]


@hookimpl
def phyplan_planners() -> list[PluginSpec]:
    return [
        PluginSpec(
            "random",
            "phyplan.plugins.planners.random_planner:RandomPlanner",
            "uniform random actions within the bounds",
        )
    ]


@hookimpl
def phyplan_skills() -> list[PluginSpec]:
    return [
        PluginSpec(
            "projectile", "phyplan.plugins.skills.projectile:Projectile", "closed-form drag-free projectile (analytic)"
        )
    ]
