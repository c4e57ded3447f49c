"""The third-party example in examples/phyplan-ramp: installed, listed, conformant and usable in a run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every test here runs the fine simulator or a subprocess at length

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "phyplan-ramp"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """Install the example into its own folder, as pip would into an environment."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(EXAMPLE),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return target


def _phyplan(site: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, "-m", "phyplan", *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=300
    )


def test_the_example_plugins_are_listed(site):
    result = _phyplan(site, "plugins")
    assert result.returncode == 0, result.stderr
    rows = [line.split()[:5] for line in result.stdout.splitlines()]  # the summary follows
    assert ["skill", "ramp-roll", "phyplan-ramp", "0.1.0", "phyplan_ramp.skill:RampRoll"] in rows
    assert ["planner", "hill-climb", "phyplan-ramp", "0.1.0", "phyplan_ramp.planner:HillClimb"] in rows
    assert ["task", "ramp_throw", "phyplan-ramp", "0.1.0", "phyplan_ramp:tasks/ramp_throw.yaml"] in rows


def test_the_example_skill_passes_the_conformance_check(site):
    code = (
        "from phyplan.core import make_skill; from phyplan.conformance import check_skill; "
        "check_skill(make_skill('ramp-roll')); print('conformant')"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0 and "conformant" in result.stdout, result.stderr


def test_the_example_planner_runs_and_beats_its_first_trial(site, tmp_path):
    out = tmp_path / "run"
    result = _phyplan(
        site,
        "run",
        "launch",
        "--planner",
        "hill-climb",
        "--contexts",
        "4",
        "--trials",
        "5",
        "--out",
        str(out),
        "--no-log",
    )
    assert result.returncode == 0, result.stderr
    rows = {
        int(line.split()[0]): float(line.split()[2])
        for line in result.stdout.splitlines()
        if line.strip()[:1].isdigit()
    }
    assert rows[5] < rows[1], "hill climbing improves on the first (random) trial"


def test_a_task_file_written_without_python_runs(tmp_path):
    task = ROOT / "examples" / "tasks" / "steep_bounce.yaml"
    result = subprocess.run([sys.executable, "-m", "phyplan", "check", str(task)], capture_output=True, text=True)
    assert result.returncode == 0 and "ok" in result.stdout, result.stderr
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "phyplan",
            "run",
            str(task),
            "--planner",
            "random",
            "--contexts",
            "2",
            "--trials",
            "2",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr


def test_phyplan_plans_a_task_chained_from_the_example_skill(site, tmp_path):
    """The example task chains its own skill (ramp-roll, then throw); PhyPlan plans it via the coarse simulator."""
    result = _phyplan(
        site,
        "run",
        "ramp_throw",
        "--planner",
        "phyplan",
        "--contexts",
        "3",
        "--trials",
        "3",
        "--out",
        str(tmp_path / "run"),
        "--no-log",
    )
    assert result.returncode == 0, result.stderr
    rows = {
        int(line.split()[0]): float(line.split()[2])
        for line in result.stdout.splitlines()
        if line.strip()[:1].isdigit()
    }
    assert rows[3] < 0.1, result.stdout
