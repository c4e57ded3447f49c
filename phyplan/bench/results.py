"""Reading any results folder: a ``phyplan run`` folder, a ``phyplan bench`` sweep, or a folder of either (the demo).

``run`` writes one trial per line of ``results.jsonl`` beside ``run.json``; ``bench`` one episode per line beside
``experiment.json``. :func:`load_results` reads each with its own reader and returns the same trial records.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from phyplan.bench.sweep import EXPERIMENT_FILE, SWEEPS_FILE, load_records
from phyplan.core.errors import ResultsError
from phyplan.run.results import RUN_FILE, TrialRecord, read_results


@dataclass
class Results:
    """The trial records of a folder, its failed episodes, and what the folder says about how they were made."""

    directory: Path
    kind: str  # run | sweep | folder
    records: list[TrialRecord]
    failed: list[dict[str, Any]] = field(default_factory=list)
    experiment: dict[str, Any] = field(default_factory=dict)
    # (what, provenance) pairs: one per run session or sweep, in the order they ran
    provenance: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    sweeps: list[dict[str, Any]] = field(default_factory=list)


def _run(directory: Path, label: str) -> Results:
    run = json.loads((directory / RUN_FILE).read_text())
    records = read_results(directory)
    sessions = [("run", run["provenance"])] if "provenance" in run else []
    sessions += [("resumed", p) for p in run.get("resumed", [])]
    experiment = {"name": directory.name, "tasks": [run.get("task")], "planners": [{"id": run.get("planner")}]}
    return Results(
        directory, "run", records, experiment=experiment, provenance=[(f"{label}{w}", p) for w, p in sessions]
    )


def _sweep(directory: Path, label: str) -> Results:
    records, failed = load_records(directory)
    experiment = json.loads((directory / EXPERIMENT_FILE).read_text())
    path = directory / SWEEPS_FILE
    sweeps = [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []
    sessions = [(f"{label}sweep {s['finished_at']}", s["provenance"]) for s in sweeps if "provenance" in s]
    return Results(directory, "sweep", records, failed, experiment, sessions, sweeps)


def _one(directory: Path, label: str = "") -> Results | None:
    if (directory / EXPERIMENT_FILE).exists():
        return _sweep(directory, label)
    if (directory / RUN_FILE).exists():
        return _run(directory, label)
    return None


def load_results(directory: str | Path) -> Results:
    """The results of ``directory``: a run folder, a sweep folder, or a folder whose subfolders are either."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultsError(f"{directory}: no such folder")
    found = _one(directory)
    if found is not None:
        return found
    parts = [r for sub in sorted(p for p in directory.iterdir() if p.is_dir()) if (r := _one(sub, f"{sub.name}: "))]
    parts.sort(key=lambda r: r.provenance[0][1].get("started_at", "") if r.provenance else "")  # in the order run
    if not parts:
        raise ResultsError(
            f"{directory}: no results here (expected run.json from `phyplan run`, experiment.json from "
            "`phyplan bench`, or subfolders holding them, as `phyplan demo` writes)"
        )
    tasks = list(dict.fromkeys(t for p in parts for t in p.experiment.get("tasks", [])))
    planners = list({p.get("name") or p["id"]: p for r in parts for p in r.experiment.get("planners", [])}.values())
    records = sorted(
        (r for p in parts for r in p.records), key=lambda r: (r.task, r.planner, r.seed, r.context, r.trial)
    )
    return Results(
        directory,
        "folder",
        records,
        [f for p in parts for f in p.failed],
        {"name": directory.name, "tasks": tasks, "planners": planners},
        [s for p in parts for s in p.provenance],
        [s for p in parts for s in p.sweeps],
    )
