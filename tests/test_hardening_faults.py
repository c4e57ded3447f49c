"""Fault injection: a run and a sweep killed (SIGKILL) at random points, then resumed, end with exactly the records
(and, for the run, whole recordings) of an uninterrupted one: no trial lost, duplicated or changed."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time

import pytest

from phyplan.bench.sweep import load_records
from phyplan.run.recording import recording_ok, recording_path
from phyplan.run.results import read_results

pytestmark = pytest.mark.slow  # every test here runs the fine simulator or a subprocess at length

TIMING = {"plan_seconds", "sim_seconds", "adapt_seconds"}
ENV = {**os.environ, "PYTHONPATH": os.getcwd(), "PYTHONWARNINGS": "ignore"}


def _facts(records):
    return [{k: v for k, v in r.to_json().items() if k not in TIMING} for r in records]


def _kill_after(command: list[str], results, lines: int, extra: float) -> None:
    """Start ``command``, wait until ``results`` has ``lines`` lines, wait ``extra`` seconds more, then kill -9 it."""
    child = subprocess.Popen(command, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and child.poll() is None:
        if results.exists() and results.read_bytes().count(b"\n") >= lines:
            break
        time.sleep(0.01)
    time.sleep(extra)
    child.send_signal(signal.SIGKILL)
    child.wait()


def _finish(command: list[str]) -> None:
    done = subprocess.run([*command, "--resume"], env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Traceback" not in done.stderr


RUN = ["-m", "phyplan", "run", "bridge", "--planner", "random", "--contexts", "2", "--trials", "3", "--seed", "1"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "run"
    subprocess.run([sys.executable, *RUN, "--out", str(out)], env=ENV, check=True, capture_output=True, timeout=300)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_killed_run_resumes_to_the_uninterrupted_result(tmp_path, reference, seed):
    ref = reference
    out = tmp_path / "run"
    command = [sys.executable, *RUN, "--out", str(out)]
    rng = random.Random(seed)
    _kill_after([*command, "--resume"], out / "results.jsonl", rng.randrange(6), rng.uniform(0, 0.3))
    _finish(command)
    assert _facts(read_results(out)) == _facts(read_results(ref))
    paths = sorted(p.relative_to(out) for p in (out / "recordings").rglob("*.rrd"))
    assert paths == sorted(p.relative_to(ref) for p in (ref / "recordings").rglob("*.rrd"))
    assert all(recording_ok(recording_path(out, c, k)) for c in range(2) for k in range(3))
    assert not list(out.rglob("*.tmp"))


def test_a_killed_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    experiment = tmp_path / "exp.yaml"
    experiment.write_text("name: e\ntasks: [launch, slide]\nplanners: [random]\ncontexts: 3\ntrials: 2\n")
    bench = [sys.executable, "-m", "phyplan", "bench", str(experiment), "--executor", "inline"]
    subprocess.run([*bench, "--out", str(tmp_path / "ref")], env=ENV, check=True, capture_output=True, timeout=300)
    expected = _facts(load_records(tmp_path / "ref")[0])
    assert len(expected) == 12
    for seed in (0, 1):
        out = tmp_path / f"killed{seed}"
        rng = random.Random(seed)
        _kill_after([*bench, "--out", str(out)], out / "results.jsonl", rng.randrange(6), rng.uniform(0, 0.5))
        _finish([*bench, "--out", str(out)])
        records, failed = load_records(out)
        assert _facts(records) == expected and failed == []
