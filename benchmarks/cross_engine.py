"""Planning across engines: PhyPlan whose skills were learned in one physics engine and whose real trials run in
the other, against the same planner with its trials in the engine its skills were learned in, on the same seeded
contexts and the same feedback.

Forward: the shipped skills (learned from pybullet rollouts), trials in MuJoCo. Reverse (``--mujoco-skills DIR``):
skills learned from MuJoCo rollouts (``python -m phyplan skills train --variant pinn --simulator mujoco --out DIR``),
trials in pybullet. For each task and row: regret after the first and the last trial (mean ± 95% CI over contexts),
the share of contexts solved within 1, 3 and the last trial, and the skill model's landing error (metres, the
planner's predicted landing of the action it chose, with its inferred latents, against where the piece really
landed) at the first trial, before any adaptation, and at the last. The ablation rows (cross-engine without the GP
correction; without latent inference) show how much of the gap those two recover. A last table gives, per task
and direction, cross-engine minus same-engine solved within the last trial, in points.

    python benchmarks/cross_engine.py [--contexts 50] [--trials 5] [--tasks launch slide ...] [--seed 0]
                                      [--mujoco-skills DIR] [--directions forward reverse]
    python benchmarks/cross_engine.py --reach 400 [--contexts 50] [--tasks bounce ...]

``--reach N`` prints, instead, per task and fine simulator, the share of the contexts that some action solves, found
by rolling out N seeded random actions in each context, then up to three rounds of N/4 around the best four so far
(spreads 0.1, 0.03, 0.01 of each parameter's range). It is a search, so a lower bound on what is reachable; a
context it does not solve is one the planner's five trials are unlikely to solve either.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from phyplan.core import make_planner, make_simulator
from phyplan.core.task import Task
from phyplan.run.results import TrialRecord
from phyplan.run.runner import Trial, play, single_threaded
from phyplan.run.stats import mean_ci
from phyplan.taskfile.task import load_task

#: direction -> its rows: (row, planner, fine simulator of the real trials); the first row is the same-engine one
ROWS = {
    "forward": (
        ("same engine (pybullet)", "phyplan", "pybullet"),
        ("cross engine (mujoco)", "phyplan", "mujoco"),
        ("cross, no GP", "phyplan-noadapt", "mujoco"),
        ("cross, no latent inference", "phyplan-nolatent", "mujoco"),
    ),
    "reverse": (
        ("mujoco skills, same engine (mujoco)", "phyplan", "mujoco"),
        ("mujoco skills, cross engine (pybullet)", "phyplan", "pybullet"),
        ("mujoco skills, cross, no GP", "phyplan-noadapt", "pybullet"),
        ("mujoco skills, cross, no latent inference", "phyplan-nolatent", "pybullet"),
    ),
}


def with_skills(task: Task, folder: Path, out: Path) -> Task:
    """``task`` read from a copy of its file whose ``skill_weights`` is ``folder`` (every skill of its chain there)."""
    spec = yaml.safe_load(Path(task.source).read_text())
    spec["skill_weights"] = str(folder.resolve())
    path = out / Path(task.source).name
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    copy = load_task(path)
    names = {getattr(entry, "skill", entry) for entry in task.spec.skills}
    missing = [s for s in sorted(map(str, names)) if not (folder / f"{s}-pinn.pt").is_file()]
    if missing:
        skills = " ".join(f"--skill {s}" for s in missing)
        train = f"python -m phyplan skills train --variant pinn --simulator mujoco {skills} --out {folder}"
        raise SystemExit(f"--mujoco-skills {folder}: no weights for {missing} (task {task.id}); train them: {train}")
    if copy.context(0, 0).goal != task.context(0, 0).goal:
        raise SystemExit(f"{path}: the copy of task {task.id} draws other contexts")
    return copy


def episode_rows(task: Task, planner_id: str, fine: str, contexts: int, trials: int, seed: int) -> tuple:
    """Every trial record, and the model's landing error per (context, trial)."""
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


