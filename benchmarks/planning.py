"""Planning: PhyPlan and its ablations against the high-fidelity planner and random, on the same seeded contexts.

For each task and planner: regret after trials 1..5 (mean ± 95% CI over contexts), success after 1 and 5 trials,
median seconds per trial of planning (the search) and of adaptation (learning from the real outcome: GP refit,
latent inference), and the hifi-mcts / phyplan planning-time ratio measured in the same run.
Latent frictions are hidden. hifi-mcts runs on fewer contexts (it is slow); the table says how many.

    python benchmarks/planning.py [--contexts 50] [--hifi-contexts 5] [--trials 5] [--tasks launch slide ...]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from phyplan.core.runner import RunConfig, run
from phyplan.core.stats import mean_ci

PLANNERS = ("phyplan", "phyplan-noadapt", "phyplan-nolatent", "phyplan-nn", "hifi-mcts", "random")


def compare(
    tasks: list[str], planners: list[str], *, contexts: int, trials: int, seed: int = 0, hifi_contexts: int = 5
) -> None:
    """Print one row per (task, planner): regret after each trial, success, planning and adaptation time."""
    head = ["task", "planner", "C"] + [f"regret@{k}" for k in range(1, trials + 1)]
    print(" | ".join([*head, "success@1", f"success@{trials}", "plan s", "adapt s", "wall s"]))
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            plan_time = {}
            for planner in planners:
                n = hifi_contexts if planner == "hifi-mcts" else contexts
                t0 = time.perf_counter()
                out = Path(tmp) / f"{task}-{planner}"
                records = run(RunConfig(task, planner, out, contexts=n, trials=trials, seed=seed, log=False))
                wall = time.perf_counter() - t0
                cells = []
                for k in range(trials):
                    mean, ci = mean_ci([r.regret for r in records if r.trial == k])
                    cells.append(f"{mean:.3f} ± {ci:.3f}")
                solved = [statistics.mean(r.solved for r in records if r.trial == k) for k in (0, trials - 1)]
                plan_time[planner] = statistics.median(r.plan_seconds for r in records)
                adapt = statistics.median(r.adapt_seconds for r in records)
                row = [task, planner, str(n), *cells, f"{solved[0]:.0%}", f"{solved[1]:.0%}"]
                print(" | ".join([*row, f"{plan_time[planner]:.3f}", f"{adapt:.3f}", f"{wall:.0f}"]), flush=True)
            if "hifi-mcts" in plan_time and "phyplan" in plan_time:
                print(
                    f"{task}: hifi-mcts / phyplan median planning time = "
                    f"{plan_time['hifi-mcts'] / plan_time['phyplan']:.1f}x",
                    flush=True,
                )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=50)
    ap.add_argument("--hifi-contexts", type=int, default=5)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=["launch", "slide", "bounce", "bridge"])
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS))
    args = ap.parse_args()
    compare(
        args.tasks,
        args.planners,
        contexts=args.contexts,
        trials=args.trials,
        seed=args.seed,
        hifi_contexts=args.hifi_contexts,
    )


if __name__ == "__main__":
    main()
