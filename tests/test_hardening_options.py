"""Declared plugin options: what a plugin's constructor (or its ``Options`` model) declares is what it accepts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, Field

from phyplan.bench.experiment import check_options, load_experiment
from phyplan.cli import main
from phyplan.core import Planner, PluginLoadError, PluginSpec, Registry, TaskFileError, hookimpl, make_planner


class DeclaredPlanner(Planner):
    """A third-party style planner with an options model, reached through **kwargs."""

    id = "declared"

    class Options(BaseModel):
        model_config = ConfigDict(extra="forbid")
        depth: int = Field(3, ge=1)
        temperature: float = Field(math.inf, allow_inf_nan=True)  # inf is declared meaningful here

    def __init__(self, task, **options):
        super().__init__(task)
        self.options = self.Options(**options)

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        return self.task.action_space.sample(rng)


class _Provider:
    @hookimpl
    def phyplan_planners(self):
        return [PluginSpec("declared", f"{__name__}:DeclaredPlanner", "declares its options")]


@pytest.fixture
def registry():
    reg = Registry(autoload=False, blocked=())
    reg.register(_Provider(), name="declared-provider")
    return reg


@pytest.mark.parametrize(
    "option, words",
    [
        ("ucb=nan", "'ucb': Input should be a finite number"),
        ("refine=.inf", "'refine': Input should be a finite number"),
        ("refine=inf", "'refine': Input should be a finite number"),
        ("iterations=2.5", "'iterations': Input should be a valid integer"),
        ("iterations=true", "'iterations': expected a number"),
        ("iteratons=3", "did you mean 'iterations'?"),
        ("iterations=1" + "0" * 400, "'iterations': expected an integer of magnitude"),
    ],
)
def test_phyplan_options_are_checked_on_the_command_line(tmp_path, capsys, option, words):
    out = tmp_path / "x"
    assert main(["run", "launch", "--planner", "phyplan", "--option", option, "--out", str(out), "--no-log"]) == 2
    err = capsys.readouterr().err
    assert "planner 'phyplan'" in err and words in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "options, words",
    [
        ({"timeout": -1}, "greater than 0"),
        ({"timeout": 0}, "greater than 0"),
        ({"timeout": math.nan}, "finite"),
        ({"retries": -1}, "greater than or equal to 0"),
        ({"retries": 1.5}, "valid integer"),
    ],
)
def test_llm_values_are_checked(tasks, options, words):
    with pytest.raises(PluginLoadError, match=words):
        make_planner("llm", tasks["launch"], **options)


def test_a_declared_options_model(registry, tasks):
    planner = make_planner("declared", tasks["launch"], registry, depth=5, temperature=math.inf)
    assert planner.options.depth == 5 and planner.options.temperature == math.inf
    assert check_options("planner", "declared", {"depth": 0}, registry) == [
        ("depth", "Input should be greater than or equal to 1, found 0")
    ]
    [(name, message)] = check_options("planner", "declared", {"dept": 2}, registry)
    assert name == "dept" and "did you mean 'depth'?" in message


def test_a_misspelt_option_fails_when_the_experiment_file_loads(tmp_path, capsys):
    path = tmp_path / "exp.yaml"
    path.write_text(
        "name: e\ntasks: [launch]\ncontexts: 1\ntrials: 1\n"
        "planners:\n  - {id: phyplan, options: {iteratons: 3}}\n  - {id: llm, options: {timeout: 0}}\n"
        "simulator_options: {wrkers: 2}\n"
    )
    with pytest.raises(TaskFileError) as info:
        load_experiment(path)
    paths = [p for p, _ in info.value.problems]
    assert paths == ["planners[0].options.iteratons", "planners[1].options.timeout", "simulator_options.wrkers"]
    assert "did you mean 'iterations'?" in str(info.value)
    out = tmp_path / "out"
    assert main(["bench", str(path), "--out", str(out)]) == 2
    assert "iteratons" in capsys.readouterr().err and not out.exists()
