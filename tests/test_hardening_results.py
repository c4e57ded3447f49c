"""Results and recordings under damage: resume checks every record and recording, one writer per folder, a full disk
is a clear error that keeps nothing half-written, NaN never reaches a file, a goal on the piece's start is refused."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys

import pytest

from phyplan.core import ResultsError
from phyplan.run.recording import recording_ok, recording_path
from phyplan.run.results import RESULTS_FILE, OutputLock, ResultsStore, read_results
from phyplan.run.runner import RunConfig, run

from .conftest import write_task
from .test_taskspec import GOOD


def _run(out, *, contexts=2, trials=2, log=False, resume=False, planner="random"):
    return run(
        RunConfig(
            "launch",
            planner,
            out,
            contexts=contexts,
            trials=trials,
            seed=0,
            log=log,
            resume=resume,
            simulator="pybullet",
        )
    )


def _lines(out):
    return [json.loads(x) for x in (out / RESULTS_FILE).read_text().splitlines()]


def _write(out, lines):
    (out / RESULTS_FILE).write_text("".join(json.dumps(x) + "\n" for x in lines))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    _run(out)
    return out


def _damaged(tmp_path, finished, edit):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("run.json", RESULTS_FILE):
        (out / name).write_bytes((finished / name).read_bytes())
    lines = _lines(out)
    edit(lines)
    _write(out, lines)
    return out


def _set(i, key, value):
    def edit(lines):
        lines[i][key] = value

    return edit


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda lines: lines.insert(1, lines[1]), "expected 0..2 in order, each once"),  # a duplicated line
        (lambda lines: lines.pop(0), "context 0 has trials [1]"),  # a deleted line
        (_set(1, "trial", 5), "context 0 has trials [0, 5]"),  # renumbered
        (_set(0, "reward", 0.99), "regret"),  # an edited reward in a finished context
        (_set(1, "regret", -3.0), "regret -3.0 is not 1 - best reward"),
        (_set(0, "solved", True), "solved is True"),
        (_set(0, "goal", [9.0, 9.0, 0.0]), "replays to goal"),
        (_set(2, "landing", [1.0, 1.0, 0.0]), "replays to landing"),
        (_set(2, "reward", float("nan")), "reward is nan"),  # NaN, as Python writes it
        (_set(2, "context", -1), "context is -1"),
        (_set(2, "seed", 4), "seed is 4, but this run's is 0"),
        (_set(2, "event", "exploded"), "event is 'exploded'"),
        (_set(2, "action", {"phi": "left", "theta": 1.0}), "action is"),
        (_set(2, "action", {"phi": 50.0, "theta": 1.0}), "outside its bounds"),
    ],
)
def test_resume_refuses_damaged_results(tmp_path, finished, edit, words):
    out = _damaged(tmp_path, finished, edit)
    with pytest.raises(ResultsError) as info:
        _run(out, resume=True)
    assert words in str(info.value)


def test_an_edited_action_of_a_finished_context_is_caught_by_its_replay(tmp_path, finished):
    def edit(lines):
        lines[0]["action"]["phi"] += 0.01

    out = _damaged(tmp_path, finished, edit)
    with pytest.raises(ResultsError, match="replays to"):
        _run(out, resume=True)


def test_read_results_checks_too(tmp_path, finished):
    out = _damaged(tmp_path, finished, lambda lines: lines.insert(1, lines[1]))
    with pytest.raises(ResultsError, match="each once"):
        read_results(out)
    assert len(read_results(finished)) == 4


def test_a_second_writer_is_refused(tmp_path, finished):
    with OutputLock(finished), pytest.raises(ResultsError, match="being written by another phyplan process"):
        _run(finished, resume=True)
    assert len(_lines(finished)) == 4
    _run(finished, resume=True)  # released: resumes (nothing left to do)
    assert len(_lines(finished)) == 4


def test_a_second_process_is_refused_while_the_first_writes(tmp_path, finished):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from phyplan.run.results import OutputLock\n"
         "with OutputLock(sys.argv[1]):\n    print('held', flush=True); time.sleep(30)", str(finished)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ResultsError, match=f"pid {holder.pid}"):
            _run(finished, resume=True)
    finally:
        holder.kill()
        holder.wait()
    _run(finished, resume=True)  # a killed holder's lock is gone with it


def test_resume_rewrites_missing_truncated_and_altered_recordings(tmp_path):
    out = tmp_path / "run"
    _run(out, contexts=2, trials=2, log=True)
    paths = [recording_path(out, c, k) for c in range(2) for k in range(2)]
    assert all(map(recording_ok, paths))
    assert not list(out.rglob("*.tmp"))
    paths[0].unlink()  # missing
    paths[1].write_bytes(paths[1].read_bytes()[:500])  # truncated
    data = bytearray(paths[3].read_bytes())
    data[-10] ^= 0xFF
    paths[3].write_bytes(bytes(data))  # altered
    assert [recording_ok(p) for p in paths] == [False, False, True, False]
    _run(out, contexts=2, trials=2, log=True, resume=True)
    assert all(map(recording_ok, paths)) and len(_lines(out)) == 4
    verify = subprocess.run(["rerun", "rrd", "verify", *map(str, paths)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr


def _limited(limit: int):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG) instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.slow
def test_a_full_disk_is_a_clear_error_and_keeps_no_partial_file(tmp_path):
    out = tmp_path / "run"
    command = [sys.executable, "-m", "phyplan", "run", "launch", "--planner", "random", "--contexts", "1",
               "--trials", "2", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    done = subprocess.run(command, capture_output=True, text=True, preexec_fn=_limited(20_000), env=env, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "cannot write the recording" in done.stderr and "Traceback" not in done.stderr
    files = [p for p in out.rglob("*") if p.is_file()]
    assert not [p for p in files if p.suffix == ".tmp" or (p.stat().st_size == 0 and p.name != ".lock")]
    assert not recording_path(out, 0, 0).exists()
    assert len(_lines(out)) == 1  # the trial's result was saved before its recording failed
    done = subprocess.run([*command, "--resume"], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert recording_ok(recording_path(out, 0, 0)) and recording_ok(recording_path(out, 0, 1))
    assert len(_lines(out)) == 2


def test_a_full_results_file_keeps_no_partial_line(tmp_path):
    store = ResultsStore(tmp_path / "run", {"task": "launch", "planner": "random", "seed": 0}, resume=False)
    record = read_results_record()
    store.results_path.symlink_to("/dev/full")
    with pytest.raises(ResultsError, match="cannot write the trial record"):
        store.append(record)
    assert store.records == []


def read_results_record():
    from phyplan.run.results import TrialRecord

    return TrialRecord("launch", "random", 0, 0, 0, {"phi": 0.1, "theta": 1.0}, 0.5, 0.5, False, False, 0.2,
                       [0.0, 0.0, 0.0], "contact", [0.2, 0.0, 0.0], 0.0, 0.0)  # fmt: skip


def test_nan_is_never_written(tmp_path):
    store = ResultsStore(tmp_path / "run", {"task": "launch", "planner": "random", "seed": 0}, resume=False)
    from dataclasses import replace

    with pytest.raises(ResultsError, match="reward is nan"):
        store.append(replace(read_results_record(), reward=float("nan")))
    assert not store.results_path.exists() or store.results_path.read_text() == ""


def test_a_goal_on_the_piece_start_is_refused(tmp_path):
    text = GOOD.replace(
        "polar: {angle: [-pi, pi], distance: [0.2, 0.5]}", "regions: [{x: [-1e-5, 1e-5], y: [-1e-5, 1e-5]}]"
    )
    from phyplan.core import PhyPlanError
    from phyplan.taskfile.task import load_task


    task = load_task(write_task(tmp_path, text))
    with pytest.raises(PhyPlanError, match=r"context.goal: 100 goals drawn .* within 0.001 m of the piece's start"):
        task.context(0, 0)
    mixed = GOOD.replace(
        "polar: {angle: [-pi, pi], distance: [0.2, 0.5]}", "polar: {angle: [-pi, pi], distance: [0.0, 0.002]}"
    )
    task = load_task(write_task(tmp_path, mixed))
    assert min(task.context(0, i).init_distance for i in range(300)) >= 1e-3


def test_out_problems_are_clear_errors(tmp_path, capsys):
    from phyplan.cli import main

    a_file = tmp_path / "file"
    a_file.write_text("mine")
    for out, words in [(a_file, "is a file"), (a_file / "sub", "which is a file"), ("", "is empty"), (" ", "is empty")]:
        code = main(["run", "launch", "--planner", "random", "--contexts", "1", "--trials", "1", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and words in err and "Traceback" not in err, err
    assert a_file.read_text() == "mine"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_out_is_a_clear_error(tmp_path, capsys):
    from phyplan.cli import main

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    assert main(["run", "launch", "--planner", "random", "--out", str(ro / "x")]) == 2
    assert "cannot write there" in capsys.readouterr().err
