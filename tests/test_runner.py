"""The runner: records, resume, determinism, shared contexts, and Rerun recordings that read back."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
import rerun as rr

from phyplan.core import ActionError, Planner, Registry, ResultsError
from phyplan.run.recording import recording_path
from phyplan.run.results import read_results
from phyplan.run.runner import RunConfig, run


def test_bridge_run_writes_records_and_recordings(tmp_path):
    out = tmp_path / "bridge"
    records = run(RunConfig("bridge", "random", out, contexts=3, trials=2, seed=0))
    assert len(records) == 6 and len(read_results(out)) == 6
    assert [(r.context, r.trial) for r in records] == [(c, k) for c in range(3) for k in range(2)]
    line = json.loads((out / "results.jsonl").read_text().splitlines()[0])
    assert set(line["action"]) == {"phi", "theta", "beta"}
    for key in ("reward", "regret", "success", "plan_seconds", "sim_seconds", "seed", "task", "planner"):
        assert key in line
    for r in records:
        path = recording_path(out, r.context, r.trial)
        verify = subprocess.run(["rerun", "rrd", "verify", str(path)], capture_output=True, text=True)
        assert verify.returncode == 0, verify.stderr
    reader = rr.chunk.RrdReader(recording_path(out, 2, 1))
    entities = set(reader.store().schema().entity_paths())
    for entity in (
        "/world/piece",
        "/world/trajectory",
        "/world/scene/bridge",
        "/world/scene/pendulum/bob",
        "/world/goal",
        "/metrics/reward",
        "/metrics/regret",
        "/log",
    ):
        assert entity in entities
    piece = reader.stream().filter(content="/world/piece").to_chunks()
    columns = {name for chunk in piece for name in chunk.to_record_batch().schema.names}
    assert "sim_time" in columns and "Transform3D:translation" in columns


def test_regret_is_best_so_far_and_solved_is_cumulative(tmp_path):
    records = run(RunConfig("launch", "random", tmp_path / "r", contexts=4, trials=4, seed=1, log=False))
    for c in range(4):
        recs = [r for r in records if r.context == c]
        assert [r.regret for r in recs] == pytest.approx([1 - max(x.reward for x in recs[: k + 1]) for k in range(4)])
        assert [r.solved for r in recs] == [any(x.success for x in recs[: k + 1]) for k in range(4)]
    assert not (tmp_path / "r" / "recordings").exists()


def _numbers(records):
    return [(r.context, r.trial, r.action, r.reward) for r in records]


def test_same_seed_same_numbers_and_shared_contexts(tmp_path):
    a = run(RunConfig("slide", "random", tmp_path / "a", contexts=2, trials=2, seed=3, log=False))
    b = run(RunConfig("slide", "random", tmp_path / "b", contexts=2, trials=2, seed=3, log=False))
    assert _numbers(a) == _numbers(b)
    c = run(RunConfig("slide", "random", tmp_path / "c", contexts=2, trials=2, seed=4, log=False))
    assert _numbers(a) != _numbers(c)
    # every planner sees the same goals for the same seed
    reg = Registry(autoload=False, blocked=())

    class Centre(Planner):
        id = "centre"

        def _propose(self, rng):
            return (self.task.action_space.low + self.task.action_space.high) / 2

    from phyplan.core import PluginSpec, hookimpl

    class Plugin:
        @hookimpl
        def phyplan_planners(self):
            return [PluginSpec("centre", f"{__name__}:_CENTRE")]

    globals()["_CENTRE"] = Centre
    reg.register(Plugin(), name="centre-plugin")
    d = run(RunConfig("slide", "centre", tmp_path / "d", contexts=2, trials=2, seed=3, log=False), registry=reg)
    assert [r.goal for r in d] == [r.goal for r in a]


def test_resume_continues_and_loses_nothing(tmp_path):
    out = tmp_path / "run"
    full = run(RunConfig("bounce", "random", tmp_path / "full", contexts=3, trials=3, seed=2))
    run(RunConfig("bounce", "random", out, contexts=2, trials=2, seed=2))
    # simulate a kill in the middle of writing a line
    with open(out / "results.jsonl", "a") as fh:
        fh.write('{"task": "bounce", "plan')
    with pytest.raises(ResultsError, match="pass --resume"):
        run(RunConfig("bounce", "random", out, contexts=3, trials=3, seed=2))
    with pytest.warns(UserWarning, match="incomplete last line"):
        resumed = run(RunConfig("bounce", "random", out, contexts=3, trials=3, seed=2, resume=True))
    assert _numbers(resumed) == _numbers(full)
    assert len(read_results(out)) == 9
    assert recording_path(out, 2, 2).exists()


def test_resume_after_a_kill_between_a_record_and_its_newline(tmp_path):
    out = tmp_path / "run"
    run(RunConfig("launch", "random", out, contexts=1, trials=2, seed=0, log=False))
    path = out / "results.jsonl"
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    records = run(RunConfig("launch", "random", out, contexts=2, trials=2, seed=0, log=False, resume=True))
    assert len(records) == 4 and len(read_results(out)) == 4


def test_resume_refuses_a_different_run(tmp_path):
    out = tmp_path / "run"
    run(RunConfig("launch", "random", out, contexts=1, trials=1, seed=0, log=False))
    with pytest.raises(ResultsError, match="seed: was 0, now 1"):
        run(RunConfig("launch", "random", out, contexts=1, trials=1, seed=1, log=False, resume=True))


def test_resume_detects_a_changed_record(tmp_path):
    out = tmp_path / "run"
    run(RunConfig("launch", "random", out, contexts=1, trials=2, seed=0, log=False))
    lines = (out / "results.jsonl").read_text().splitlines()
    first = json.loads(lines[0])
    first["reward"] += 0.5
    (out / "results.jsonl").write_text(json.dumps(first) + "\n")
    with pytest.raises(ResultsError, match=r"replays to reward|regret .* is not 1 - best reward"):
        run(RunConfig("launch", "random", out, contexts=1, trials=2, seed=0, log=False, resume=True))


def test_corrupt_line_in_the_middle_names_the_line(tmp_path):
    out = tmp_path / "run"
    run(RunConfig("launch", "random", out, contexts=2, trials=1, seed=0, log=False))
    lines = (out / "results.jsonl").read_text().splitlines()
    (out / "results.jsonl").write_text("not json\n" + "\n".join(lines) + "\n")
    with pytest.raises(ResultsError, match="line 1: corrupt trial record"):
        run(RunConfig("launch", "random", out, contexts=2, trials=1, seed=0, log=False, resume=True))


def test_a_planner_proposing_out_of_bounds_gets_a_clear_error(tasks):
    class Wild(Planner):
        id = "wild"

        def _propose(self, rng):
            return self.task.action_space.high * 2

    planner = Wild(tasks["launch"])
    planner.start(tasks["launch"].context(0, 0))
    with pytest.raises(ActionError, match=r"phi = 3\.14159 rad is outside its bounds"):
        planner.propose(np.random.default_rng(0))
