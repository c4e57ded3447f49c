"""Running an experiment's episodes on an executor, each finished episode appended to ``results.jsonl`` at once.

``DIR/experiment.json`` holds the validated experiment (a resumed sweep must match it); ``DIR/results.jsonl``
one line per finished episode: ``{"key", "status": "ok", "records": [...]}`` or ``{"key", "status": "failed",
"error"}``. ``--resume`` skips episodes whose last line is ``ok``. An episode that raises, or whose worker dies,
is retried once; if it fails again it is recorded as failed and the sweep goes on. Any failure inside an episode
(an exception, a plugin's sys.exit(), a non-finite result) is that episode's failure, never the sweep's. While a sweep
writes ``DIR`` it holds the folder's lock; every line read back is checked.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from phyplan.bench.experiment import Episode, Experiment, episodes
from phyplan.bench.pools import Pool, check_workers, make_pool
from phyplan.core.errors import ResultsError
from phyplan.core.weights import atomic_write
from phyplan.run.results import OutputLock, TrialRecord, append_line, check_contexts, check_out_dir, check_record

EXPERIMENT_FILE = "experiment.json"
RESULTS_FILE = "results.jsonl"
SWEEPS_FILE = "sweeps.jsonl"
RETRIES = 1

_TASKS: dict[str, Any] = {}
_SIMULATORS: dict[tuple[str, str], Any] = {}


def run_episode(episode: Episode) -> dict[str, Any]:
    """Play one episode in this process: a fresh planner; the task and fine simulator are cached per process."""
    from phyplan.run.runner import single_threaded

    with single_threaded():
        return _play(episode)


def _play(episode: Episode) -> dict[str, Any]:
    from phyplan.core.factory import make_planner, make_simulator
    from phyplan.run.runner import play
    from phyplan.taskfile.task import load_task

    start = time.perf_counter()
    if episode.task not in _TASKS:
        _TASKS[episode.task] = load_task(episode.task)
    task = _TASKS[episode.task]
    sim_key = (episode.simulator, json.dumps(episode.simulator_options, sort_keys=True))
    if sim_key not in _SIMULATORS:
        _SIMULATORS[sim_key] = make_simulator(episode.simulator, **episode.simulator_options)
    _SIMULATORS[sim_key].prepare(task)
    planner = make_planner(episode.planner_id, task, **episode.options)
    try:
        records = play(
            task,
            planner,
            _SIMULATORS[sim_key],
            task.context(episode.seed, episode.context),
            seed=episode.seed,
            trials=episode.trials,
            label=episode.planner,
        )
    finally:
        planner.close()
    return {
        "key": episode.key,
        "status": "ok",
        "records": [dataclasses.asdict(r) for r in records],
        "seconds": time.perf_counter() - start,
        "worker": os.getpid(),
    }


def safe_run_episode(episode: Episode) -> dict[str, Any]:
    """:func:`run_episode`, with any failure (SystemExit included) returned as a failed result (the worker lives on)."""
    try:
        result = run_episode(episode)
        for i, r in enumerate(result["records"]):
            check_record(r, f"episode {episode.key}, trial {i}")
        json.dumps(result, allow_nan=False)
        return result
    except (Exception, SystemExit) as exc:
        return {
            "key": episode.key,
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=8),
        }


class EpisodeLog:
    """``results.jsonl`` of a sweep: read back (a half-written last line is dropped) and appended line by line."""

    def __init__(self, directory: Path, *, repair: bool = True):
        self.path = directory / RESULTS_FILE
        self.lines: list[dict[str, Any]] = []
        if self.path.is_file():
            raw = self.path.read_bytes().split(b"\n")
            while raw and not raw[-1].strip():
                raw.pop()
            for i, line in enumerate(raw):
                try:
                    data = json.loads(line)
                except ValueError:
                    if i < len(raw) - 1:
                        raise ResultsError(f"{self.path}: line {i + 1} is not JSON; the file is damaged") from None
                    if repair:  # the last line of a killed sweep: keep the file consistent by dropping it
                        self.path.write_bytes(b"".join(line + b"\n" for line in raw[:-1]))
                    break
                self.lines.append(_check_line(data, f"{self.path}, line {i + 1}"))

    def finished(self) -> set[str]:
        status: dict[str, str] = {}
        for line in self.lines:
            status[line["key"]] = line["status"]
        return {k for k, s in status.items() if s == "ok"}

    def append(self, line: dict[str, Any]) -> None:
        append_line(self.path, line, f"the result of episode {line['key']}")
        self.lines.append(line)


def _check_line(data: Any, where: str) -> dict[str, Any]:
    """One line of a sweep's results.jsonl, checked: its key, its status, and (if ok) its trial records."""
    hint = " (a `phyplan run` folder? `phyplan report` reads the folders of `phyplan bench`)"
    if not isinstance(data, dict) or not isinstance(data.get("key"), str) or data.get("status") not in ("ok", "failed"):
        raise ResultsError(f"{where}: not an episode line of a sweep's results{hint}")
    if data["status"] == "ok":
        records = data.get("records")
        if not isinstance(records, list) or not records:
            raise ResultsError(f"{where}: episode {data['key']} is ok but holds no trial records; the file is damaged")
        fields = {f.name for f in dataclasses.fields(TrialRecord)}
        checked = [
            check_record({k: v for k, v in r.items() if k in fields} if isinstance(r, dict) else r, where)
            for r in records
        ]
        check_contexts(checked, where)
        first = checked[0]
        if not data["key"].endswith(f"/{first.planner}/seed{first.seed}/context{first.context}"):
            raise ResultsError(f"{where}: episode {data['key']} holds the records of another episode; damaged file")
        if len({r.context for r in checked}) != 1:
            raise ResultsError(f"{where}: episode {data['key']} mixes contexts; the file is damaged")
    return data


