"""Task files: the shipped ones are valid, and every kind of mistake gets one clear error."""

from __future__ import annotations

import math

import pytest

from phyplan.cli import main
from phyplan.core import TaskFileError
from phyplan.taskfile.schema import parse_number
from phyplan.taskfile.task import load_task

from .conftest import BUILTIN_TASKS, write_task

GOOD = """\
name: mini
objects:
  - {name: floor, type: plane}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.03, position: [0, 0, 1]}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0}
piece: ball
goal: goal
actions:
  - {name: h, object: ball, mode: z, low: 0.5, high: pi/2, unit: m}
context:
  goal:
    polar: {angle: [-pi, pi], distance: [0.2, 0.5]}
scoring:
  landing_surfaces: [floor, goal]
"""


def problems(tmp_path, text):
    with pytest.raises(TaskFileError) as info:
        load_task(write_task(tmp_path, text))
    return info.value


@pytest.mark.parametrize("name", BUILTIN_TASKS)
def test_builtin_tasks_are_valid(name):
    task = load_task(name)
    assert task.id == name
    assert task.action_space.dim >= 2
    assert task.spec.skills, "every built-in task declares its skill chain"


def test_reference_values_survive(tasks):
    # a few numbers from the reference fact sheet, to catch a typo in the task files
    assert tasks["launch"].spec.object("ball").mass == pytest.approx(3.35e-5)
    assert tasks["slide"].spec.latents[0].low == 0.15 and tasks["slide"].spec.latents[0].high == 0.45
    assert tasks["bounce"].action_space.low.tolist() == pytest.approx([-math.pi, 0.5])
    assert tasks["bridge"].action_space.high.tolist() == pytest.approx([math.pi / 2] * 3)
    # the Slide goal lies on the table, not 0.1 m above it
    table = tasks["slide"].spec.object("table")
    assert tasks["slide"].spec.object("goal").z == pytest.approx(table.position[2] + table.size[2] / 2)


def test_expressions():
    assert parse_number("pi/2") == pytest.approx(math.pi / 2)
    assert parse_number("-3*pi/4") == pytest.approx(-3 * math.pi / 4)
    assert parse_number(0.25) == 0.25
    for bad in ("__import__('os')", "pi**2", "2 pi", True, "1/0"):
        with pytest.raises(ValueError):
            parse_number(bad)


def test_good_file_loads(tmp_path):
    task = load_task(write_task(tmp_path, GOOD))
    assert task.action_space.high[0] == pytest.approx(math.pi / 2)


def test_unknown_key_names_path_and_allowed_keys(tmp_path):
    err = problems(tmp_path, GOOD.replace("mass: 0.03", "mass: 0.03, colour: red"))
    assert err.problems[0][0] == "objects[1].colour"
    assert "unknown key" in str(err) and "'radius'" in str(err)
    assert str(tmp_path / "task.yaml") in str(err)


def test_wrong_type_names_found_value(tmp_path):
    err = problems(tmp_path, GOOD.replace("mass: 0.03", "mass: heavy"))
    assert err.problems[0][0] == "objects[1].mass"
    assert "'heavy'" in str(err) and "expected a number" in str(err)


def test_negative_mass(tmp_path):
    err = problems(tmp_path, GOOD.replace("mass: 0.03", "mass: -1"))
    assert err.problems[0][0] == "objects[1].mass" and "expected a mass in [1e-06, 1e+06] kg" in str(err)


def test_missing_key(tmp_path):
    err = problems(tmp_path, GOOD.replace("piece: ball\n", ""))
    assert ("piece", "required key is missing") in err.problems


def test_unknown_object_type(tmp_path):
    err = problems(tmp_path, GOOD.replace("type: sphere", "type: sphear"))
    assert err.problems[0][0] == "objects[1]" and "'sphear'" in str(err) and "sphere" in str(err)


def test_bad_reference_and_mode(tmp_path):
    text = GOOD.replace("object: ball, mode: z", "object: bal, mode: z").replace("piece: ball", "piece: goal")
    err = problems(tmp_path, text)
    paths = dict(err.problems)
    assert "no object named 'bal'" in paths["actions[0].object"]
    assert "is a goal" in paths["piece"]
    err = problems(tmp_path, GOOD.replace("mode: z", "mode: spin"))
    assert "not a mode of a sphere" in dict(err.problems)["actions[0].mode"]


