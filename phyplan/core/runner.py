"""The trial runner: contexts from the seed, one planner episode per context, every trial scored, saved and logged."""

from __future__ import annotations

import contextlib
import hashlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from phyplan.core.chain import model_context, predict
from phyplan.core.errors import PhyPlanError, ResultsError
from phyplan.core.factory import load_task, make_planner, make_simulator
from phyplan.core.planner import Planner
from phyplan.core.recording import TrialRecorder, recording_path
from phyplan.core.registry import Registry
from phyplan.core.results import ResultsStore
from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, Outcome, PlanReport, Score, TrialRecord

_PLANNER_STREAM = 0x9E37  # planner randomness is independent of the context draws


@dataclass(frozen=True)
class RunConfig:
    """What ``phyplan run`` runs."""

    task: str
    planner: str
    out: Path
    contexts: int = 10
    trials: int = 5
    seed: int = 0
    simulator: str = "pybullet"
    planner_options: dict[str, Any] = field(default_factory=dict)
    simulator_options: dict[str, Any] = field(default_factory=dict)
    log: bool = True
    resume: bool = False

    def __post_init__(self) -> None:
        for name in ("contexts", "trials"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise PhyPlanError(f"--{name} must be a positive integer, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise PhyPlanError(f"--seed must be a non-negative integer, got {self.seed!r}")


def planner_rng(seed: int, context: int, trial: int) -> np.random.Generator:
    """The generator a planner gets for one trial: a function of (seed, context, trial) alone."""
    return np.random.default_rng([_PLANNER_STREAM, seed, context, trial])


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """One torch thread and one BLAS thread while planning and simulating.

    Every planner runs the same arithmetic whether a trial runs in ``phyplan run`` or in a sweep worker (so
    results agree bitwise across executors), and small batched calls do not oversubscribe a busy machine.
    """
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        torch.set_num_threads(threads)


def _carried_out(action: np.ndarray, outcome: Outcome) -> np.ndarray:
    """The action a planner learns from: as realised (by robots, which may miss it slightly), else as commanded."""
    return action if outcome.realised is None else np.asarray(outcome.realised, dtype=np.float64)


@dataclass(frozen=True)
class Trial:
    """What a finished trial leaves for loggers besides its record."""

    context: Context
    action: np.ndarray
    outcome: Outcome
    score: Score
    history: list[tuple[float, float]]  # (reward, regret) of every trial so far in the context
    report: PlanReport | None


def play(
    task: Task,
    planner: Planner,
    simulator: Simulator,
    context: Context,
    *,
    seed: int,
    trials: int,
    label: str,
    previous: Sequence[TrialRecord] = (),
    on_trial: Callable[[TrialRecord, Trial, bool], None] | None = None,
    where: str = "the results",
) -> list[TrialRecord]:
    """One episode: ``trials`` real trials of ``planner`` in ``context``; returns every trial's record.

    ``previous`` records (from a resumed run) are replayed through the deterministic simulator, checked, and
    observed by the planner before the new trials. ``on_trial(record, trial, replayed)`` runs after each.
    """
    planner.start(context)
    history: list[tuple[float, float]] = []
    records: list[TrialRecord] = []
    solved = False
    for rec in previous:
        action = task.action_space.from_dict(rec.action)
        outcome = simulator.rollout(task, context, action)[0]
        score = task.score(context, outcome)
        if not math.isclose(score.reward, rec.reward, rel_tol=1e-9, abs_tol=1e-12):
            raise ResultsError(
                f"{where}: context {context.index} trial {rec.trial} replays to reward {score.reward!r}, "
                f"but the record says {rec.reward!r}; the simulator or task changed since the run began"
            )
        planner.observe(Observation(_carried_out(action, outcome), outcome, score))
        history.append((rec.reward, rec.regret))
        solved = rec.solved
        records.append(rec)
        if on_trial is not None:
            on_trial(rec, Trial(context, action, outcome, score, list(history), None), True)
    for k in range(len(previous), trials):
        t0 = time.perf_counter()
        action = planner.propose(planner_rng(seed, context.index, k))
        t1 = time.perf_counter()
        outcome = simulator.rollout(task, context, action)[0]
        t2 = time.perf_counter()
        score = task.score(context, outcome)
        planner.observe(Observation(_carried_out(action, outcome), outcome, score))
        t3 = time.perf_counter()
        # the skill chain's prediction of the executed action, with the planner's latent estimates from before the trial
        estimates = planner.report.latents if planner.report is not None else None
        predicted = predict(task, model_context(task, context, estimates), action)
        best = max([score.reward] + [r for r, _ in history])
        solved = solved or score.success
        record = TrialRecord(
            task=task.id,
            planner=label,
            seed=seed,
            context=context.index,
            trial=k,
            action=task.action_space.to_dict(action),
            reward=score.reward,
            regret=1.0 - best,
            success=score.success,
            solved=solved,
            distance=score.distance,
            landing=list(outcome.landing),
            event=outcome.event.value,
            goal=list(context.goal),
            plan_seconds=t1 - t0,
            sim_seconds=t2 - t1,
            adapt_seconds=t3 - t2,
            notes=planner.report.notes if planner.report is not None else "",
            realised_action=task.action_space.to_dict(outcome.realised) if outcome.realised is not None else None,
            predicted=predicted,
        )
        history.append((score.reward, record.regret))
        records.append(record)
        if on_trial is not None:
            on_trial(record, Trial(context, action, outcome, score, list(history), planner.report), False)
    return records


def run(
    config: RunConfig, *, registry: Registry | None = None, progress: Callable[[int, int], None] | None = None
) -> list[TrialRecord]:
    """Run (or resume) every context's episode of ``config.trials`` trials; return all trial records.

    ``progress(done, total)`` is called after each trial.
    """
    with single_threaded():
        return _run(config, registry, progress)


def _run(
    config: RunConfig, registry: Registry | None, progress: Callable[[int, int], None] | None
) -> list[TrialRecord]:
    task = load_task(config.task, registry)
    identity = {
        "task": task.id,
        "task_sha256": hashlib.sha256(task.spec.model_dump_json().encode()).hexdigest(),
        "planner": config.planner,
        "planner_options": config.planner_options,
        "seed": config.seed,
        "simulator": config.simulator,
    }
    # build the plugins first, so that bad options fail before anything is written to the results directory
    simulator = make_simulator(config.simulator, registry, **config.simulator_options)
    try:
        planner = make_planner(config.planner, task, registry, **config.planner_options)
    except BaseException:
        simulator.close()
        raise
    try:
        simulator.prepare(task)
        store = ResultsStore(config.out, identity, resume=config.resume)
        done = store.by_context()
        total = config.contexts * config.trials
        finished = sum(min(len(v), config.trials) for c, v in done.items() if c < config.contexts)
        run_id = f"{task.id}-{config.planner}-seed{config.seed}"
        recorder = TrialRecorder(config.out, run_id, task) if config.log else None
        if progress is not None:
            progress(finished, total)

        def finished_trial(record: TrialRecord, trial: Trial, replayed: bool) -> None:
            nonlocal finished
            if not replayed:
                store.append(record)
                finished += 1
                if progress is not None:
                    progress(finished, total)
            if recorder is None or (replayed and recording_path(config.out, record.context, record.trial).exists()):
                return
            recorder.record(
                trial.context,
                record.trial,
                trial.action,
                trial.outcome,
                trial.score,
                trial.history,
                trial.report,
                record.plan_seconds,
                predicted=record.predicted,
            )

        for c in range(config.contexts):
            previous = done.get(c, [])[: config.trials]
            if len(previous) == config.trials:
                continue
            play(
                task,
                planner,
                simulator,
                task.context(config.seed, c),
                seed=config.seed,
                trials=config.trials,
                label=config.planner,
                previous=previous,
                on_trial=finished_trial,
                where=str(store.results_path),
            )
    finally:
        planner.close()
        simulator.close()
    kept = [r for r in store.records if r.context < config.contexts and r.trial < config.trials]
    return sorted(kept, key=lambda r: (r.context, r.trial))
