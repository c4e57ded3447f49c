"""Fair comparisons: tables from one sweep in which every planner ran on the same contexts, and PhyPlan's latent
estimator on its own.

``tables DIR [DIR ...]`` reads the results of ``phyplan bench experiments/fair.yaml --workers 2 --out DIR`` (or of
several sweeps on the same seed and contexts, e.g. experiments/fair50.yaml and fair50-hifi.yaml) and prints, per
task, the regret after each trial (mean ± 95% CI over contexts) and the share of contexts solved, the two feedback
regimes side by side (each adaptive planner on the landing point, PhyPlan's signal, and on the reward only, the
baselines' signal) with the paired difference to PhyPlan on the same signal (``phyplan``, ``phyplan-reward``; the
same contexts, so the difference is taken per context; hifi-mcts against ``phyplan``),
and the latent estimates the planners planned with. Contexts that some planner lacks are left out for all of them;
a planner of an unfinished sweep with under half the contexts of the others is left out of the task's tables.

``estimator`` runs the skill chain's latent inference on one random real trial per context and says how often it
produces an estimate and how far that is from the truth, next to the nominal value's error.

    python benchmarks/fairness.py tables DIR [DIR ...]
    python benchmarks/fairness.py estimator [--contexts 30] [--tasks slide bridge]
    python benchmarks/fairness.py probes [--contexts 30]

``reuse`` compares the landings hifi-mcts searches with (pybullet's reused scene) with full rollouts:

    python benchmarks/fairness.py reuse [--contexts 3] [--actions 20] [--save FILE] [--against FILE]

``probes`` checks two figures the README quoted: how fast the coarse model sends the struck puck against the fine
simulator, and how far its Bounce landing is from the fine one.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from phyplan.bench.sweep import load_records
from phyplan.core.factory import make_simulator
from phyplan.run.estimates import format_estimates, summarize_estimates
from phyplan.run.results import TrialRecord
from phyplan.run.stats import mean_ci
from phyplan.taskfile.task import load_task

# (method, planner on the landing point, planner on the reward only)
REGIMES = (
    ("PhyPlan", "phyplan", "phyplan-reward"),
    ("DQN", "dqn-landing", "dqn"),
    ("PPO", "ppo-landing", "ppo"),
)
HIFI = (("hifi-MCTS", "hifi-mcts", "hifi-mcts-nominal"),)  # (with PhyPlan's latent estimates, nominal latents)
# (planner, reference, what differs): paired differences printed under the every-planner table
CONTROLS = (
    ("phyplan", "phyplan-reward", "the feedback: landing point and track against the reward only"),
    ("hifi-mcts", "hifi-mcts-nominal", "the latents: PhyPlan's estimates against the nominal values"),
    # experiments/fair50-budget.yaml: PhyPlan with hifi-mcts's point belief and budget, over the composed skills
    ("hifi-mcts", "phyplan-point10", "the model alone: pybullet against the skills, the same search, belief, budget"),
)


def _ci(values: list[float]) -> str:
    mean, ci = mean_ci(values)
    return f"{mean:.3f} ± {ci:.3f}" if not math.isnan(ci) else f"{mean:.3f}"


def _solved(records: list[TrialRecord]) -> str:
    k = sum(r.solved for r in records)
    return f"{k}/{len(records)} ({k / len(records):.0%})"


def _row(cells: list[str], header: bool = False) -> None:
    """One row of a Markdown table (and the rule under it, for a header)."""
    print("| " + " | ".join(cells) + " |")
    if header:
        print("|" + "---|" * len(cells))


def _common(by_planner: dict[str, dict[tuple[int, int], list[TrialRecord]]], trials: int) -> set[tuple[int, int]]:
    """The (seed, context) pairs every planner finished all trials of."""
    sets = [{k for k, rs in episodes.items() if len(rs) == trials} for episodes in by_planner.values()]
    return set.intersection(*sets) if sets else set()


Episodes = dict[str, dict[tuple[int, int], list[TrialRecord]]]  # planner -> (seed, context) -> its trials


def tables(directories: list[Path]) -> None:
    """Per task: the equal-feedback planners on the contexts all of them finished, then every planner, hifi-mcts
    included, on the contexts all of them finished (one table when the two sets are the same)."""
    records: list[TrialRecord] = []
    failed: list[dict] = []
    for directory in directories:
        more, lost = load_records(directory)
        records += more
        failed += lost
    if failed:
        print(f"{len(failed)} failed episodes: {[line['key'] for line in failed]}")
    trials = max(r.trial for r in records) + 1
    by_task: dict[str, Episodes] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for r in records:
        by_task[r.task][r.planner][(r.seed, r.context)].append(r)
    equal = {p for _, a, b in REGIMES for p in (a, b)} | {"random"}
    for task_id, by_planner in by_task.items():
        done = {p: sum(len(rs) == trials for rs in e.values()) for p, e in by_planner.items()}
        short = {p: n for p, n in done.items() if 2 * n < max(done.values())}  # an unfinished sweep's slow planners
        by_planner = {p: e for p, e in by_planner.items() if p not in short}
        everyone = _common(by_planner, trials)
        feedback = {p: e for p, e in by_planner.items() if p in equal}
        if len(feedback) < len(by_planner) and len(_common(feedback, trials)) > len(everyone):
            _task_table(task_id, feedback, trials, "the equal-feedback planners", (REGIMES,))
        _task_table(task_id, by_planner, trials, "every planner", (REGIMES, HIFI), short)
        task = load_task(task_id)
        if task.spec.latents:
            for planner in by_planner:
                rows = summarize_estimates(
                    [r for key, rs in by_planner[planner].items() if key in everyone for r in rs], task
                )
                if not any(row.estimated for row in rows):
                    continue
                if all(row.fixed for row in rows if row.estimated):
                    print(f"\n{planner}: plans with the same latents on every trial (no estimate from its trials)")
                    continue
                print(f"\n{planner}: latent estimates it planned with (trials 2 onwards)\n")
                print(f"```\n{format_estimates(rows)}\n```")


def _task_table(
    task_id: str, by_planner: Episodes, trials: int, who: str, blocks: tuple, short: dict[str, int] | None = None
) -> None:
    """Regret after each trial and solved shares on the contexts every planner of ``by_planner`` finished, then
    the paired differences of ``blocks`` (REGIMES: to PhyPlan on the same signal; HIFI: to ``phyplan``)."""
    keep = _common(by_planner, trials)
    every = set().union(*(set(e) for e in by_planner.values()))
    left_out = f"; {len(every - keep)} contexts left out: not finished by every planner" if every - keep else ""
    print(f"\n## {task_id}: {who}, {len(keep)} contexts, the same for every planner, {trials} trials{left_out}\n")
    for planner, n in (short or {}).items():
        print(f"{planner}: left out, finished {n} contexts only (under half the others')")

    def at(planner: str, k: int) -> list[TrialRecord]:
        return [rs[k] for key, rs in sorted(by_planner[planner].items()) if key in keep]

    head = [f"regret@{k + 1}" for k in range(trials)]
    _row(["planner", *head, "solved@1", f"solved@{trials}"], header=True)
    order = [p for _, a, b in REGIMES + HIFI for p in (a, b)] + ["random"]
    for planner in sorted(by_planner, key=lambda p: (order.index(p) if p in order else len(order), p)):
        cells = [_ci([r.regret for r in at(planner, k)]) for k in range(trials)]
        _row([planner, *cells, _solved(at(planner, 0)), _solved(at(planner, trials - 1))])
    last = trials - 1

    def paired(planner: str, reference: str) -> str:
        """regret − the reference's, context by context (the same contexts), mean ± 95% CI."""
        if reference not in by_planner or planner == reference:
            return "—"
        ours, theirs = ([r.regret for r in at(p, last)] for p in (planner, reference))
        return _ci(list(np.array(ours) - np.array(theirs)))

    print(f"\nafter {trials} trials; Δ = regret − that column's PhyPlan row, paired by context (mean ± 95% CI)")
    headers = {
        REGIMES: "feedback: landing point (PhyPlan's signal) | reward only (the baselines' signal)",
        HIFI: "latents: PhyPlan's estimates | nominal",
    }
    for pairs in blocks:
        header = headers[pairs]
        references = REGIMES[0][1:] if pairs is REGIMES else ("phyplan", "phyplan")
        first_head, second_head = header.split(" | ")
        print()
        _row(
            [
                "method",
                f"{first_head}: planner",
                "regret",
                "solved",
                "Δ",
                f"{second_head}: planner",
                "regret",
                "solved",
                "Δ",
            ],
            header=True,
        )
        for method, first, second in pairs:
            cells = [method]
            for planner, reference in zip((first, second), references, strict=True):
                if planner not in by_planner:
                    cells += [planner, "not run", "", ""]
                    continue
                rs = at(planner, last)
                cells += [planner, _ci([r.regret for r in rs]), _solved(rs), paired(planner, reference)]
            _row(cells)
    pairs = [c for c in CONTROLS if HIFI in blocks and c[0] in by_planner and c[1] in by_planner]
    if pairs:
        print()
        _row(["paired after the last trial", "differs in", "Δ regret"], header=True)
        for planner, control, what in pairs:
            _row([f"{planner} − {control}", what, paired(planner, control)])


