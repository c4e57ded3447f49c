"""Planning across engines: PhyPlan with the shipped skills (learned from pybullet) and its real trials in MuJoCo,
against the same planner with its real trials in pybullet, on the same seeded contexts and the same feedback.

For each task and row: regret after the first and the last trial (mean ± 95% CI over contexts), the share of
contexts solved within 1, 3 and the last trial, and the skill model's landing error (metres, the planner's
predicted landing of the action it chose, with its inferred latents, against where the piece really landed) at the
first trial, before any adaptation, and at the last. The ablation rows (cross-engine, without the GP correction;
without latent inference) show how much of the gap those two recover.

    python benchmarks/cross_engine.py [--contexts 50] [--trials 5] [--tasks launch slide ...] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from phyplan.taskfile.task import load_task

from phyplan.core import make_planner, make_simulator
from phyplan.run.results import TrialRecord
from phyplan.run.runner import Trial, play, single_threaded
from phyplan.run.stats import mean_ci

#: (row, planner, fine simulator of the real trials)
ROWS = (
    ("same engine (pybullet)", "phyplan", "pybullet"),
    ("cross engine (mujoco)", "phyplan", "mujoco"),
    ("cross, no GP", "phyplan-noadapt", "mujoco"),
    ("cross, no latent inference", "phyplan-nolatent", "mujoco"),
)


def episode_rows(task_id: str, planner_id: str, fine: str, contexts: int, trials: int, seed: int) -> tuple:
    """Every trial record, and the model's landing error per (context, trial)."""
    task = load_task(task_id)
    records: list[TrialRecord] = []
    error: dict[tuple[int, int], float] = {}
    with single_threaded(), make_simulator(fine) as simulator:
        planner = make_planner(planner_id, task)
        try:
            for c in range(contexts):

                def seen(record: TrialRecord, trial: Trial, replayed: bool) -> None:
                    if trial.report is not None and trial.report.predicted is not None:
                        gap = np.subtract(trial.report.predicted.landing[:2], trial.outcome.landing[:2])
                        error[record.context, record.trial] = float(np.linalg.norm(gap))

                records += play(
                    task, planner, simulator, task.context(seed, c), seed=seed, trials=trials, label=planner_id,
                    on_trial=seen,
                )  # fmt: skip
        finally:
            planner.close()
    return records, error


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=50)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=["launch", "slide", "bounce", "bridge"])
    args = ap.parse_args()
    k, mid = args.trials, min(3, args.trials)
    head = ["task", "row", "C", "regret@1", f"regret@{k}", "solved@1", f"solved@{mid}", f"solved@{k}"]
    print(" | ".join([*head, "model err@1 m", f"model err@{k} m", "wall s"]), flush=True)
    for task in args.tasks:
        for label, planner, fine in ROWS:
            t0 = time.perf_counter()
            records, error = episode_rows(task, planner, fine, args.contexts, args.trials, args.seed)
            cells = [task, label, str(args.contexts)]
            for trial in (0, k - 1):
                mean, ci = mean_ci([r.regret for r in records if r.trial == trial])
                cells.append(f"{mean:.3f} ± {ci:.3f}")
            cells += [f"{statistics.mean(r.solved for r in records if r.trial == t):.0%}" for t in (0, mid - 1, k - 1)]
            for trial in (0, k - 1):
                errs = [e for (_, t), e in error.items() if t == trial]
                mean, ci = mean_ci(errs) if errs else (float("nan"), float("nan"))
                cells.append(f"{mean:.3f} ± {ci:.3f}")
            print(" | ".join([*cells, f"{time.perf_counter() - t0:.0f}"]), flush=True)


if __name__ == "__main__":
    main()
