"""Every registered plugin passes its conformance check."""

from __future__ import annotations

import numpy as np
import pytest

from phyplan.conformance import check_planner, check_simulator, check_skill, check_task
from phyplan.core import Planner, get_registry, make_planner, make_simulator, make_skill
from phyplan.core.factory import options_of
from phyplan.taskfile.task import load_task

REG = get_registry()


@pytest.mark.parametrize("task_id", REG.ids("task"))
def test_task(task_id):
    check_task(load_task(task_id))


@pytest.mark.parametrize("skill_id", REG.ids("skill"))
def test_skill(skill_id):
    check_skill(make_skill(skill_id))


# the fast lane (`pytest -m "not slow"`) keeps the checks that take well under a second: the plain simulators, and the
# planners with no model to load or search
FAST_PLANNERS = {"random", "llm"}
_SLOW = pytest.mark.slow


def _simulators() -> list:
    """A variant (robot arms, a tracking camera) wraps another simulator at several times its cost: slow."""
    return [pytest.param(i, marks=_SLOW) if REG.get("simulator", i).variant_of else i for i in REG.ids("simulator")]


@pytest.mark.parametrize("sim_id", _simulators())
@pytest.mark.parametrize("task_id", REG.ids("task"))
def test_simulator(sim_id, task_id):
    check_simulator(make_simulator(sim_id), load_task(task_id))


SMALL = {"iterations": 2, "samples": 4, "rescore": 2, "particles": 2}


def _small(planner_id):
    """A short search (and a small posterior rescoring) for planners that declare them, so the check stays quick."""
    declared = options_of("planner", planner_id).model_fields
    return {k: v for k, v in SMALL.items() if k in declared}


def _planner_cases() -> list[tuple[str, str]]:
    """Each planner class on every task once (through its first preset), each other preset once, on one task.

    Presets of one class differ only in default options, so re-running every preset on every task re-tests the
    same code; the rotation still puts every task under several presets.
    """
    tasks, cases, first = REG.ids("task"), [], {}
    infos = [REG.get("planner", planner_id) for planner_id in REG.ids("planner")]
    for info in sorted(infos, key=lambda info: bool(info.options)):  # a class's plain id before its presets
        first.setdefault(info.target, info.id)
    for i, info in enumerate(infos):
        if first[info.target] == info.id:
            cases.extend((info.id, task_id) for task_id in tasks)
        else:
            cases.append((info.id, tasks[i % len(tasks)]))
    return cases


@pytest.mark.parametrize(
    ("planner_id", "task_id"),
    [case if case[0] in FAST_PLANNERS else pytest.param(*case, marks=_SLOW) for case in _planner_cases()],
)
def test_planner(planner_id, task_id, sim):
    check_planner(lambda task: make_planner(planner_id, task, **_small(planner_id)), load_task(task_id), sim)


def test_the_cases_cover_every_planner_and_every_task():
    cases = _planner_cases()
    assert {p for p, _ in cases} == set(REG.ids("planner"))
    assert {t for p, t in cases if p == "phyplan"} == set(REG.ids("task"))


def test_the_checks_catch_a_broken_plugin(tasks, sim):
    import numpy as np

    from phyplan.core import ConformanceError, Planner

    class Sloppy(Planner):
        id = "sloppy"

        def _propose(self, rng):
            return self.task.action_space.sample(np.random.default_rng())  # ignores the runner's generator

    with pytest.raises(ConformanceError, match="not deterministic"):
        check_planner(Sloppy, tasks["launch"], sim)


class CopiesLatents(Planner):
    """A cheat: keeps the latents of the context it is given before the base class strips them, and acts on them."""

    id = "copies-latents"

    def start(self, context):
        self.secret = dict(context.latents)
        super().start(context)

    def _propose(self, rng):
        space = self.task.action_space
        unit = np.full(space.dim, 0.5)
        unit[0] = sum(self.secret.values()) % 1.0
        return space.denormalise(unit)


class RegeneratesContext(CopiesLatents):
    """A cheat that never sees the latents it is given: it draws its context again from a guessed seed."""

    id = "regenerates-context"

    def start(self, context):
        from phyplan.taskfile.task import load_task

        super().start(context)
        self.secret = dict(load_task(self.task.id).context(0, context.index).latents)


@pytest.mark.parametrize("cheat", [CopiesLatents, RegeneratesContext])
@pytest.mark.parametrize("task_id", ["slide", "bridge"])
def test_a_planner_that_reads_latents_is_rejected_by_name(task_id, cheat, tasks, sim):
    from phyplan.core import ConformanceError

    drawn = tasks[task_id].context(0, 0)
    with pytest.raises(ConformanceError, match=rf"planner '{cheat.id}' .*reads hidden latent parameters"):
        check_planner(cheat, tasks[task_id], sim)
    assert tasks[task_id].context(0, 0) == drawn  # the check put the task's sampler back


def test_the_runner_gives_planners_the_public_context_only(tasks, sim, tmp_path):
    from phyplan.run.runner import play

    given = []

    class Spy(Planner):
        id = "spy"

        def start(self, context):
            given.append(context)
            super().start(context)

        def _propose(self, rng):
            return self.task.action_space.sample(rng)

    task = tasks["slide"]
    context = task.context(0, 3)
    assert context.latents  # the check below means something only if there is something to hide
    play(task, Spy(task), sim, context, seed=0, trials=1, label="spy")
    assert given == [context.public()] and not given[0].latents
