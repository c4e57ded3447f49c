"""The benchmarks run: a smallest run of each cheap part, so that an API change cannot break them unseen."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> str:
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_perception_benchmark_speed_part_runs():
    out = _run("benchmarks/perception.py", "--parts", "speed", "--frames", "2", "--tasks", "launch")
    row = [line for line in out.splitlines() if line.startswith("launch |")]
    assert len(row) == 1 and float(row[0].split("|")[-1]) > 0  # frames per second