def test_non_finite_numbers_and_missing_latent_properties(tmp_path):
    err = problems(tmp_path, GOOD.replace("mass: 0.03", "mass: .nan"))
    assert err.problems[0][0] == "objects[1].mass" and "finite" in str(err)
    text = GOOD.replace("scoring:", "latents:\n  - {name: m, object: floor, property: mass, low: 1, high: 2}\nscoring:")
    assert "latents[0].object" in dict(problems(tmp_path, text).problems)
    text = GOOD.replace(
        "  - {name: goal, type: goal",
        "  - {name: post, type: box, size: [1, 1, 1], fixed: true}\n  - {name: goal, type: goal",
    ).replace("scoring:", "latents:\n  - {name: m, object: post, property: mass, low: 1, high: 2}\nscoring:")
    assert "has no mass to vary" in dict(problems(tmp_path, text).problems)["latents[0].property"]


def test_bounds_order_and_duplicates(tmp_path):
    err = problems(tmp_path, GOOD.replace("low: 0.5, high: pi/2", "low: 2, high: 1"))
    assert err.problems[0][0] == "actions[0]" and "low < high" in str(err)
    err = problems(tmp_path, GOOD.replace("name: floor", "name: ball"))
    assert "duplicate object name 'ball'" in str(err)


def test_invalid_yaml_and_non_mapping(tmp_path):
    err = problems(tmp_path, "name: [unclosed\n")
    assert "not valid YAML" in str(err) and "line" in err.problems[0][0]
    err = problems(tmp_path, "- just\n- a list\n")
    assert "expected a mapping" in str(err)


def test_unsafe_yaml_is_refused(tmp_path):
    err = problems(tmp_path, "!!python/object/apply:os.system ['echo hi']\n")
    assert "not valid YAML" in str(err)


def test_missing_file(tmp_path):
    with pytest.raises(TaskFileError, match="cannot read"):
        load_task(tmp_path / "nope.yaml")


def test_check_command(tmp_path, capsys):
    good = write_task(tmp_path, GOOD, "good.yaml")
    bad = write_task(tmp_path, GOOD.replace("mass: 0.03", "mass: 0.03, colour: red"), "bad.yaml")
    assert main(["check", str(good)]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["check", str(good), str(bad)]) == 1
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "objects[1].colour" in err and "Traceback" not in err


REGIONS = GOOD.replace(
    "polar: {angle: [-pi, pi], distance: [0.2, 0.5]}",
    "regions: [{x: [-1, 1], y: [-1, 1]}]\n    within: WITHIN",
)


def test_within_keeps_only_goals_at_its_distance_from_its_origin(tmp_path):
    task = load_task(write_task(tmp_path, REGIONS.replace("WITHIN", "{origin: [0.2, -0.1], distance: [0.3, 0.6]}")))
    goals = [task.context(0, i).goal[:2] for i in range(200)]
    d = [math.hypot(x - 0.2, y + 0.1) for x, y in goals]
    assert min(d) >= 0.3 and max(d) <= 0.6
    assert max(d) - min(d) > 0.25, "the whole ring is sampled, not one point of it"


def test_within_leaves_a_sampler_without_it_unchanged(tmp_path):
    plain = load_task(write_task(tmp_path, REGIONS.replace("\n    within: WITHIN", ""), "plain.yaml"))
    wide = load_task(write_task(tmp_path, REGIONS.replace("WITHIN", "{distance: [0, 2]}"), "wide.yaml"))
    for i in range(20):
        assert plain.context(3, i).goal == pytest.approx(wide.context(3, i).goal)


def test_within_that_no_goal_meets_is_one_clear_error(tmp_path):
    err = problems(tmp_path, REGIONS.replace("WITHIN", "{origin: [5, 5], distance: [0.1, 0.2]}"))
    assert err.problems[0][0].startswith("context.goal")
    assert "within" in str(err) and "0.1..0.2 m from [5.0, 5.0]" in str(err)
    err = problems(tmp_path, REGIONS.replace("WITHIN", "{distance: [0.5]}"))
    assert "context.goal.within.distance" in err.problems[0][0] and "[low, high]" in str(err)


def test_every_bounce_goal_lies_in_the_bounce_s_reach(tasks):
    task = tasks["bounce"]
    within = task.spec.context.goal.within
    assert within is not None
    d = [math.hypot(*task.context(7, i).goal[:2]) for i in range(300)]
    assert within.distance.low <= min(d) and max(d) <= within.distance.high <= 0.85
