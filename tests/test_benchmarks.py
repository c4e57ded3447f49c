"""The benchmarks run: a smallest run of each cheap part, so that an API change cannot break them unseen."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from phyplan.taskfile.task import load_task

from phyplan.perception import Perceiver

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> str:
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_perception_benchmark_speed_part_runs():
    out = _run("benchmarks/perception.py", "--parts", "speed", "--frames", "2", "--tasks", "launch")
    row = [line for line in out.splitlines() if line.startswith("launch |")]
    assert len(row) == 1
    _, resolution, render_ms, detect_ms, fps = (cell.strip() for cell in row[0].split("|"))
    camera = Perceiver(load_task("launch")).camera
    assert resolution == f"{camera.width}x{camera.height}"
    # frames per second is what the two per-frame times add up to (to the printed rounding)
    total = float(render_ms) + float(detect_ms)
    assert float(render_ms) > 0 and abs(float(fps) - 1000 / total) <= 0.5 + 1000 * 0.1 / total**2 + 1e-9