def estimator(tasks: list[str], contexts: int, seed: int = 0) -> None:
    """The skill chain's estimate from one random trial per context, against the truth."""
    print("task | latent | estimated | abs. error (mean ± 95% CI) | nominal abs. error", end="")
    print(" | median abs. error | max abs. error")
    coarse, fine = make_simulator("skills"), make_simulator("pybullet")
    try:
        for task_id in tasks:
            task = load_task(task_id)
            nominal = task.nominal_latents()
            found: dict[str, list[tuple[float, float]]] = defaultdict(list)
            for c in range(contexts):
                context = task.context(seed, c)
                action = task.action_space.sample(np.random.default_rng([seed, c]))
                outcome = fine.rollout(task, context, action)[0]
                estimates = coarse.infer_latents(task, context.public().with_latents(nominal), action, outcome)
                for name, value in estimates.items():
                    found[name].append((value, context.latents[name]))
            for lat in task.spec.latents:
                pairs = found[lat.name]
                share = f"{len(pairs)}/{contexts} ({len(pairs) / contexts:.0%})"
                if not pairs:
                    print(f"{task_id} | {lat.name} | {share} | no estimate | | |")
                    continue
                errors = [abs(v - t) for v, t in pairs]
                off = float(np.mean([abs(nominal[lat.name] - t) for _, t in pairs]))
                spread = f"{np.median(errors):.3f} | {max(errors):.3f}"
                print(f"{task_id} | {lat.name} | {share} | {_ci(errors)} | {off:.3f} | {spread}")
    finally:
        coarse.close()
        fine.close()


