"""Every registered plugin passes its conformance check."""

from __future__ import annotations

import inspect

import pytest

from phyplan.core import get_registry, load_task, make_planner, make_simulator, make_skill
from phyplan.core.conformance import check_planner, check_simulator, check_skill, check_task

REG = get_registry()


@pytest.mark.parametrize("task_id", REG.ids("task"))
def test_task(task_id):
    check_task(load_task(task_id))


@pytest.mark.parametrize("skill_id", REG.ids("skill"))
def test_skill(skill_id):
    check_skill(make_skill(skill_id))


@pytest.mark.parametrize("sim_id", REG.ids("simulator"))
@pytest.mark.parametrize("task_id", REG.ids("task"))
def test_simulator(sim_id, task_id):
    check_simulator(make_simulator(sim_id), load_task(task_id))


def _small(planner_id):
    """A short search for planners that have one, so the check stays quick."""
    cls = REG.load("planner", planner_id)
    params = inspect.signature(cls.__init__).parameters
    return {"iterations": 2, "samples": 4} if "iterations" in params else {}


@pytest.mark.parametrize("planner_id", REG.ids("planner"))
@pytest.mark.parametrize("task_id", REG.ids("task"))
def test_planner(planner_id, task_id, sim):
    check_planner(lambda task: make_planner(planner_id, task, **_small(planner_id)), load_task(task_id), sim)


def test_the_checks_catch_a_broken_plugin(tasks, sim):
    import numpy as np

    from phyplan.core import ConformanceError, Planner

    class Sloppy(Planner):
        id = "sloppy"

        def _propose(self, rng):
            return self.task.action_space.sample(np.random.default_rng())  # ignores the runner's generator

    with pytest.raises(ConformanceError, match="not deterministic"):
        check_planner(Sloppy, tasks["launch"], sim)
