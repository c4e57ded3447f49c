"""Declared plugin options (listed, exported as JSON schema, checked at build time), the Trainable protocol, and the
CLI's names taken from the registry."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from pydantic import BaseModel, Field, ValidationError

import phyplan.cli
import phyplan.core.registry as registry_module
from phyplan.cli import main, trainable, variant
from phyplan.core import PhyPlanError, Planner, PluginLoadError, PluginSpec, Registry, hookimpl, make_planner
from phyplan.core.factory import options_of
from phyplan.core.options import PluginOptions
from phyplan.core.trainable import Trainable
from phyplan.docgen import options_schemas

REG = Registry(autoload=False, blocked=())
KINDS = ("planner", "simulator", "perception")
DECLARING = [(info.kind, info.id) for info in REG.all() if info.kind in KINDS and not info.options]


@pytest.mark.parametrize(("kind", "plugin"), DECLARING)
def test_every_builtin_plugin_declares_its_options_with_a_description(kind, plugin):
    cls = REG.load(kind, plugin)
    declared = cls.__dict__.get("Options") or getattr(cls, "Options", None)
    if declared is None:  # only a plugin that takes no options may leave them undeclared
        assert options_of(kind, plugin, REG).model_fields == {}, f"{kind} {plugin} takes options it does not declare"
        return
    assert issubclass(declared, PluginOptions)
    undocumented = [name for name, f in declared.model_fields.items() if not f.description]
    assert not undocumented, f"{kind} {plugin}: options without a description: {undocumented}"


def test_options_are_checked_when_the_plugin_is_built_directly(tasks):
    cls = REG.load("planner", "phyplan")
    for bad in ({"iterations": 2.5}, {"ucb": math.nan}, {"samples": 1}, {"iteratons": 5}, {"iterations": True}):
        with pytest.raises(ValidationError):
            cls(tasks["launch"], **bad)
    assert cls(tasks["launch"], iterations=3).iterations == 3


def test_a_subclass_changes_a_default_and_keeps_the_rest():
    hifi, phyplan = options_of("planner", "hifi-mcts", REG), options_of("planner", "phyplan", REG)
    assert hifi.model_fields["simulator"].default == "pybullet"
    assert phyplan.model_fields["simulator"].default == "skills"
    assert set(hifi.model_fields) == set(phyplan.model_fields)


def test_plugins_options_lists_types_defaults_ranges_and_docs(capsys):
    assert main(["plugins", "--options"]) == 0
    out = capsys.readouterr().out
    table = out.split("planner phyplan options:\n", 1)[1].split("\nplanner ", 1)[0]
    [row] = [line.split() for line in table.splitlines() if line.split()[0] == "iterations"]
    assert row[:5] == ["iterations", "int", "12", ">=", "1"] and "tree descents" in " ".join(row)
    assert "planner phyplan-paper: the options of planner phyplan, with correct='reward', refine=0.0" in out
    assert "planner dqn train options" in out and "epochs" in out
    assert "simulator pybullet options:" in out and "workers" in out


def test_the_options_schema_validates_what_the_factory_accepts(capsys):
    jsonschema = pytest.importorskip("jsonschema")
    assert main(["schema", "options"]) == 0
    schemas = json.loads(capsys.readouterr().out)
    assert schemas == json.loads(json.dumps(options_schemas()))
    assert {"planner", "simulator", "perception"} <= set(schemas)
    phyplan = schemas["planner"]["phyplan"]
    jsonschema.validate({"iterations": 5, "correct": "reward"}, phyplan)
    for bad in ({"iterations": 2.5}, {"iteratons": 5}, {"iterations": 0}, {"correct": "both"}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, phyplan)
    assert schemas["planner"]["phyplan-paper"]["properties"]["refine"]["default"] == 0.0
    assert phyplan["properties"]["refine"]["default"] == 0.03


def test_the_misspelt_option_of_the_issue_exits_non_zero_suggesting_the_name(tmp_path, capsys):
    argv = ["run", "launch", "--planner", "phyplan", "--option", "iteratons=5", "--contexts", "1", "--trials", "1"]
    assert main([*argv, "--out", str(tmp_path / "x")]) != 0
    assert "did you mean 'iterations'?" in capsys.readouterr().err and not (tmp_path / "x").exists()


# -- Trainable ------------------------------------------------------------------------------------------
class ToyModel(BaseModel):
    task: str
    steps: int


class ToyPlanner(Planner):
    """A trainable planner from a third party: trained by ``phyplan baselines train toy`` without the CLI naming it."""

    id = "toy"
    saved: ClassVar[list[tuple[str, int, Path]]] = []

    class TrainOptions(PluginOptions):
        steps: int = Field(3, ge=1, description="training steps")

    @staticmethod
    def weights_path(task_id: str) -> Path:
        return Path("/nonexistent") / f"toy-{task_id}.json"

    @staticmethod
    def train(task: str, *, seed: int, progress: bool, **budget):
        return ToyModel(task=task, steps=budget.get("steps", 3)), {"rollouts": 7 * seed, "seconds": 0.0}

    @staticmethod
    def save(model, path, task, info) -> None:
        path.write_text(model.model_dump_json())
        ToyPlanner.saved.append((task.id, model.steps, path))

    @staticmethod
    def load(path, task):
        return ToyModel.model_validate_json(path.read_text()), {}

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        return self.task.action_space.sample(rng)


class _ToyProvider:
    @hookimpl
    def phyplan_planners(self):
        return [PluginSpec("toy", f"{__name__}:ToyPlanner", "trainable")]


@pytest.fixture
def toy_registry(monkeypatch):
    reg = Registry(autoload=False, blocked=())
    reg.register(_ToyProvider(), name="toy-provider")
    monkeypatch.setattr(registry_module, "_REGISTRY", reg)
    ToyPlanner.saved.clear()
    return reg


def test_baselines_train_finds_a_trainable_through_the_registry(toy_registry, tmp_path, capsys):
    assert isinstance(ToyPlanner, Trainable) and trainable("toy", toy_registry) is ToyPlanner
    argv = ["baselines", "train", "toy", "--task", "slide", "--seed", "2", "--option", "steps=5"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    assert ToyPlanner.saved == [("slide", 5, tmp_path / "toy-slide.json")]
    assert "toy    slide" in capsys.readouterr().out and (tmp_path / "toy-slide.json").is_file()
    assert main(["baselines", "train", "toy", "--task", "slide", "--option", "stps=5", "--out", str(tmp_path)]) == 2
    assert "did you mean 'steps'?" in capsys.readouterr().err


def test_a_planner_with_nothing_to_train_is_refused_naming_those_that_can(toy_registry, capsys):
    assert main(["baselines", "train", "random"]) == 2
    assert "planner 'random' has nothing to train; trainable planners: dqn, ppo, toy" in capsys.readouterr().err
    with pytest.raises(PluginLoadError, match="nothing to train"):
        trainable("phyplan", toy_registry)


def test_the_shipped_baselines_are_trainable():
    for planner in ("dqn", "ppo", "dqn-landing"):
        cls = trainable(planner, REG)
        assert cls.weights_path("bridge").is_file() and cls.TrainOptions.model_fields


# -- names from the registry ----------------------------------------------------------------------------
def test_variants_and_benchmark_tasks_come_from_the_specs():
    assert variant(REG, "simulator", "pybullet", "robot") == "pybullet-robot"
    assert variant(REG, "simulator", "pybullet-robot", "robot") == "pybullet-robot"
    assert variant(REG, "simulator", "pybullet", "perceived") == "pybullet-perceived"
    with pytest.raises(PhyPlanError, match=r"'mujoco' has no robot variant; simulators with one: pybullet"):
        variant(REG, "simulator", "mujoco", "robot")
    assert phyplan.cli._benchmark_tasks() == ["launch", "slide", "bounce", "bridge"]


def test_robot_on_a_simulator_without_a_robot_variant_is_one_clear_error(tmp_path, capsys):
    argv = ["run", "launch", "--planner", "random", "--simulator", "mujoco", "--robot", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    assert "simulator 'mujoco' has no robot variant" in capsys.readouterr().err


def test_an_unknown_skill_variant_is_refused(capsys):
    assert main(["skills", "eval", "--skill", "throw", "--variant", "pinnn"]) == 2
    assert "--variant 'pinnn': expected one of pinn, nn, physics" in capsys.readouterr().err


def test_the_cli_imports_no_plugin_module():
    source = Path(phyplan.cli.__file__).read_text()
    assert "phyplan.plugins" not in source and "importlib" not in source


def test_a_preset_of_options_is_checked_like_given_ones(tasks):
    reg = Registry(autoload=False, blocked=())

    class _Bad:
        @hookimpl
        def phyplan_planners(self):
            return [PluginSpec("phyplan-typo", REG.get("planner", "phyplan").target, "", {"iteratons": 3})]

    reg.register(_Bad(), name="bad-preset")
    with pytest.raises(PluginLoadError, match="did you mean 'iterations'"):
        make_planner("phyplan-typo", tasks["launch"], reg)
