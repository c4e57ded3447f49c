"""Property-based tests: generated task files, option values and results files give a clean PhyPlanError or a valid
result, never another exception (a traceback). Each runs in a few seconds."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from phyplan.cli import _options
from phyplan.core import PhyPlanError, Task, make_planner
from phyplan.run.results import RESULTS_FILE, read_results
from phyplan.taskfile.safeyaml import parse_yaml
from phyplan.taskfile.schema import validate_task_dict

from .test_taskspec import GOOD

FAST = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
BASE = yaml.safe_load(GOOD)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.sampled_from(["pi/2", "-pi", "1e400", "1/0", "pi*" * 40 + "2", "sphere", "goal", "ball", "x", "floor"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


PATHS = [p for p in _paths(BASE) if p]


@st.composite
def mutated_tasks(draw):
    """The valid task with a few of its values replaced, keys deleted or added."""
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = data
        try:
            for part in path[:-1]:
                parent = parent[part]
            action = draw(st.sampled_from(["replace", "delete", "add"]))
            if action == "replace":
                parent[path[-1]] = draw(values)
            elif action == "delete" and isinstance(parent, dict):
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent[draw(st.text(max_size=8))] = draw(values)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed or replaced this path
            continue
    return data


@pytest.mark.slow
@FAST
@given(mutated_tasks())
def test_generated_task_files_give_a_clean_error_or_a_valid_task(sim, data):
    try:
        spec = validate_task_dict(data, "generated.yaml")
    except PhyPlanError as exc:
        assert "generated.yaml" in str(exc) and len(str(exc)) < 5000
        return
    task = Task(spec)
    try:
        context = task.context(0, 0)
        outcome = sim.rollout(task, context, task.action_space.sample(np.random.default_rng(0)))[0]
    except PhyPlanError:
        return
    assert math.isfinite(task.score(context, outcome).reward)


@FAST
@given(st.text(max_size=300) | st.binary(max_size=300))
def test_generated_yaml_text_gives_data_or_a_clean_error(text):
    try:
        parse_yaml(text, "generated.yaml")
    except PhyPlanError as exc:
        assert "generated.yaml" in str(exc)


option_text = st.one_of(
    st.text(max_size=30),
    st.sampled_from(["nan", ".nan", "inf", "-.inf", "1e400", "2.5", "true", "[1, 2]", "{a: 1}", "&a [*a]", "'3'"]),
)


@FAST
@given(
    st.sampled_from(["samples", "iterations", "ucb", "beta", "refine", "adapt", "skills", "nope", "ucbb"]), option_text
)
def test_generated_planner_options_give_a_planner_or_a_clean_error(tasks, key, value):
    try:
        options = _options([f"{key}={value}"])
        planner = make_planner("phyplan", tasks["launch"], **options)
    except PhyPlanError as exc:
        assert "option" in str(exc)
        return
    planner.close()


RECORD = {
    "task": "launch", "planner": "random", "seed": 0, "context": 0, "trial": 0, "action": {"phi": 0.1, "theta": 1.0},
    "reward": 0.5, "regret": 0.5, "success": False, "solved": False, "distance": 0.2, "landing": [0.0, 0.0, 0.0],
    "event": "contact", "goal": [0.2, 0.0, 0.0], "plan_seconds": 0.0, "sim_seconds": 0.0,
}  # fmt: skip


@st.composite
def results_files(draw):
    lines = []
    for _ in range(draw(st.integers(0, 4))):
        record = dict(RECORD, trial=len(lines))
        if draw(st.booleans()):
            key = draw(st.sampled_from([*sorted(RECORD), "extra"]))
            if draw(st.booleans()):
                record[key] = draw(values)
            else:
                record.pop(key, None)
        line = json.dumps(record)
        if draw(st.integers(0, 5)) == 0:
            cut = draw(st.integers(0, len(line)))
            line = line[:cut]
        lines.append(line.encode())
    if draw(st.booleans()):
        lines.append(draw(st.binary(max_size=40)))
    if lines and draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(lines)))
    return b"\n".join(lines) + (b"\n" if draw(st.booleans()) else b"")


@FAST
@given(results_files())
def test_generated_results_files_are_read_or_refused_cleanly(tmp_path_factory, raw):
    folder = tmp_path_factory.mktemp("results")
    (folder / RESULTS_FILE).write_bytes(raw)
    try:
        records = read_results(folder)
    except PhyPlanError:
        return
    assert [r.trial for r in records] == list(range(len(records)))
    assert all(math.isfinite(r.reward) for r in records)