def _prepare(experiment: Experiment, out: Path, resume: bool) -> EpisodeLog:
    identity = experiment.model_dump(mode="json")
    path = out / EXPERIMENT_FILE
    if path.exists() or (out / RESULTS_FILE).exists():
        if not resume:
            raise ResultsError(f"{out} already holds a sweep; pass --resume to continue it, or choose another --out")
        try:
            saved = json.loads(path.read_text(encoding="utf-8")) if path.exists() else None
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{path}: cannot read the experiment description ({exc})") from None
        if saved != identity:
            changed = sorted(k for k in identity if (saved or {}).get(k) != identity[k])
            raise ResultsError(f"{out}: cannot resume a different experiment (changed: {', '.join(changed)})")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda fh: fh.write(json.dumps(identity, indent=2, sort_keys=True).encode()))
    return EpisodeLog(out)


def sweep(
    experiment: Experiment,
    out: str | Path,
    *,
    executor: str | Pool = "local",
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
    tasks: Sequence[str] | None = None,
    **executor_options: Any,
) -> dict[str, Any]:
    """Run every unfinished episode (of ``tasks`` only, when given: a later ``resume`` runs the rest into the same
    folder); return a summary (episodes run, failed, wall seconds)."""
    check_workers(workers)
    out = check_out_dir(out)
    if tasks is not None:
        unknown = sorted(set(tasks) - set(experiment.tasks))
        if unknown:
            raise ResultsError(
                f"task {unknown[0]!r} is not one of experiment {experiment.name!r}'s tasks; expected one of "
                f"{', '.join(experiment.tasks)}"
            )
    with OutputLock(out):
        return _sweep(experiment, out, executor, workers, resume, progress, executor_options, tasks)


