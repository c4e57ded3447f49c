"""`phyplan check` analyses the skill chain: chain vs scene, query ranges, latents no skill infers, fidelity."""

from __future__ import annotations

import copy

import pytest
import yaml

from phyplan.cli import main
from phyplan.compose.check import analyse
from phyplan.taskfile.task import load_task


def builtin(name: str) -> dict:
    return load_task(name).spec.model_dump(mode="json")


def write(tmp_path, data: dict, name: str = "task.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.slow
def test_the_builtin_tasks_pass_without_errors():
    for name in ("launch", "slide", "bounce", "bridge"):
        report = analyse(load_task(name), samples=128)
        assert not report.errors, report.lines()
        assert {(r.skill, r.input) for r in report.ranges} >= {("throw", "vh0")} or name == "slide"


def test_a_chain_that_does_not_fit_the_scene_is_an_error_naming_file_and_path(tmp_path, capsys):
    data = builtin("bounce")
    data["skills"] = ["swing", "hit", "throw"]
    path = write(tmp_path, data)
    assert main(["check", path]) == 1
    err = capsys.readouterr().err
    assert f"error: {path}: skills[0]: skill 'swing' needs an object of type pendulum" in err


def test_a_hit_without_a_swing_before_it_is_an_error(tmp_path, capsys):
    data = builtin("launch")
    data["skills"] = ["hit", "throw"]
    assert main(["check", write(tmp_path, data)]) == 1
    assert "skills[0]: skill 'hit' must come after swing" in capsys.readouterr().err


def test_a_skill_that_never_acts_is_an_error(tmp_path, capsys):
    data = builtin("bounce")
    data["objects"][1]["position"] = [3.0, 3.0, 0.1]  # the wedge, far from where the ball falls
    assert main(["check", write(tmp_path, data)]) == 1
    assert "skills[1]: skill 'bounce' never acts on the piece" in capsys.readouterr().err


@pytest.mark.slow
def test_a_latent_no_skill_infers_is_named(tmp_path, capsys):
    data = builtin("bounce")
    data["latents"] = [{"name": "wedge_mu", "object": "wedge", "property": "friction", "low": 0.0, "high": 0.3}]
    assert main(["check", write(tmp_path, data)]) == 0
    out = capsys.readouterr().out
    assert "warning:" in out and "latents[0]: no skill of the chain" in out and "only the GP will adapt to it" in out


@pytest.mark.slow
def test_queries_outside_a_training_range_are_reported_with_the_cover_command(tmp_path, capsys):
    data = builtin("launch")
    pend = data["objects"][3]
    pend["length"], pend["pivot"] = 1.8, [0.035, 0, 0.42 + 1.8]
    path = write(tmp_path, data)
    assert main(["check", path]) == 0
    out = capsys.readouterr().out
    assert "skill 'swing' is queried at length = 1.8..1.8, outside its training range 0.2..1.5" in out
    assert f"phyplan skills train --cover {path}" in out
    assert "length 1.8..1.8 [0.2..1.5] 100% OUTSIDE" in out


@pytest.mark.slow
def test_a_chain_that_ends_in_flight_is_flagged(tmp_path):
    data = builtin("slide")
    data["skills"] = ["swing", "hit", "slide"]  # no throw: a puck that slides off the table is left in flight
    report = analyse(load_task(write(tmp_path, data)), samples=128)
    assert any("ends with the piece in flight" in f.message for f in report.warnings)


@pytest.mark.slow
def test_fidelity_compares_random_actions_in_both_simulators(capsys):
    assert main(["check", "launch", "--fidelity", "6", "--samples", "64"]) == 0
    out = capsys.readouterr().out
    assert "fidelity over 6 random actions (coarse vs fine landing): median" in out
    report = analyse(load_task("launch"), samples=64, fidelity_n=6)
    f = report.fidelity
    assert len(f["errors"]) == 6 and 0 < f["median"] <= f["p90"] <= f["worst"] < 0.1
    assert set(f["worst_action"]) == {"phi", "theta"}


@pytest.mark.slow
def test_analysis_is_deterministic():
    a = analyse(load_task("bridge"), samples=64)
    b = analyse(load_task("bridge"), samples=64)
    assert a.lines() == b.lines()


@pytest.mark.parametrize("field", ["skills"])
def test_schema_errors_still_come_first(tmp_path, capsys, field):
    data = copy.deepcopy(builtin("launch"))
    data[field] = [{"skill": "swing", "object": "nowhere"}, "hit", "throw"]
    assert main(["check", write(tmp_path, data)]) == 1
    assert "skills[0].object: no object named 'nowhere'" in capsys.readouterr().err


def long_pendulum(tmp_path) -> str:
    data = builtin("launch")
    pend = data["objects"][3]
    pend["length"], pend["pivot"] = 1.8, [0.035, 0, 0.42 + 1.8]
    return write(tmp_path, data, "long.yaml")


@pytest.mark.slow
def test_cover_ranges_widen_what_the_task_queries_outside_the_training_range(tmp_path):
    from phyplan.compose.check import cover_ranges

    ranges = cover_ranges(load_task(long_pendulum(tmp_path)))
    lo, hi = ranges["swing"]["length"]
    assert lo == 0.2 and hi > 1.8
    assert "t" not in ranges["swing"]  # long swings are chained piecewise, never trained longer


@pytest.mark.slow
def test_skills_train_cover_writes_weights_that_a_run_of_the_task_uses(tmp_path, capsys):
    from phyplan.plugins.simulators.skills_sim import SkillsSimulator

    path = long_pendulum(tmp_path)
    argv = ["skills", "train", "--cover", path, "--skill", "swing", "--variant", "pinn", "--rollouts", "6",
            "--steps", "5", "--lbfgs-steps", "2"]  # fmt: skip
    assert main(argv) == 0
    assert (tmp_path / "long.skills" / "swing-pinn.pt").is_file()
    task = load_task(path)
    swing = SkillsSimulator().skill("swing", task)
    assert swing.trained_ranges["length"][1] > 1.8 and swing.input_ranges["length"] == (0.2, 1.5)
    report = analyse(task, samples=64)
    assert not any(r.skill == "swing" and r.input == "length" and r.outside for r in report.ranges)


def twin_pendulums(tmp_path, second_high: float) -> str:
    """Two pendulums either side of the launch task's ball, each released by its own action."""
    data = builtin("launch")
    pend = next(o for o in data["objects"] if o["type"] == "pendulum")
    other = {**pend, "name": "pend_b", "pivot": [-pend["pivot"][0], 0, pend["pivot"][2]], "yaw": 3.141592653589793}
    data["objects"].append(other)
    data["actions"] = [
        {"name": "theta_a", "object": pend["name"], "mode": "release_angle", "low": 0.2, "high": 1.4, "unit": "rad"},
        {
            "name": "theta_b",
            "object": "pend_b",
            "mode": "release_angle",
            "low": 0.0,
            "high": second_high,
            "unit": "rad",
        },
    ]
    return write(tmp_path, data, "twin.yaml")


def test_pendulums_released_together_are_refused_where_most_actions_release_several(tmp_path, capsys):
    path = twin_pendulums(tmp_path, 1.4)
    assert main(["check", path, "--reach", "0"]) == 1
    err = capsys.readouterr().err
    assert f"error: {path}: skills[0]: in " in err and "more than one pendulum" in err and "actions[1]" in err
    assert main(["check", twin_pendulums(tmp_path, 1e-4), "--reach", "0"]) == 0  # the second one barely moves
    assert "more than one pendulum" not in capsys.readouterr().out


def test_weights_written_into_a_tasks_folder_are_used_by_a_simulator_that_looked_before(tmp_path):
    """The coarse simulator keeps what it found in a task's weights folder only while the folder's files stay
    the same: weights written there after a first look (at once, as a training run in the same process does) are
    the ones the next chain composes."""
    from phyplan.plugins.simulators.skills_sim import SkillsSimulator

    task = load_task(long_pendulum(tmp_path))
    sim = SkillsSimulator()
    shipped = sim.skill("swing", task)
    assert sim.skill("swing", task) is shipped
    folder = tmp_path / "long.skills"
    folder.mkdir()
    shipped.save(folder / "swing-pinn.pt")
    assert sim.skill("swing", task) is not shipped
    assert sim._task_weights(task, "swing") == folder / "swing-pinn.pt"
