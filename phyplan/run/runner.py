"""The trial runner: contexts from the seed, one planner episode per context, every trial scored, saved and logged."""

from __future__ import annotations

import contextlib
import hashlib
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from phyplan.compose.chain import model_context, predict
from phyplan.core.errors import ActionError, PhyPlanError, ResultsError
from phyplan.core.factory import make_planner, make_simulator
from phyplan.core.planner import Planner
from phyplan.core.registry import Registry
from phyplan.core.simulator import Simulator
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, Outcome, PlanReport, Score
from phyplan.guard import plugin_call
from phyplan.run.provenance import collect_weights
from phyplan.run.recording import TrialRecorder, recording_ok, recording_path
from phyplan.run.results import OutputLock, ResultsStore, TrialRecord, check_out_dir, check_replay, execution_failure
from phyplan.taskfile.task import load_task

log = logging.getLogger(__name__)
_PLANNER_STREAM = 0x9E37  # planner randomness is independent of the context draws


@dataclass(frozen=True)
class RunConfig:
    """What ``phyplan run`` runs. ``simulator`` (keyword only) is the fine simulator plugin the trials run on: the
    command line or :func:`phyplan.solve` picks it, the runner assumes none."""

    task: str
    planner: str
    out: Path
    contexts: int = 10
    trials: int = 5
    seed: int = 0
    simulator: str = field(kw_only=True)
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


def execution_failures(records: Sequence[TrialRecord]) -> str:
    """A line for a run's summary: how many trials the simulator could not carry out, or "" if none."""
    failed = [r for r in records if r.execution_error]
    if not failed:
        return ""
    where = ", ".join(f"context {r.context} trial {r.trial}" for r in failed[:5]) + (", ..." if len(failed) > 5 else "")
    return (
        f"{len(failed)} of {len(records)} trials failed in execution ({where}): scored as the piece left where it "
        "started; the reason is each record's execution_error in results.jsonl"
    )


def _observe(planner: Planner, who: str, action: np.ndarray, outcome: Outcome, score: Score) -> None:
    if execution_failure(outcome):
        log.warning("the trial's action was not carried out: %s", execution_failure(outcome))
        return
    plugin_call(who, "observe", planner.observe, Observation(_carried_out(action, outcome), outcome, score))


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
    observed by the planner before the new trials. ``on_trial(record, trial, replayed)`` runs after each. Any
    failure of a plugin's call is one PluginError naming the plugin and the call. The planner is given
    ``context.public()``: the hidden latents reach only the simulator and the score.
    """
    who_plans = f"planner {label!r}"
    who_sims = f"simulator {simulator.id or type(simulator).__name__!r}"
    plugin_call(who_plans, "start", planner.start, context.public())
    history: list[tuple[float, float]] = []
    records: list[TrialRecord] = []
    solved = False
    for rec in previous:
        action = _recorded_action(task, rec, where)
        outcome = plugin_call(who_sims, "rollout", simulator.rollout, task, context, action)[0]
        score = task.score(context, outcome)
        check_replay(rec, context, outcome, score, where)
        _observe(planner, who_plans, action, outcome, score)
        history.append((rec.reward, rec.regret))
        solved = rec.solved
        records.append(rec)
        if on_trial is not None:
            on_trial(rec, Trial(context, action, outcome, score, list(history), None), True)
    for k in range(len(previous), trials):
        t0 = time.perf_counter()
        action = plugin_call(who_plans, "propose", planner.propose, planner_rng(seed, context.index, k))
        t1 = time.perf_counter()
        outcome = plugin_call(who_sims, "rollout", simulator.rollout, task, context, action)[0]
        t2 = time.perf_counter()
        score = task.score(context, outcome)
        _observe(planner, who_plans, action, outcome, score)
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
            estimates=dict(planner.report.latents) if planner.report is not None else {},
            max_penetration_m=getattr(outcome.execution, "max_penetration_m", None),
            min_clearance_m=getattr(outcome.execution, "min_clearance_m", None),
            execution_error=execution_failure(outcome) or None,
            predicted=predicted,
        )
        log.debug(
            "context %d trial %d: reward %.4f regret %.4f %s, plan %.3f s, sim %.3f s",
            context.index, k, score.reward, record.regret, outcome.event.value, t1 - t0, t2 - t1,
        )  # fmt: skip
        history.append((score.reward, record.regret))
        records.append(record)
        if on_trial is not None:
            on_trial(record, Trial(context, action, outcome, score, list(history), planner.report), False)
    return records


def _recorded_action(task: Task, record: TrialRecord, where: str) -> np.ndarray:
    """A record's action, checked: every parameter given and within its bounds."""
    who = f"{where}: context {record.context} trial {record.trial}"
    try:
        return task.check_actions(task.action_space.from_dict(record.action), who=who)[0]
    except ActionError as exc:
        raise ResultsError(f"{exc}; the record was edited, or the task changed since the run began") from None