def reachable(task: Task, fine: str, contexts: int, n: int, seed: int) -> float:
    """The share of ``contexts`` that one of ``n`` random actions solves, or one of ``n // 4`` drawn around the best
    four so far in each of three rounds of shrinking spread."""
    space, rng = task.action_space, np.random.default_rng(seed)
    units = rng.random((n, space.dim))
    rounds = [rng.normal(0.0, spread, (4, max(1, n // 16), space.dim)) for spread in (0.1, 0.03, 0.01)]
    solved = 0
    with single_threaded(), make_simulator(fine) as simulator:
        for c in range(contexts):
            ctx = task.context(seed, c)
            tried, scores = units, [task.score(ctx, o) for o in simulator.rollout(task, ctx, space.denormalise(units))]
            for jitter in rounds:
                if any(s.success for s in scores):
                    break
                best = np.argsort([-s.reward for s in scores], kind="stable")[:4]
                around = np.clip(tried[best][:, None, :] + jitter, 0.0, 1.0).reshape(-1, space.dim)
                tried = np.concatenate([tried, around])
                scores += [task.score(ctx, o) for o in simulator.rollout(task, ctx, space.denormalise(around))]
            solved += any(s.success for s in scores)
    return solved / contexts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=50)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=["launch", "slide", "bounce", "bridge"])
    ap.add_argument("--directions", nargs="+", choices=list(ROWS), default=["forward"])
    ap.add_argument("--mujoco-skills", type=Path, help="weights folder of skills trained on MuJoCo (for reverse)")
    ap.add_argument("--no-ablations", action="store_true", help="only the same-engine and cross-engine rows")
    ap.add_argument("--rows", nargs="+", type=int, help="only these rows of each direction (0: same engine, 1: cross)")
    ap.add_argument("--reach", type=int, metavar="N", help="print the share of contexts some action solves instead")
    args = ap.parse_args()
    if args.reach:
        print(" | ".join(["task", "C", *(f"reachable ({fine})" for fine in ("pybullet", "mujoco"))]), flush=True)
        for name in args.tasks:
            task = load_task(name)
            shares = [reachable(task, fine, args.contexts, args.reach, args.seed) for fine in ("pybullet", "mujoco")]
            print(" | ".join([name, str(args.contexts), *(f"{s:.0%}" for s in shares)]), flush=True)
        return
    if "reverse" in args.directions and args.mujoco_skills is None:
        ap.error("--directions reverse needs --mujoco-skills DIR")
    k, mid = args.trials, min(3, args.trials)
    head = ["task", "row", "C", "regret@1", f"regret@{k}", "solved@1", f"solved@{mid}", f"solved@{k}"]
    print(" | ".join([*head, "model err@1 m", f"model err@{k} m", "wall s"]), flush=True)
    gaps: dict[tuple[str, str], float] = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name in args.tasks:
            for direction in args.directions:
                task = load_task(name)
                if direction == "reverse":
                    task = with_skills(task, args.mujoco_skills, Path(scratch))
                solved = {}
                for i, (label, planner, fine) in enumerate(ROWS[direction]):
                    if (args.no_ablations and i > 1) or (args.rows is not None and i not in args.rows):
                        continue
                    t0 = time.perf_counter()
                    records, error = episode_rows(task, planner, fine, args.contexts, args.trials, args.seed)
                    cells = [name, label, str(args.contexts)]
                    for trial in (0, k - 1):
                        mean, ci = mean_ci([r.regret for r in records if r.trial == trial])
                        cells.append(f"{mean:.3f} ± {ci:.3f}")
                    shares = [statistics.mean(r.solved for r in records if r.trial == t) for t in (0, mid - 1, k - 1)]
                    cells += [f"{s:.0%}" for s in shares]
                    solved[i] = shares[-1]
                    for trial in (0, k - 1):
                        errs = [e for (_, t), e in error.items() if t == trial]
                        mean, ci = mean_ci(errs) if errs else (float("nan"), float("nan"))
                        cells.append(f"{mean:.3f} ± {ci:.3f}")
                    print(" | ".join([*cells, f"{time.perf_counter() - t0:.0f}"]), flush=True)
                if 0 in solved and 1 in solved:
                    gaps[name, direction] = 100 * (solved[1] - solved[0])
    print(f"\ncross minus same engine, solved@{k} (points)")
    print(" | ".join(["task", *args.directions]))
    for name in args.tasks:
        print(" | ".join([name, *(f"{gaps[name, d]:+.0f}" if (name, d) in gaps else "-" for d in args.directions)]))


if __name__ == "__main__":
    main()