def probes(contexts: int, seed: int = 0) -> None:
    """The coarse model against the fine simulator on random actions: the struck puck's top speed (Slide, Bridge)
    and the landing point (Bounce), at nominal latents, one action per context."""
    coarse, fine = make_simulator("skills"), make_simulator("pybullet")

    def top_speed(track) -> float:
        return float(np.hypot(track.velocities[:, 0], track.velocities[:, 1]).max())

    try:
        print("task | probe | contexts | median | 10% | 90% | by fine-simulator speed tercile (low / mid / high)")
        for task_id in ("slide", "bridge", "bounce"):
            task = load_task(task_id)
            ratios, speeds, offsets = [], [], []
            for c in range(contexts):
                context = task.context(seed, c)
                context = context.with_latents({**context.latents, **task.nominal_latents()})
                action = task.action_space.sample(np.random.default_rng([seed, c, 1]))
                real, model = fine.rollout(task, context, action)[0], coarse.rollout(task, context, action)[0]
                if task_id == "bounce":
                    offsets.append(float(np.hypot(*(np.array(model.landing[:2]) - real.landing[:2]))))
                else:
                    speeds.append(top_speed(real.piece))
                    ratios.append(top_speed(model.piece) / speeds[-1] - 1.0)
            if task_id == "bounce":
                q = np.percentile(offsets, [50, 10, 90])
                print(
                    f"bounce | landing offset, coarse − fine (m) | {contexts} | {q[0]:.3f} | {q[1]:.3f} | {q[2]:.3f} |"
                )
                continue
            q = np.percentile(ratios, [50, 10, 90])
            order = np.argsort(speeds)
            terciles = " / ".join(f"{np.median(np.array(ratios)[part]):+.1%}" for part in np.array_split(order, 3))
            cells = f"{q[0]:+.1%} | {q[1]:+.1%} | {q[2]:+.1%} | {terciles}"
            print(f"{task_id} | puck top speed, coarse / fine − 1 | {contexts} | {cells}")
    finally:
        coarse.close()
        fine.close()


