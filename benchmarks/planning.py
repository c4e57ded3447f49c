"""Planning: PhyPlan and its ablations against the high-fidelity planner and random, on the same seeded contexts.

For each task and planner: regret after trials 1..T (mean ± 95% CI over contexts), the fraction of contexts solved
within k trials (k = 1..T), mean trials to the first success (a context never solved counts as T + 1), AUCCESS over
10 trials (a lower bound, marked "≥", when T < 10), median seconds per trial of planning (the search) and of
adaptation (learning from the real outcome: GP refit, latent belief), and the hifi-mcts / phyplan planning-time
ratio measured in the same run; then per task the median CPU seconds of one planning step of phyplan and
phyplan-point on one core (``--timing`` contexts), which a loaded shared machine's wall times cannot show. Latent
frictions are hidden. hifi-mcts runs on fewer contexts (it is slow); the
table says how many. ``phyplan-point`` is phyplan conditioned on a point estimate of the latents (the paper's way)
rather than planning over their belief.

On tasks with latents, the last line per task is the prior bound: the first-trial regret of the best a planner can
do knowing only the prior, estimated by brute force through the coarse simulator (``--bound-actions`` random
actions per context, each scored by its mean reward over ``--bound-settings`` latent settings spread over the
prior; the best one's regret in the fine simulator with the true latents).

    python benchmarks/planning.py [--contexts 50] [--hifi-contexts 5] [--trials 5] [--tasks launch slide ...]
    python benchmarks/planning.py --diagnose --contexts 12 --trials 2 --tasks slide   # why trials miss
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from phyplan.core import make_simulator
from phyplan.run.runner import RunConfig, run
from phyplan.run.stats import efficiency, mean_ci
from phyplan.taskfile.task import load_task

PLANNERS = ("phyplan", "phyplan-point", "phyplan-noadapt", "phyplan-nolatent", "phyplan-nn", "hifi-mcts", "random")
VARIANTS = {"phyplan-point": ("phyplan", {"belief": "point"})}  # ablations that are options, not presets


def prior_bound(task_name: str, contexts: int, seed: int, actions: int, settings: int) -> tuple[float, float]:
    """Mean ± 95% CI over contexts of the first-trial regret of the action best in expectation over the prior."""
    import torch

    torch.set_num_threads(1)  # as the runner's episodes: small batches on a shared machine
    task = load_task(task_name)
    lats = task.spec.latents
    per = max(2, round(settings ** (1 / len(lats))))
    grid = [lat.low + (np.arange(per) + 0.5) / per * (lat.high - lat.low) for lat in lats]
    points = [dict(zip([lat.name for lat in lats], p, strict=True)) for p in itertools.product(*grid)]
    coarse, fine = make_simulator("skills"), make_simulator("pybullet")
    regrets = []
    for ctx in task.contexts(seed, contexts):
        cand = task.action_space.sample(np.random.default_rng([seed, ctx.index, 11]), actions)
        reward = np.zeros(len(cand))
        for p in points:
            at = coarse.landings(task, ctx.with_latents(p), cand)
            reward += np.clip(1 - np.hypot(at[:, 0] - ctx.goal[0], at[:, 1] - ctx.goal[1]) / ctx.init_distance, -1, 1)
        best = cand[int(np.argmax(reward))]
        regrets.append(1.0 - task.score(ctx, fine.rollout(task, ctx, best)[0]).reward)
    coarse.close()
    fine.close()
    return mean_ci(regrets)


def planning_cpu(task_name: str, options: dict, contexts: int, trials: int, seed: int = 0) -> float:
    """Median CPU seconds of one propose() (one torch thread): what planning takes on an idle core, where the wall
    times of a loaded, shared machine say little."""
    import torch

    from phyplan.core import make_planner
    from phyplan.core.types import Observation
    from phyplan.run.runner import planner_rng

    torch.set_num_threads(1)
    task = load_task(task_name)
    fine, planner = make_simulator("pybullet"), make_planner("phyplan", task, **options)
    spent = []
    for ctx in task.contexts(seed, contexts):
        planner.start(ctx.public())
        for k in range(trials):
            t0 = time.process_time()
            action = planner.propose(planner_rng(seed, ctx.index, k))
            spent.append(time.process_time() - t0)
            outcome = fine.rollout(task, ctx, action)[0]
            planner.observe(Observation(action, outcome, task.score(ctx, outcome)))
    planner.close()
    fine.close()
    return statistics.median(spent)


def diagnose(task_name: str, contexts: int, trials: int, seed: int = 0) -> None:
    """Why a trial misses, per trial number (medians over contexts, cm): the search's miss (the model's corrected
    landing of the chosen action from the goal), the model's error at that action with the true latents (the skills
    alone), the real miss, the latent estimates' |error| the trial was planned with, and the fraction solved."""
    import torch

    from phyplan.core import make_planner
    from phyplan.core.types import Observation
    from phyplan.run.runner import planner_rng

    torch.set_num_threads(1)
    task = load_task(task_name)
    fine, planner = make_simulator("pybullet"), make_planner("phyplan", task)
    rows: dict[int, list[tuple[float, float, float, float, bool]]] = {k: [] for k in range(trials)}
    for ctx in task.contexts(seed, contexts):
        planner.start(ctx.public())
        for k in range(trials):
            action = planner.propose(planner_rng(seed, ctx.index, k))
            report, goal = planner.report, np.asarray(ctx.goal[:2])
            assert report is not None
            truth = planner.model.landings(task, ctx, action[None])[0, :2]  # the model with the true latents
            outcome = fine.rollout(task, ctx, action)[0]
            real, score = np.asarray(outcome.landing[:2]), task.score(ctx, outcome)
            latent = max((abs(report.latents.get(n, v) - v) for n, v in ctx.latents.items()), default=0.0)
            search = float(np.hypot(*(report.landings[report.chosen][:2] - goal)))
            rows[k].append((search, float(np.hypot(*(real - truth))), float(np.hypot(*(real - goal))), latent,
                            score.success))  # fmt: skip
            planner.observe(Observation(action, outcome, score))
    planner.close()
    fine.close()
    print(f"{task_name} (seed {seed}, {contexts} contexts): trial | search miss cm | model error at true latents cm "
          "| real miss cm | latent |error| | success at this trial")  # fmt: skip
    for k, r in rows.items():
        a = np.array(r, dtype=np.float64)
        med = np.median(a[:, :4], axis=0)
        print(f"  {k + 1} | {100 * med[0]:.1f} | {100 * med[1]:.1f} | {100 * med[2]:.1f} | {med[3]:.3f} | "
              f"{a[:, 4].mean():.0%}", flush=True)  # fmt: skip


