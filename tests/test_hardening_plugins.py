"""Misbehaving plugins and processes: every failure is one error naming the plugin and the call; a sweep loses one
episode, never itself; workers die with their parent; --workers, demo --out and report are safe."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from typing import Annotated

import numpy as np
import pytest
from pydantic import Field

import phyplan.core.registry as registry_module
from phyplan.bench import load_experiment, sweep
from phyplan.bench.sweep import RESULTS_FILE, load_records
from phyplan.cli import main
from phyplan.core import Planner, PluginError, PluginSpec, Registry, ResultsError, Simulator, hookimpl
from phyplan.core.types import LandingEvent, Outcome, Track
from phyplan.run.runner import RunConfig, run

from .conftest import fake_distribution

BEHAVIOURS = {
    "raise": lambda self, rng: 1 / 0,
    "exit": lambda self, rng: sys.exit(3),
    "nan": lambda self, rng: np.array([math.nan, 1.0]),
    "strings": lambda self, rng: ["left", "high"],
    "huge": lambda self, rng: [10**400, 1.0],
    "batch": lambda self, rng: self.task.action_space.sample(rng, 5),
    "none": lambda self, rng: None,
    "deep": lambda self, rng: self._propose(rng),  # RecursionError
}


class BadPlanner(Planner):
    id = "bad"

    def __init__(self, task, *, how: str = "raise", when: str = "propose", context: int = -1):
        super().__init__(task)
        self.how, self.when, self.only = how, when, context

    def _propose(self, rng):
        if self.when == "propose" and self.only in (-1, self.context.index):
            return BEHAVIOURS[self.how](self, rng)
        return self.task.action_space.sample(rng)

    def _observe(self, observation):
        if self.when == "observe":
            sys.exit(4) if self.how == "exit" else 1 / 0


class NanSimulator(Simulator):
    id = "nan-sim"

    def __init__(self, *, landing: Annotated[float, Field(allow_inf_nan=True)] = math.nan):
        self.landing = landing

    def _rollout(self, task, context, actions):
        track = Track(np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3)))
        return [Outcome(track, (self.landing, 0.0, 0.0), LandingEvent.REST, 1.0) for _ in actions]


class _Provider:
    @hookimpl
    def phyplan_planners(self):
        return [PluginSpec("bad", f"{__name__}:BadPlanner", "misbehaves")]

    @hookimpl
    def phyplan_simulators(self):
        return [PluginSpec("nan-sim", f"{__name__}:NanSimulator", "returns NaN")]


@pytest.fixture
def reg(monkeypatch):
    reg = Registry(autoload=False, blocked=())
    reg.register(_Provider(), name="bad-provider")
    monkeypatch.setattr(registry_module, "_REGISTRY", reg)
    return reg


@pytest.mark.parametrize("how", sorted(BEHAVIOURS))
def test_any_failure_of_propose_names_the_planner_and_the_call(tmp_path, reg, how):
    config = RunConfig(
        "launch",
        "bad",
        tmp_path / "r",
        contexts=1,
        trials=1,
        log=False,
        planner_options={"how": how},
        simulator="pybullet",
    )
    with pytest.raises(PluginError, match=r"^planner 'bad' failed in propose\(\)"):
        run(config, registry=reg)
    assert not (tmp_path / "r" / "results.jsonl").exists()


@pytest.mark.parametrize("how", ["raise", "exit"])
def test_a_failing_observe_names_the_planner(tmp_path, reg, how):
    options = {"how": how, "when": "observe"}
    config = RunConfig(
        "launch", "bad", tmp_path / "r", contexts=1, trials=1, log=False, planner_options=options, simulator="pybullet"
    )
    with pytest.raises(PluginError, match=r"planner 'bad' failed in observe\(\)"):
        run(config, registry=reg)


@pytest.mark.parametrize("landing", [math.nan, math.inf])
def test_a_simulator_returning_nan_names_the_simulator_and_writes_nothing(tmp_path, reg, landing):
    out = tmp_path / "r"
    config = RunConfig(
        "launch", "random", out, contexts=1, trials=1, log=False, simulator="nan-sim",
        simulator_options={"landing": landing},
    )  # fmt: skip
    with pytest.raises(PluginError, match=r"simulator 'nan-sim' failed in rollout\(\).*expected 3 finite numbers"):
        run(config, registry=reg)
    assert not (out / "results.jsonl").exists()


def test_a_cli_run_with_a_failing_plugin_is_one_clean_error(tmp_path, reg, capsys):
    argv = ["run", "launch", "--planner", "bad", "--option", "how=exit", "--out", str(tmp_path / "r"), "--no-log"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "planner 'bad' failed in propose(): SystemExit: 3" in err and "Traceback" not in err


def test_a_skill_predicting_nan_in_a_chain_is_named(tasks, monkeypatch):
    import torch

    from phyplan.core import make_simulator
    from phyplan.pinn import NetworkSkill

    monkeypatch.setattr(NetworkSkill, "_forward", lambda self, x: torch.full((len(x), len(self.outputs)), math.nan))
    sim = make_simulator("skills")
    task = tasks["launch"]
    with pytest.raises(PluginError, match=r"skill '\w+' failed in compose\(\): skill '\w+' predicted a non-finite"):
        sim.rollout(task, task.context(0, 0), task.action_space.sample(np.random.default_rng(0), 2))


def _experiment(tmp_path, planners: str, contexts: int = 3) -> object:
    path = tmp_path / "exp.yaml"
    path.write_text(f"name: e\ntasks: [launch]\nplanners: {planners}\ncontexts: {contexts}\ntrials: 1\n")
    return load_experiment(path)


def test_sys_exit_in_a_sweep_is_one_failed_episode(tmp_path, reg):
    experiment = _experiment(tmp_path, "[random, {id: bad, options: {how: exit, context: 1}}]")
    summary = sweep(experiment, tmp_path / "out", executor="inline")
    assert summary["failed"] == ["launch/bad/seed0/context1"]
    records, failed = load_records(tmp_path / "out")
    assert len(records) == 5 and "SystemExit" in failed[0]["error"]  # 3 random + 2 bad episodes kept


def test_sys_exit_at_plugin_import_names_the_plugin_and_the_others_load(tmp_path, monkeypatch):
    fake_distribution(
        tmp_path, "fake-exit", {"fake_exit_mod": "import sys\nsys.exit(7)\n"}, {"exiter": "fake_exit_mod"}
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry(autoload=True, blocked=())
    assert "random" in reg.ids("planner")
    [failure] = [f for f in reg.failures if f.plugin == "exiter"]
    assert failure.stage == "import" and "SystemExit: 7" in failure.error
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.getcwd()])}
    done = subprocess.run([sys.executable, "-m", "phyplan", "plugins"], capture_output=True, text=True, env=env)
    assert done.returncode == 0 and "exiter (fake-exit) at import: SystemExit: 7" in done.stdout


@pytest.mark.parametrize("workers", ["-2", "0", "1.5"])
def test_bad_workers_are_refused_at_once(tmp_path, capsys, workers):
    path = tmp_path / "exp.yaml"
    path.write_text("name: e\ntasks: [launch]\nplanners: [random]\ncontexts: 1\ntrials: 1\n")
    start = time.monotonic()
    with pytest.raises(SystemExit) if workers == "1.5" else _nothing():
        code = main(["bench", str(path), "--out", str(tmp_path / "o"), "--workers", workers])
        assert code == 2 and "--workers must be a whole number >= 1" in capsys.readouterr().err
    assert time.monotonic() - start < 10 and not (tmp_path / "o").exists()


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = subprocess.run(["ps", "-o", "stat=", "-p", str(pid)], capture_output=True, text=True).stdout.strip()
    return bool(status) and not status.startswith("Z")


@pytest.mark.slow
def test_workers_exit_when_the_sweep_is_killed(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text("name: e\ntasks: [launch]\nplanners: [random]\ncontexts: 40\ntrials: 5\n")
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    command = [sys.executable, "-m", "phyplan", "bench", str(path), "--out", str(tmp_path / "o"), "--workers", "2"]
    parent = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(_children(parent.pid)) < 3:  # 2 workers + the resource tracker
            time.sleep(0.2)
        children = _children(parent.pid)
        assert len(children) >= 2
        time.sleep(1.0)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(map(_alive, children)):
            time.sleep(0.2)
        assert not [c for c in children if _alive(c)]
    finally:
        for c in _children(parent.pid):
            os.kill(c, signal.SIGKILL)


def test_demo_never_deletes_other_runs_or_user_files(tmp_path, capsys):
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--planner", "random", "--contexts", "1", "--trials", "1", "--no-log"]
    assert main(argv) == 0
    mine = out / "launch" / "notes.txt"
    mine.write_text("my notes")
    other = out / "mine" / "run.json"
    other.parent.mkdir()
    other.write_text("{}")
    assert main(argv) == 0  # the same demo again: continued, nothing replaced
    assert mine.read_text() == "my notes" and other.read_text() == "{}"
    assert main([*argv[:-3], "--seed", "3", "--trials", "1", "--no-log"]) == 2  # a different run is refused
    assert "cannot resume a different run" in capsys.readouterr().err
    assert mine.read_text() == "my notes" and len((out / "launch" / "results.jsonl").read_text().splitlines()) == 1


@pytest.mark.slow
def test_report_on_a_run_folder_and_damaged_bench_lines(tmp_path, capsys):
    run(RunConfig("launch", "random", tmp_path / "run", contexts=1, trials=1, log=False, simulator="pybullet"))
    assert main(["report", str(tmp_path / "run")]) == 0  # a run folder has a report of its own
    assert "Traceback" not in capsys.readouterr().err
    experiment = _experiment(tmp_path, "[random]", contexts=2)
    sweep(experiment, tmp_path / "sw", executor="inline")
    path = tmp_path / "sw" / RESULTS_FILE
    good = path.read_text().splitlines()
    for damage in [
        lambda lines: [json.dumps({"key": 3}), *lines],
        lambda lines: [json.dumps({**json.loads(lines[0]), "records": "x"}), *lines[1:]],
        lambda lines: [lines[0].replace('"reward": ', '"reward": "high", "x": '), *lines[1:]],
        lambda lines: ["[1, 2]", *lines],
    ]:
        path.write_text("\n".join(damage(good)) + "\n")
        with pytest.raises(ResultsError):
            load_records(tmp_path / "sw")
        assert main(["report", str(tmp_path / "sw")]) == 2
        assert "Traceback" not in capsys.readouterr().err


def test_a_run_that_failed_before_its_first_trial_does_not_block_a_retry(tmp_path, reg):
    out = tmp_path / "r"
    with pytest.raises(PluginError):
        run(RunConfig("launch", "bad", out, contexts=1, trials=1, log=False, simulator="pybullet"), registry=reg)
    assert (out / "run.json").exists()
    assert (
        len(
            run(RunConfig("launch", "random", out, contexts=1, trials=1, log=False, simulator="pybullet"), registry=reg)
        )
        == 1
    )
    with pytest.raises(ResultsError, match="already holds a run"):
        run(RunConfig("launch", "random", out, contexts=1, trials=1, log=False, simulator="pybullet"), registry=reg)


@pytest.mark.parametrize(
    "field, value",
    [("hidden", 5), ("input_ranges", "x"), ("input_ranges", {"a": 3}), ("training", 5), ("output_scale", "x")],
)
def test_weights_config_of_the_wrong_types_is_a_clear_error(tmp_path, field, value):
    import shutil

    from phyplan.core import WeightsError
    from phyplan.core.registry import get_registry

    cls = get_registry().load("skill", "throw")
    source = cls.shipped_weights("pinn")
    shutil.copy(source, tmp_path / source.name)
    meta = json.loads(source.with_name(source.name + ".json").read_text())
    meta["config"][field] = value
    (tmp_path / (source.name + ".json")).write_text(json.dumps(meta))
    with pytest.raises(WeightsError, match=str(tmp_path)):
        cls("pinn", weights=tmp_path / source.name)
