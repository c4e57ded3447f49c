"""PhyPlan's core: the Skill, Task, Simulator and Planner interfaces, their value types, and plugin discovery.

Importing this package does not import torch or pybullet.
"""

from phyplan.core.errors import (
    ActionError,
    ConformanceError,
    PerceptionError,
    PhyPlanError,
    PluginError,
    PluginLoadError,
    ResultsError,
    SimulationError,
    TaskFileError,
    UnknownPluginError,
    WeightsError,
)
from phyplan.core.factory import make_planner, make_simulator, make_skill
from phyplan.core.hookspecs import PluginSpec, hookimpl
from phyplan.core.planner import Planner
from phyplan.core.registry import Registry, get_registry
from phyplan.core.simulator import Simulator, Studio
from phyplan.core.skill import Skill
from phyplan.core.space import ActionParam, ActionSpace
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Observation, Outcome, PlanReport, Score, Track
from phyplan.run.results import TrialRecord
from phyplan.run.stats import regret_curve
from phyplan.taskfile.schema import TaskSpec, load_task_spec
from phyplan.taskfile.task import load_task

__all__ = [
    "ActionError",
    "ActionParam",
    "ActionSpace",
    "ConformanceError",
    "Context",
    "LandingEvent",
    "Observation",
    "Outcome",
    "PerceptionError",
    "PhyPlanError",
    "PlanReport",
    "Planner",
    "PluginError",
    "PluginLoadError",
    "PluginSpec",
    "Registry",
    "ResultsError",
    "Score",
    "SimulationError",
    "Simulator",
    "Skill",
    "Studio",
    "Task",
    "TaskFileError",
    "TaskSpec",
    "Track",
    "TrialRecord",
    "UnknownPluginError",
    "WeightsError",
    "get_registry",
    "hookimpl",
    "load_task",
    "load_task_spec",
    "make_planner",
    "make_simulator",
    "make_skill",
    "regret_curve",
]