def compare(
    tasks: list[str],
    planners: list[str],
    *,
    contexts: int,
    trials: int,
    seed: int = 0,
    hifi_contexts: int = 5,
    bound_actions: int = 1500,
    bound_settings: int = 9,
    timing: int = 0,
) -> None:
    """Print one row per (task, planner): regret after each trial, solved within k, trials to success, AUCCESS,
    planning and adaptation time; and per task with latents the prior bound on the first trial's regret."""
    head = ["task", "planner", "C"] + [f"regret@{k}" for k in range(1, trials + 1)]
    head += [f"solved@{k}" for k in range(1, trials + 1)] + ["trials to success", "AUCCESS@10"]
    print(" | ".join([*head, "plan s", "adapt s", "wall s"]))
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            plan_time = {}
            for planner in planners:
                n = hifi_contexts if planner == "hifi-mcts" else contexts
                base, options = VARIANTS.get(planner, (planner, {}))
                t0 = time.perf_counter()
                out = Path(tmp) / f"{task}-{planner}"
                config = RunConfig(
                    task, base, out, contexts=n, trials=trials, seed=seed, log=False, simulator="pybullet"
                )
                config.planner_options.update(options)
                records = run(config)
                wall = time.perf_counter() - t0
                cells = []
                for k in range(trials):
                    mean, ci = mean_ci([r.regret for r in records if r.trial == k])
                    cells.append(f"{mean:.3f} ± {ci:.3f}")
                e = efficiency(records, horizon=10)
                cells += [f"{s:.0%}" for s in e.solved_within]
                cells += [f"{e.trials_to_success:.2f} ± {e.trials_to_success_ci:.2f}"]
                cells += [f"{'' if e.auccess_exact else '≥'}{e.auccess:.3f}"]
                plan_time[planner] = statistics.median(r.plan_seconds for r in records)
                adapt = statistics.median(r.adapt_seconds for r in records)
                row = [task, planner, str(n), *cells]
                print(" | ".join([*row, f"{plan_time[planner]:.3f}", f"{adapt:.3f}", f"{wall:.0f}"]), flush=True)
            if "hifi-mcts" in plan_time and "phyplan" in plan_time:
                print(
                    f"{task}: hifi-mcts / phyplan median planning time = "
                    f"{plan_time['hifi-mcts'] / plan_time['phyplan']:.1f}x",
                    flush=True,
                )
            if timing > 0:
                cpu = {
                    p: planning_cpu(task, VARIANTS.get(p, ("", {}))[1], timing, trials, seed)
                    for p in planners
                    if VARIANTS.get(p, (p,))[0] == "phyplan"
                }
                cells = ", ".join(f"{p} {s:.3f}" for p, s in cpu.items())
                print(f"{task}: median planning CPU s per trial ({timing} contexts, one core): {cells}", flush=True)
            if load_task(task).spec.latents and bound_actions > 0:
                mean, ci = prior_bound(task, contexts, seed, bound_actions, bound_settings)
                print(
                    f"{task}: prior bound on regret@1 (best in expectation over the prior, {bound_actions} actions x "
                    f"{bound_settings} settings, coarse) = {mean:.3f} ± {ci:.3f}",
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
    ap.add_argument("--bound-actions", type=int, default=1500, help="0: skip the prior bound")
    ap.add_argument("--bound-settings", type=int, default=9)
    ap.add_argument("--timing", type=int, default=5, help="contexts for the planning CPU time (0: skip)")
    ap.add_argument("--diagnose", action="store_true", help="only why trials miss (search, model, latents)")
    args = ap.parse_args()
    if args.diagnose:
        for task in args.tasks:
            diagnose(task, args.contexts, args.trials, args.seed)
        return
    compare(
        args.tasks,
        args.planners,
        contexts=args.contexts,
        trials=args.trials,
        seed=args.seed,
        hifi_contexts=args.hifi_contexts,
        bound_actions=args.bound_actions,
        bound_settings=args.bound_settings,
        timing=args.timing,
    )


if __name__ == "__main__":
    main()
