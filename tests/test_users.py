"""The users' side: reports and exports of any results folder, provenance, the CLI's version, help, plugin
summaries and logging, and the ``phyplan.solve`` API with its example script."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

import phyplan
from phyplan.bench.export import export
from phyplan.bench.report import bootstrap_ci, build, wilson
from phyplan.bench.results import load_results
from phyplan.cli import DEMO_CONTEXTS, main, parser
from phyplan.core.errors import ResultsError
from phyplan.run.results import TrialRecord

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "tests" / "data" / "smoke-sweep"


def _run(out: Path, task: str = "launch", planner: str = "random", contexts: int = 2, trials: int = 2) -> None:
    argv = ["run", task, "--planner", planner, "--contexts", str(contexts), "--trials", str(trials)]
    assert main([*argv, "--out", str(out), "--no-log"]) == 0


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    """A folder of two run folders, laid out as ``phyplan demo`` writes it."""
    root = tmp_path_factory.mktemp("demo")
    _run(root / "launch", "launch", "phyplan")
    _run(root / "bounce", "bounce", "phyplan", contexts=1, trials=3)
    return root


@pytest.mark.slow
def test_report_reads_a_run_folder_a_demo_folder_and_a_sweep(demo, tmp_path):
    text = build(demo / "launch").read_text()
    assert "| launch | phyplan | 2 |" in text and "(run)" in text
    text = build(demo).read_text()
    assert "| launch | phyplan | 2 |" in text and "| bounce | phyplan | 1 |" in text and "(folder)" in text
    for name in ("regret", "solved", "landings"):
        for fmt in ("png", "pdf"):
            assert (demo / f"{name}.{fmt}").stat().st_size > 1000
    assert "goal's footprint" in text
    sweep = tmp_path / "sweep"
    shutil.copytree(SWEEP, sweep)
    assert "(sweep)" in build(sweep).read_text()


@pytest.mark.slow
def test_report_prints_the_provenance_the_results_were_written_with(tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(SWEEP, sweep)
    lines = [json.loads(x) for x in (sweep / "sweeps.jsonl").read_text().splitlines()]
    lines[0]["provenance"] = {"phyplan": "9.9.9", "commit": "abc123", "packages": {"torch": "1.0.0"},
                              "started_at": "2020-01-01T00:00:00Z", "machine": {"cpus": 64}}  # fmt: skip
    (sweep / "sweeps.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    text = build(sweep).read_text()
    assert "phyplan 9.9.9, commit abc123, started 2020-01-01T00:00:00Z" in text and "torch 1.0.0" in text
    assert "64 CPU cores" in text and metadata.version("torch") not in text  # not the reader's environment


def test_a_folder_without_results_is_one_clear_error(tmp_path):
    with pytest.raises(ResultsError, match=r"expected run\.json"):
        load_results(tmp_path)


def test_export_writes_one_row_per_trial_with_every_field(demo, tmp_path):
    records = load_results(demo).records
    path = export(demo, "csv", tmp_path / "t.csv")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(records) == 2 * 2 + 1 * 3
    columns = set(rows[0])
    for f in dataclasses.fields(TrialRecord):
        if f.name in ("action", "realised_action"):
            continue
        assert any(c in (f.name, f"{f.name}_x") or c.startswith(f"{f.name}.") for c in columns), f.name
    # both tasks' action parameters, empty where a task has none
    assert {"action.phi", "action.theta", "action.psi", "action.height"} <= columns
    bounce = next(r for r in rows if r["task"] == "bounce")
    assert bounce["action.phi"] == "" and float(bounce["action.height"]) == pytest.approx(
        next(r for r in records if r.task == "bounce").action["height"]
    )
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(export(demo, "parquet", tmp_path / "t.parquet"))
    assert table.num_rows == len(records) and set(table.column_names) == columns
    assert table.column("regret").to_pylist() == [r.regret for r in records]
    assert main(["export", str(demo)]) == 0 and (demo / "trials.csv").exists()


def test_run_json_holds_provenance_with_resolved_options_and_weight_hashes(demo):
    run = json.loads((demo / "launch" / "run.json").read_text())
    prov = run["provenance"]
    assert prov["phyplan"] == metadata.version("phyplan") and prov["packages"]["torch"] == metadata.version("torch")
    assert prov["started_at"].endswith("Z") and prov["machine"]["cpus"] == os.cpu_count()
    # the planner's options as built: its constructor's defaults, not only what the command line gave
    assert prov["planners"]["phyplan"]["iterations"] > 0 and prov["simulator"]["id"] == "pybullet"
    assert prov["weights"], "the skills' weight files are hashed"
    package = Path(phyplan.__file__).parent
    for name, digest in prov["weights"].items():
        assert hashlib.sha256((package / name).read_bytes()).hexdigest() == digest
    if (ROOT / ".git").exists():
        assert prov["commit"] and len(prov["commit"].split("+")[0]) == 40


def test_intervals_for_small_samples():
    lo, hi = wilson(0, 5)
    assert lo == 0 and 0.4 < hi < 0.5  # Wilson: a zero success count still has an upper bound
    lo, hi = wilson(5, 5)
    assert hi == 1 and 0.5 < lo < 0.6
    lo, hi = bootstrap_ci([0.1, 0.2, 0.9])
    assert 0.1 <= lo < 0.4 < hi <= 0.9 and bootstrap_ci([0.1, 0.2, 0.9]) == (lo, hi)  # seeded


def test_version_help_defaults_and_plugin_summaries(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"phyplan {metadata.version('phyplan')}"
    assert phyplan.__version__ == metadata.version("phyplan")
    demo = parser()._subparsers._group_actions[0].choices["demo"]
    assert demo.get_default("contexts") == DEMO_CONTEXTS
    assert f"(default {DEMO_CONTEXTS})" in " ".join(demo.format_help().split())
    main(["plugins"])
    out = capsys.readouterr().out
    assert any(line.split()[:2] == ["planner", "random"] and len(line.split()) > 6 for line in out.splitlines())


def _cli(*argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "phyplan", *argv], capture_output=True, text=True, env=env, cwd=ROOT)


@pytest.mark.slow
def test_verbose_logs_to_stderr_and_the_pybullet_banner_is_kept_out(tmp_path):
    quiet = _cli("run", "launch", "--planner", "random", "--contexts", "1", "--trials", "1", "--no-log",
                 "--out", str(tmp_path / "a"))  # fmt: skip
    assert quiet.returncode == 0, quiet.stderr
    assert "pybullet build time" not in quiet.stderr + quiet.stdout and "DEBUG" not in quiet.stderr
    loud = _cli("run", "launch", "--planner", "random", "--contexts", "1", "--trials", "1", "--no-log",
                "--out", str(tmp_path / "b"), "-vv")  # fmt: skip
    assert loud.returncode == 0, loud.stderr
    assert "INFO phyplan.run.runner: starting" in loud.stderr and "DEBUG phyplan.run.runner: context 0 trial 0" in (
        loud.stderr
    )


def test_solve_returns_the_trials_as_a_table_and_is_deterministic(tmp_path):
    table = phyplan.solve("launch", planner="random", contexts=2, trials=2, seed=3)
    assert len(table) == 4 and table.columns[:5] == ["task", "planner", "seed", "context", "trial"]
    assert table.column("seed") == [3] * 4 and sorted({r["context"] for r in table}) == [0, 1]
    again = phyplan.solve("launch", planner="random", contexts=2, trials=2, seed=3, out=tmp_path / "kept")
    assert again.column("reward") == table.column("reward") and (tmp_path / "kept" / "results.jsonl").exists()
    assert "regret (mean ± 95% CI)" in table.summary()
    with pytest.raises(KeyError, match="columns"):
        table.column("nope")


@pytest.mark.slow
def test_the_example_script_runs():
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "solve.py"), "--contexts", "1", "--trials", "2"],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=240,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["phyplan", "random"] and "mean regret" in lines[0]


@pytest.mark.slow
def test_the_first_screen_needs_only_the_core_dependencies(tmp_path):
    """``pip install -e .`` (no extras) runs, reports and exports: the extras' packages are blocked here."""
    out = tmp_path / "core"
    script = (
        "import sys\n"
        "for name in ('gymnasium', 'stable_baselines3', 'ray', 'pandas', 'jsonschema', 'mkdocs'):\n"
        "    sys.modules[name] = None  # importing it raises ImportError\n"
        "from phyplan.cli import main\n"
        f"argv = ['run', 'launch', '--planner', 'phyplan', '--contexts', '1', '--trials', '2', '--out', {str(out)!r}]\n"
        "assert main(argv) == 0\n"
        f"assert main(['report', {str(out)!r}]) == 0 and main(['export', {str(out)!r}]) == 0\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    assert result.returncode == 0, result.stderr
    assert (out / "report.md").exists() and (out / "trials.csv").exists() and (out / "recordings").is_dir()


def test_logging_is_configured_once_however_often_main_runs():
    import logging

    from phyplan.cli import _configure_logging

    for verbose in (2, 1, 0):
        _configure_logging(verbose)
    logger = logging.getLogger("phyplan")
    assert [h.get_name() for h in logger.handlers].count("phyplan-cli") == 1 and logger.level == logging.WARNING


def test_a_runs_provenance_lists_only_the_weights_it_read(tmp_path):
    from phyplan.run.provenance import collect_weights, note_weights

    stray = tmp_path / "stray.pt"
    stray.write_bytes(b"not read by the run")
    note_weights(stray)  # read by this process before the run, by something else
    with collect_weights() as outer:
        _run(tmp_path / "random", planner="random", contexts=1, trials=1)
    run = json.loads((tmp_path / "random" / "run.json").read_text())
    assert run["provenance"]["weights"] == {} and outer == {}  # random reads no weights; the stray one is not listed


@pytest.mark.slow
def test_each_sweep_records_its_provenance_and_the_report_prints_it(tmp_path):
    from phyplan.bench import sweep
    from phyplan.bench.experiment import Experiment

    experiment = Experiment(name="tiny", tasks=["launch"], planners=["random", "phyplan"], contexts=1, trials=1)
    out = tmp_path / "sweep"
    sweep(experiment, out, executor="inline")
    (line,) = [json.loads(x) for x in (out / "sweeps.jsonl").read_text().splitlines()]
    prov = line["provenance"]
    assert set(prov["planners"]) == {"random", "phyplan"} and prov["planners"]["phyplan"]["iterations"] > 0
    shipped = Path(phyplan.__file__).parent / "plugins" / "skills" / "weights" / "throw-pinn.pt"
    assert prov["weights"]["plugins/skills/weights/throw-pinn.pt"] == hashlib.sha256(shipped.read_bytes()).hexdigest()
    text = build(out).read_text()
    assert f"**sweep {line['finished_at']}**" in text and f"started {prov['started_at']}" in text


@pytest.mark.slow
def test_a_missing_optional_dependency_names_its_extra(tmp_path):
    script = (
        "import sys\n"
        "sys.modules['stable_baselines3'] = None\n"
        "from phyplan.cli import main\n"
        f"sys.exit(main(['run', 'launch', '--planner', 'ppo', '--no-log', '--out', {str(tmp_path / 'p')!r}]))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    assert result.returncode == 2 and "pip install 'phyplan[rl]'" in result.stderr, result.stderr
