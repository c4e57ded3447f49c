"""Experiment sweeps: validation, resuming, failures, executors giving identical results, and the report."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest

from phyplan.bench import episodes, load_experiment, load_records, sweep
from phyplan.bench.pools import LocalPool
from phyplan.bench.report import build
from phyplan.bench.sweep import RESULTS_FILE, safe_run_episode
from phyplan.core import TaskFileError
from phyplan.core.errors import ResultsError
from phyplan.run.stats import auccess

DATA = Path(__file__).parent / "data" / "smoke-sweep"

TINY = """
name: tiny
tasks: [launch, bridge]
planners: [random, {id: phyplan-noadapt, name: noadapt, options: {iterations: 2, samples: 4}}]
contexts: 2
trials: 2
seeds: [0, 1]
"""


def experiment_file(tmp_path: Path, text: str = TINY) -> Path:
    path = tmp_path / "experiment.yaml"
    path.write_text(text)
    return path


def without_timings(out: Path) -> dict[str, list[dict]]:
    by_key = {}
    for line in (out / RESULTS_FILE).read_text().splitlines():
        d = json.loads(line)
        for r in d.get("records", []):
            for k in ("plan_seconds", "sim_seconds", "adapt_seconds"):
                r.pop(k)
        by_key[d["key"]] = d.get("records")
    return by_key


def test_episodes_cover_tasks_planners_seeds_contexts(tmp_path):
    experiment = load_experiment(experiment_file(tmp_path))
    keys = [e.key for e in episodes(experiment)]
    assert len(keys) == len(set(keys)) == 2 * 2 * 2 * 2
    assert "bridge/noadapt/seed1/context1" in keys
    # context-major: a sweep stopped early has the same contexts for every task and planner
    assert [k.split("/", 2)[2] for k in keys[:4]] == ["seed0/context0"] * 4
    assert keys[-1].endswith("seed1/context1")


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        (TINY.replace("trials: 2", "trials: 0"), "trials", "greater than 0"),
        (TINY.replace("contexts: 2", "contexts: 2\nwokers: 3"), "wokers", "unknown key"),
        (TINY.replace("[random,", "[randm,"), r"planners\[0\].id", "did you mean 'random'"),
        (TINY.replace("[launch, bridge]", "[launch, brige]"), r"tasks\[1\]", "did you mean 'bridge'"),
        (TINY.replace("name: noadapt", "name: random"), "planners", "found \\['random'\\] more than once"),
    ],
)
def test_invalid_experiment_files_name_the_field(tmp_path, text, where, message):
    with pytest.raises(TaskFileError, match=f"experiment.yaml: .* in experiment file\n  {where}: .*{message}"):
        load_experiment(experiment_file(tmp_path, text))


def test_schema_problems_and_unknown_plugins_are_reported_together(tmp_path):
    text = TINY.replace("trials: 2", "trials: 0").replace("[random,", "[randm,")
    with pytest.raises(TaskFileError, match="2 problem") as info:
        load_experiment(experiment_file(tmp_path, text))
    assert {path for path, _ in info.value.problems} == {"trials", "planners[0].id"}


@pytest.mark.slow
def test_resume_after_a_kill_loses_and_duplicates_nothing(tmp_path):
    experiment = load_experiment(experiment_file(tmp_path))
    whole = tmp_path / "whole"
    sweep(experiment, whole, executor="inline")

    class Killed(Exception):
        pass

    def kill_after_five(done, total):
        if done == 5:
            raise Killed

    cut = tmp_path / "cut"
    with pytest.raises(Killed):
        sweep(experiment, cut, executor="inline", progress=kill_after_five)
    with (cut / RESULTS_FILE).open("a") as fh:
        fh.write('{"key": "launch/random/seed0/con')  # the line in flight when the process died
    with pytest.raises(ResultsError, match="--resume"):
        sweep(experiment, cut, executor="inline")
    summary = sweep(experiment, cut, executor="inline", resume=True)
    assert summary["skipped"] == 5 and summary["episodes"] == 11
    keys = [json.loads(x)["key"] for x in (cut / RESULTS_FILE).read_text().splitlines()]
    assert len(keys) == len(set(keys)) == 16
    assert without_timings(cut) == without_timings(whole)


def test_a_sweep_of_some_tasks_resumes_into_the_whole_experiment(tmp_path):
    experiment = load_experiment(experiment_file(tmp_path))
    whole = tmp_path / "whole"
    sweep(experiment, whole, executor="inline")
    part = tmp_path / "part"
    first = sweep(experiment, part, executor="inline", tasks=["bridge"])
    assert first["episodes"] == 8 and first["tasks"] == ["bridge"]
    assert {json.loads(x)["key"].split("/")[0] for x in (part / RESULTS_FILE).read_text().splitlines()} == {"bridge"}
    rest = sweep(experiment, part, executor="inline", resume=True)
    assert rest["skipped"] == 8 and rest["episodes"] == 8
    assert without_timings(part) == without_timings(whole)
    with pytest.raises(ResultsError, match="'slide' is not one of experiment 'tiny'"):
        sweep(experiment, tmp_path / "other", executor="inline", tasks=["slide"])


@pytest.mark.slow
def test_a_changed_experiment_does_not_resume(tmp_path):
    out = tmp_path / "out"
    sweep(
        load_experiment(experiment_file(tmp_path, TINY.replace("seeds: [0, 1]", "seeds: [0]"))), out, executor="inline"
    )
    with pytest.raises(ResultsError, match=r"different experiment .*seeds"):
        sweep(load_experiment(experiment_file(tmp_path)), out, executor="inline", resume=True)


@pytest.mark.slow
def test_a_planner_that_raises_does_not_stop_the_sweep(tmp_path, monkeypatch):
    import phyplan.core.factory as factory

    real = factory.make_planner

    def flaky(planner_id, task, *args, **options):
        planner = real(planner_id, task, *args, **options)
        if planner_id == "random" and task.id == "bridge":
            original = planner.start

            def start(context):
                if context.index == 1:
                    raise RuntimeError("this planner cannot handle context 1")
                original(context)

            planner.start = start
        return planner

    monkeypatch.setattr(factory, "make_planner", flaky)
    out = tmp_path / "out"
    summary = sweep(load_experiment(experiment_file(tmp_path)), out, executor="inline")
    assert sorted(summary["failed"]) == ["bridge/random/seed0/context1", "bridge/random/seed1/context1"]
    lines = [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]
    failed = [x for x in lines if x["status"] == "failed"]
    assert {x["attempt"] for x in failed} == {2}  # retried once
    assert all("cannot handle context 1" in x["error"] for x in failed)
    records, failures = load_records(out)
    assert len(failures) == 2 and len(records) == (16 - 2) * 2


_MARKERS = "PHYPLAN_TEST_DEATH_MARKERS"


def die_once(episode):
    """Kill the worker the first time it gets context 1 of launch/random/seed0."""
    marker = Path(os.environ[_MARKERS]) / "died"
    if episode.key == "launch/random/seed0/context1" and not marker.exists():
        marker.write_text("x")
        os._exit(3)
    return safe_run_episode(episode)


@pytest.mark.slow
def test_a_worker_that_dies_is_replaced_and_its_episode_retried(tmp_path, monkeypatch):
    monkeypatch.setenv(_MARKERS, str(tmp_path))
    experiment = load_experiment(experiment_file(tmp_path, TINY.replace("[launch, bridge]", "[launch]")))
    out = tmp_path / "out"
    summary = sweep(experiment, out, executor=LocalPool(2, function=die_once))
    assert (tmp_path / "died").exists() and summary["failed"] == []
    lines = [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]
    assert len(lines) == 8 and all(x["status"] == "ok" for x in lines)
    assert any(x["attempt"] == 2 for x in lines)


@pytest.mark.slow
def test_executors_give_identical_results(tmp_path):
    experiment = load_experiment(experiment_file(tmp_path, TINY.replace("seeds: [0, 1]", "seeds: [0]")))
    results = {}
    for executor in ("inline", "local", "ray"):
        out = tmp_path / executor
        summary = sweep(experiment, out, executor=executor, workers=2)
        assert summary["failed"] == [] and summary["executor"] == executor
        results[executor] = without_timings(out)
    assert results["inline"] == results["local"] == results["ray"]
    assert len(results["inline"]) == 8


def test_auccess_weights_early_attempts_more():
    w1, w2 = math.log(2), math.log(3 / 2)
    assert auccess([0.0, 1.0]) == pytest.approx(w2 / (w1 + w2))
    assert auccess([1.0, 1.0, 1.0]) == pytest.approx(1.0)
    assert auccess([1.0, 0.0]) > auccess([0.0, 1.0])


@pytest.mark.slow
def test_the_report_builds_from_a_results_file(tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(DATA, out)
    report = build(out).read_text()
    for png in ("regret.png", "solved.png", "landings.png"):
        assert (out / png).stat().st_size > 1000
    records, _ = load_records(out)
    assert "## Regret after each real trial" in report and "hifi" not in report.split("## Planning time")[1][:10]
    # one row per (task, planner) with its AUCCESS, computed from the records
    for task in ("launch", "slide", "bounce", "bridge"):
        rs = [r for r in records if r.task == task and r.planner == "random"]
        solved = [sum(r.solved for r in rs if r.trial == k) / 2 for k in range(3)]
        row = f"| {task} | random | " + " | ".join(f"{s:.0%}" for s in solved) + f" | {auccess(solved):.3f} |"
        assert row in report


@pytest.mark.slow
def test_phyplan_run_and_a_sweep_agree(tmp_path):
    from phyplan.run.runner import RunConfig, run

    experiment = load_experiment(experiment_file(tmp_path, TINY.replace("seeds: [0, 1]", "seeds: [0]")))
    sweep(experiment, tmp_path / "sweep", executor="inline")
    swept, _ = load_records(tmp_path / "sweep")
    options = {"iterations": 2, "samples": 4}
    ran = run(
        RunConfig(
            "bridge",
            "phyplan-noadapt",
            tmp_path / "run",
            2,
            2,
            planner_options=options,
            log=False,
            simulator="pybullet",
        )
    )
    mine = [r for r in swept if r.task == "bridge" and r.planner == "noadapt"]
    assert [(r.context, r.trial, r.action, r.reward) for r in ran] == [
        (r.context, r.trial, r.action, r.reward) for r in mine
    ]