def _verify(task: Task, simulator: Simulator, context: Context, records: Sequence[TrialRecord], where: str) -> None:
    """Replay a finished context's records through the simulator and check what they say happened."""
    who = f"simulator {simulator.id or type(simulator).__name__!r}"
    for rec in records:
        outcome = plugin_call(who, "rollout", simulator.rollout, task, context, _recorded_action(task, rec, where))
        check_replay(rec, context, outcome[0], task.score(context, outcome[0]), where)


def run(
    config: RunConfig, *, registry: Registry | None = None, progress: Callable[[int, int], None] | None = None
) -> list[TrialRecord]:
    """Run (or resume) every context's episode of ``config.trials`` trials; return all trial records.

    ``progress(done, total)`` is called after each trial.
    """
    with single_threaded(), collect_weights() as weights:
        return _run(config, registry, progress, weights)


def _provenance(config: RunConfig, registry: Registry | None) -> dict[str, Any]:
    from phyplan.run.provenance import provenance, resolved_options

    return provenance(
        planners={config.planner: resolved_options("planner", config.planner, config.planner_options, registry)},
        simulator={
            "id": config.simulator,
            "options": resolved_options("simulator", config.simulator, config.simulator_options, registry),
        },
    )


def _run(
    config: RunConfig,
    registry: Registry | None,
    progress: Callable[[int, int], None] | None,
    weights: dict[str, str],
) -> list[TrialRecord]:
    """``weights`` fills with the weight files this run reads (for its provenance)."""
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
    lock = OutputLock(config.out)
    try:
        plugin_call(f"simulator {config.simulator!r}", "prepare", simulator.prepare, task)
        check_out_dir(config.out)
        lock.__enter__()
        store = ResultsStore(config.out, identity, resume=config.resume, provenance=_provenance(config, registry))
        done = store.by_context()
        total = config.contexts * config.trials
        finished = sum(min(len(v), config.trials) for c, v in done.items() if c < config.contexts)
        run_id = f"{task.id}-{config.planner}-seed{config.seed}"
        recorder = TrialRecorder(config.out, run_id, task) if config.log else None
        log.info(
            "%s %s: task %s, planner %s, simulator %s, seed %d, %d contexts × %d trials (%d done) in %s",
            "resuming" if config.resume else "starting", run_id, task.id, config.planner, config.simulator,
            config.seed, config.contexts, config.trials, finished, config.out,
        )  # fmt: skip
        if progress is not None:
            progress(finished, total)

        written: dict[str, str] = {}

        def finished_trial(record: TrialRecord, trial: Trial, replayed: bool) -> None:
            nonlocal finished
            if weights != written:  # skills read their weights lazily, on first use
                written.update(weights)
                store.amend_provenance(weights=dict(written))
            if not replayed:
                store.append(record)
                finished += 1
                if progress is not None:
                    progress(finished, total)
            if recorder is None or (
                replayed and recording_ok(recording_path(config.out, record.context, record.trial))
            ):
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
            recorded = recorder is None or all(recording_ok(recording_path(config.out, c, r.trial)) for r in previous)
            if len(previous) == config.trials and recorded:
                _verify(task, simulator, task.context(config.seed, c), previous, str(store.results_path))
                continue  # finished, checked, and every recording whole; else replayed to write the missing ones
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
        lock.__exit__()
        planner.close()
        simulator.close()
    kept = [r for r in store.records if r.context < config.contexts and r.trial < config.trials]
    return sorted(kept, key=lambda r: (r.context, r.trial))