def reuse(contexts: int, actions: int, save: Path | None, against: Path | None, seed: int = 0) -> None:
    """pybullet's landings from a reused scene (what hifi-mcts searches with) against full rollouts (the real
    trials): how far apart they land, per task. ``save`` writes the full rollouts' landings, times and tracks;
    ``against`` compares them bitwise with a file saved by another checkout (e.g. main)."""
    fine, reused = make_simulator("pybullet"), make_simulator("pybullet")
    full: dict[str, np.ndarray] = {}
    print("task | actions | median |Δ landing| (m) | max |Δ landing| (m)")
    try:
        for task_id in ("launch", "bounce", "slide", "bridge"):
            task = load_task(task_id)
            off = []
            for c in range(contexts):
                context = task.context(seed, c)
                batch = task.action_space.denormalise(
                    np.random.default_rng([seed, c]).random((actions, task.action_space.dim))
                )
                outcomes = fine.rollout(task, context, batch)
                landed = np.array([o.landing for o in outcomes])
                full[f"{task_id}/{c}/landing"] = np.column_stack([landed, [o.time for o in outcomes]])
                full[f"{task_id}/{c}/track"] = np.concatenate([o.piece.positions for o in outcomes])
                off += list(np.hypot(*(reused.landings(task, context, batch) - landed)[:, :2].T))
            print(f"{task_id} | {len(off)} | {np.median(off):.1e} | {max(off):.1e}")
    finally:
        fine.close()
        reused.close()
    if save is not None:
        np.savez(save, **full)
    if against is not None:
        with np.load(against) as theirs:
            same = set(theirs.files) == set(full) and all(np.array_equal(theirs[k], full[k]) for k in full)
        print(f"full rollouts {'bitwise equal to' if same else 'DIFFER from'} {against}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="part", required=True)
    t = sub.add_parser("tables", help="tables from a sweep of experiments/fair.yaml")
    t.add_argument("dir", type=Path, nargs="+", help="results folders of sweeps on the same seed and contexts")
    e = sub.add_parser("estimator", help="latent estimates from one random trial per context")
    e.add_argument("--contexts", type=int, default=30)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--tasks", nargs="+", default=["slide", "bridge"])
    p = sub.add_parser("probes", help="the coarse model against the fine simulator: puck speed, bounce landing")
    p.add_argument("--contexts", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    r = sub.add_parser("reuse", help="landings from a reused pybullet scene against full rollouts")
    r.add_argument("--contexts", type=int, default=3)
    r.add_argument("--actions", type=int, default=20)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--save", type=Path, help="write the full rollouts (.npz), to compare another checkout's with")
    r.add_argument("--against", type=Path, help="compare the full rollouts bitwise with a saved .npz")
    args = ap.parse_args()
    if args.part == "tables":
        tables(args.dir)
    elif args.part == "reuse":
        reuse(args.contexts, args.actions, args.save, args.against, args.seed)
    elif args.part == "probes":
        probes(args.contexts, args.seed)
    else:
        estimator(args.tasks, args.contexts, args.seed)


if __name__ == "__main__":
    main()
