"""benchmarks/fairness.py runs: its tables on a stored sweep (the same contexts for every planner), its estimator."""

from __future__ import annotations

import pytest

from .test_benchmarks import ROOT, _run


def test_tables_use_the_contexts_every_planner_finished():
    out = _run("benchmarks/fairness.py", "tables", str(ROOT / "tests" / "data" / "smoke-sweep"))
    heads = [line for line in out.splitlines() if line.startswith("## ")]
    assert len(heads) == 4 and all("2 contexts, the same for every planner, 3 trials" in h for h in heads)
    assert "| PhyPlan | phyplan | " in out and "| phyplan-reward | not run" in out  # a planner the sweep lacks


def test_tables_join_sweeps_on_the_same_contexts(tmp_path):
    """Two sweeps that split the planners give the tables of the one sweep that ran them all."""
    import json
    import shutil

    sweep = ROOT / "tests" / "data" / "smoke-sweep"
    parts = [tmp_path / "a", tmp_path / "b"]
    lines = (sweep / "results.jsonl").read_text().splitlines()
    planners = sorted({json.loads(line)["key"].split("/")[1] for line in lines})
    assert len(planners) > 1
    for part, mine in zip(parts, (planners[:1], planners[1:]), strict=True):
        shutil.copytree(sweep, part)
        kept = [line for line in lines if json.loads(line)["key"].split("/")[1] in mine]
        (part / "results.jsonl").write_text("\n".join(kept) + "\n")
    whole = _run("benchmarks/fairness.py", "tables", str(sweep))
    assert _run("benchmarks/fairness.py", "tables", *map(str, parts)) == whole
    assert _run("benchmarks/fairness.py", "tables", str(parts[0])) != whole


@pytest.mark.slow
def test_estimator_part_runs():
    out = _run("benchmarks/fairness.py", "estimator", "--contexts", "2", "--tasks", "slide")
    (row,) = [line for line in out.splitlines() if line.startswith("slide | table_friction | ")]
    assert row.split(" | ")[2] in ("0/2 (0%)", "1/2 (50%)", "2/2 (100%)")


@pytest.mark.slow
def test_probes_part_runs():
    out = _run("benchmarks/fairness.py", "probes", "--contexts", "3")
    rows = [line.split(" | ") for line in out.splitlines()[1:] if " | " in line]
    assert [r[0] for r in rows] == ["slide", "bridge", "bounce"] and all(r[2] == "3" for r in rows)