def _sweep(
    experiment: Experiment,
    out: Path,
    executor: str | Pool,
    workers: int | None,
    resume: bool,
    progress: Callable[[int, int], None] | None,
    executor_options: dict[str, Any],
    tasks: Sequence[str] | None = None,
) -> dict[str, Any]:
    log = _prepare(experiment, out, resume)
    every = [e for e in episodes(experiment) if tasks is None or e.task in tasks]
    done = log.finished()
    todo = [e for e in every if e.key not in done]
    if isinstance(executor, str):
        runner = make_pool(executor, safe_run_episode, workers, **executor_options)
    else:
        runner = executor
    started = time.time()
    start = time.perf_counter()
    failed: list[str] = []
    finished = len(every) - len(todo)
    if progress is not None:
        progress(finished, len(every))
    try:
        for episode, result, attempt in _with_retries(runner, todo):
            if result["status"] == "ok" or attempt > RETRIES:
                log.append({**result, "attempt": attempt})
                finished += 1
                if result["status"] != "ok":
                    failed.append(episode.key)
                    logging.getLogger(__name__).warning("episode %s failed: %s", episode.key, result.get("error"))
                if progress is not None:
                    progress(finished, len(every))
    finally:
        runner.close()
    summary = {
        "experiment": experiment.name,
        "executor": runner.name,
        "workers": runner.workers,
        "tasks": list(tasks) if tasks is not None else list(experiment.tasks),
        "episodes": len(todo),
        "skipped": len(every) - len(todo),
        "failed": failed,
        "wall_seconds": time.perf_counter() - start,
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "provenance": _provenance(experiment, started),
    }
    append_line(out / SWEEPS_FILE, summary, "the sweep's summary")
    return summary


def _provenance(experiment: Experiment, started: float) -> dict[str, Any]:
    """The sweep's provenance; its weights are every shipped weight file (episodes read theirs in workers)."""
    from phyplan.run.provenance import provenance, resolved_options, shipped_weights

    return provenance(
        planners={p.label: resolved_options("planner", p.id, p.options) for p in experiment.planners},
        simulator={
            "id": experiment.simulator,
            "options": resolved_options("simulator", experiment.simulator, experiment.simulator_options),
        },
        weights=shipped_weights(),
        started=started,
    )


def _with_retries(runner: Pool, todo: list[Episode]) -> Iterator[tuple[Episode, dict[str, Any], int]]:
    """Yield (episode, result, attempt) as results arrive; a failed episode is submitted again once.

    At most ``2 × workers`` episodes are in flight, so a killed sweep loses only those.
    """
    queue = [(e, 1) for e in reversed(todo)]
    in_flight: dict[Any, tuple[Episode, int]] = {}
    limit = 2 * runner.workers
    while queue or in_flight:
        while queue and len(in_flight) < limit:
            episode, attempt = queue.pop()
            in_flight[runner.submit(episode)] = (episode, attempt)
        for handle, result in runner.wait(list(in_flight)):
            episode, attempt = in_flight.pop(handle)
            if result["status"] != "ok" and attempt <= RETRIES:
                queue.append((episode, attempt + 1))
            yield episode, result, attempt


def load_records(out: str | Path) -> tuple[list[TrialRecord], list[dict[str, Any]]]:
    """The trial records of a sweep's finished episodes (sorted), and its failed episodes' lines."""
    log = EpisodeLog(Path(out), repair=False)
    if not log.path.is_file():
        raise ResultsError(f"{log.path}: no results here (run `phyplan bench EXPERIMENT.yaml --out {out}`)")
    last: dict[str, dict[str, Any]] = {}
    for line in log.lines:
        last[line["key"]] = line
    fields = {f.name for f in dataclasses.fields(TrialRecord)}
    records = [
        TrialRecord(**{k: v for k, v in r.items() if k in fields})
        for line in last.values()
        if line["status"] == "ok"
        for r in line["records"]
    ]
    records.sort(key=lambda r: (r.task, r.planner, r.seed, r.context, r.trial))
    return records, [line for line in last.values() if line["status"] != "ok"]
