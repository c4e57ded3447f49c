"""The fidelity and planning benchmarks run: a smallest run of each, so that an API change cannot break them unseen."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from phyplan.run.stats import auccess

pytestmark = pytest.mark.slow  # every test here runs the fine simulator or a subprocess at length

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> str:
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_the_fidelity_benchmark_prints_landing_and_per_skill_errors():
    out = _run("benchmarks/fidelity.py", "--actions", "4", "--tasks", "slide")
    row = next(line.split() for line in out.splitlines() if line.startswith("slide "))
    median, p90, worst = (float(v) for v in row[1:4])
    assert 0 <= median <= p90 <= worst
    rows = [line.split() for line in out.splitlines() if line.startswith("slide ")]
    assert [r[2] for r in rows if r[1].endswith(".") and r[1][:-1].isdigit()] == ["swing", "hit", "slide", "throw"]


def test_the_planning_benchmark_prints_trial_efficiency_and_the_prior_bound():
    out = _run(
        "benchmarks/planning.py",
        *("--contexts", "2", "--trials", "2", "--tasks", "slide", "--planners", "phyplan-point"),
        *("--bound-actions", "20", "--bound-settings", "2", "--timing", "1"),
    )
    head, row = (line.split(" | ") for line in out.splitlines()[:2])
    assert head[head.index("solved@1")] and row[1] == "phyplan-point" and row[2] == "2"
    cells = dict(zip(head, row, strict=True))
    solved = [float(cells[f"solved@{k}"].rstrip("%")) / 100 for k in (1, 2)]
    # two trials of a 10-trial AUCCESS: a lower bound unless every context was solved within them
    bound = "" if solved[-1] == 1.0 else "≥"
    assert cells["AUCCESS@10"] == f"{bound}{auccess([solved[0]] + [solved[1]] * 9):.3f}"
    assert 1.0 <= float(cells["trials to success"].split(" ± ")[0]) <= 3.0
    assert "slide: prior bound on regret@1" in out
    cpu = next(line for line in out.splitlines() if "planning CPU s per trial" in line)
    assert float(cpu.rsplit("phyplan-point ", 1)[1]) > 0
