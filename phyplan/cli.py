"""The ``phyplan`` command line."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

from phyplan.core.errors import PhyPlanError

DEMO_TASKS = ("launch", "slide", "bounce", "bridge")
ROBOT_SIMULATOR = "pybullet-robot"


def _is_float(text: str) -> bool:
    """YAML reads 1e-3 as a string; numbers with a decimal point or exponent are floats here."""
    try:
        float(text)
    except ValueError:
        return False
    return any(c in text for c in ".eE") and text.strip().lower() not in ("nan", "inf", "-inf")


def _options(pairs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise PhyPlanError(f"option {pair!r}: expected KEY=VALUE, e.g. workers=2")
        try:
            out[key] = float(value) if _is_float(value) else yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise PhyPlanError(f"option {pair!r}: the value is not valid YAML ({exc})") from None
    return out


def cmd_plugins(args: argparse.Namespace) -> int:
    from phyplan.core.registry import get_registry

    reg = get_registry()
    rows = [(i.kind, i.id, i.distribution, i.version, i.target) for i in reg.all()]
    head = ("kind", "id", "distribution", "version", "source")
    widths = [max(len(str(r[c])) for r in [head, *rows]) for c in range(len(head))]
    for row in [head, *rows]:
        print("  ".join(str(v).ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
    if reg.failures:
        print(f"\n{len(reg.failures)} plugin(s) failed to load:")
        for f in reg.failures:
            print(f"  {f.plugin} ({f.distribution}) at {f.stage}: {f.error}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from phyplan.core.factory import load_task

    failed = 0
    for name in args.files:
        try:
            task = load_task(name)
        except PhyPlanError as exc:
            print(exc, file=sys.stderr)
            failed += 1
            continue
        spec = task.spec
        print(
            f"{name}: ok — task {task.id!r}: {len(spec.objects)} objects, actions "
            f"{list(task.action_space.names)}, latents {[lat.name for lat in spec.latents]}, "
            f"skills {spec.skills}"
        )
    return 1 if failed else 0


def _print_summary(records: list, title: str) -> None:
    from phyplan.core.stats import efficiency, format_efficiency, format_table, summarize

    print(format_table(summarize(records), title))
    print(format_efficiency(efficiency(records)))


def _run(task: str, planner: str, args: argparse.Namespace, out: Path) -> list:
    from tqdm import tqdm

    from phyplan.core.runner import RunConfig, run

    simulator = args.simulator
    if args.robot:
        if simulator not in ("pybullet", ROBOT_SIMULATOR):
            raise PhyPlanError(
                f"--robot runs trials on the {ROBOT_SIMULATOR!r} simulator; drop --simulator {simulator}"
            )
        simulator = ROBOT_SIMULATOR
    config = RunConfig(
        task=task,
        planner=planner,
        out=out,
        contexts=args.contexts,
        trials=args.trials,
        seed=args.seed,
        simulator=simulator,
        planner_options=_options(args.option),
        simulator_options=_options(args.sim_option),
        log=not args.no_log,
        resume=getattr(args, "resume", False),
    )
    with tqdm(
        total=config.contexts * config.trials, desc=f"{task} · {planner}", unit="trial", disable=None, leave=False
    ) as bar:

        def progress(done: int, total: int) -> None:
            bar.n = done
            bar.refresh()

        return run(config, progress=progress)


def cmd_run(args: argparse.Namespace) -> int:
    records = _run(args.task, args.planner, args, Path(args.out))
    _print_summary(records, f"{args.task} · planner {args.planner} · seed {args.seed} · results in {args.out}")
    if not args.no_log:
        print(f"replay: phyplan replay {args.out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    for task in DEMO_TASKS:  # replace the demo's own folders, nothing else under --out
        if (out / task / "run.json").exists():
            shutil.rmtree(out / task)
    for task in DEMO_TASKS:
        records = _run(task, args.planner, args, out / task)
        _print_summary(records, f"\n{task} · planner {args.planner} · seed {args.seed}")
    print(f"\nresults and Rerun recordings in {out}/<task>; replay one with: phyplan replay {out}/bridge --context 0")
    return 0


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_replay(args: argparse.Namespace) -> int:
    from phyplan.core.recording import RECORDINGS

    root = Path(args.dir) / RECORDINGS
    if not root.is_dir():
        raise PhyPlanError(f"{args.dir}: no recordings here (expected {root}/); was the run made with --no-log?")
    pattern = f"context-{args.context:03d}" if args.context is not None else "context-*"
    trial = f"trial-{args.trial:02d}.rrd" if args.trial is not None else "trial-*.rrd"
    files = sorted(root.glob(f"{pattern}/{trial}"))
    if not files:
        raise PhyPlanError(f"{root}: no recording matches context {args.context}, trial {args.trial}")
    command = ["rerun", *map(str, files)]
    if args.print or not _has_display() or shutil.which("rerun") is None:
        print("No display here; open the recordings on a machine with one:" if not args.print else "", file=sys.stderr)
        print(" ".join(command))
        return 0
    return subprocess.call(command)


def _network_skills(ids: list[str] | None) -> list[type]:
    from phyplan.core.registry import get_registry
    from phyplan.pinn import NetworkSkill

    reg = get_registry()
    chosen = ids or reg.ids("skill")
    classes = [reg.load("skill", i) for i in chosen]
    for i, cls in zip(chosen, classes, strict=True):
        if ids and not (isinstance(cls, type) and issubclass(cls, NetworkSkill)):
            raise PhyPlanError(f"skill {i!r} is not a learned skill: nothing to train or evaluate")
    return [c for c in classes if isinstance(c, type) and issubclass(c, NetworkSkill)]


def _variants(cls: type, wanted: list[str] | None) -> list[str]:
    from phyplan.pinn import SHIPPED_VARIANTS

    return [v for v in (wanted or SHIPPED_VARIANTS) if v in cls.variants]


def cmd_skills_train(args: argparse.Namespace) -> int:
    from phyplan.core.factory import make_simulator

    source = "perception" if args.perception else "truth"
    simulator = make_simulator("pybullet-perceived") if args.perception else None
    try:
        print(f"{'skill':<8} {'variant':<8} {'rollouts':>8} {'seconds':>8} {'val rel L2':>11}")
        for cls in _network_skills(args.skill):
            _train_variants(cls, args, source, simulator)
    finally:
        if simulator is not None:
            simulator.close()
    return 0


def _train_variants(cls: type, args: argparse.Namespace, source: str, simulator: Any) -> None:
    """One skill's data (from ``simulator``: None for the ground truth), then each asked-for variant trained on it."""
    from tqdm import tqdm

    from phyplan.pinn import relative_l2, train_skill, validation_data

    validation, _ = validation_data(cls)  # held-out ground truth, also for perception-trained weights
    data = cls.generate(args.rollouts or cls.default_rollouts, args.seed, simulator=simulator)
    for variant in _variants(cls, args.variant):
        with tqdm(
            total=args.steps + args.lbfgs_steps, desc=f"{cls.id} {variant}", unit="step", disable=None, leave=False
        ) as bar:

            def progress(done: int, total: int) -> None:
                bar.n = done
                bar.refresh()

            skill = train_skill(
                cls, variant, data=data, seed=args.seed, steps=args.steps, lbfgs_steps=args.lbfgs_steps,
                progress=progress,
            )  # fmt: skip
        out = Path(args.out) / f"{cls.id}-{variant}.pt" if args.out else cls.shipped_weights(variant, source)
        skill.training = {**skill.training, "data_source": source}
        skill.save(out)
        print(
            f"{cls.id:<8} {variant:<8} {skill.training['rollouts']:>8} {skill.training['seconds']:>8.1f} "
            f"{relative_l2(skill, validation):>11.2e}"
        )


def cmd_skills_eval(args: argparse.Namespace) -> int:
    from phyplan.pinn import relative_l2, validation_data

    if args.perception and args.weights:
        raise PhyPlanError("--perception picks the shipped perception-trained weights, --weights others: give one")
    print(f"{'skill':<8} {'variant':<8} {'rollouts':>8} {'val rel L2':>11} {'extrap rel L2':>14}")
    for cls in _network_skills(args.skill):
        validation, extrapolation = validation_data(cls)
        for variant in _variants(cls, args.variant):
            path = Path(args.weights) / f"{cls.id}-{variant}.pt" if args.weights else "shipped"
            skill = cls(variant, weights=path, data="perception" if args.perception else "truth")
            print(
                f"{cls.id:<8} {variant:<8} {skill.training.get('rollouts', 0):>8} "
                f"{relative_l2(skill, validation):>11.2e} {relative_l2(skill, extrapolation):>14.2e}"
            )
    return 0


def cmd_baselines_train(args: argparse.Namespace) -> int:
    import importlib

    from phyplan.core.factory import load_task

    module = importlib.import_module(f"phyplan.plugins.planners.{args.model}")
    print(f"{'model':<6} {'task':<8} {'rollouts':>8} {'seconds':>8}  weights")
    for name in args.task or DEMO_TASKS:
        task = load_task(name)
        if args.model == "dqn":
            budget = {
                "contexts": args.contexts,
                "actions": args.actions,
                "epochs": args.epochs,
                "workers": args.workers,
            }
        else:
            budget = {"steps": args.steps}
        model, info = module.train(name, seed=args.seed, progress=True, **budget)
        out = Path(args.out) / module.weights_path(task.id).name if args.out else module.weights_path(task.id)
        module.save(model, out, task, info)
        print(f"{args.model:<6} {task.id:<8} {info['rollouts']:>8} {info['seconds']:>8.1f}  {out}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from phyplan.bench import load_experiment, sweep

    experiment = load_experiment(args.experiment)
    options = {"address": args.address} if args.address else {}
    with tqdm(desc=experiment.name, unit="episode", mininterval=5) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        summary = sweep(
            experiment,
            args.out,
            executor=args.executor,
            workers=args.workers,
            resume=args.resume,
            progress=progress,
            **options,
        )
    print(
        f"{summary['episodes']} episodes in {summary['wall_seconds']:.0f} s on {summary['executor']} "
        f"({summary['workers']} workers); {summary['skipped']} already done; {len(summary['failed'])} failed"
    )
    for key in summary["failed"]:
        print(f"  failed: {key}")
    print(f"results: {Path(args.out) / 'results.jsonl'}; report: phyplan report {args.out}")
    return 1 if summary["failed"] else 0


def cmd_report(args: argparse.Namespace) -> int:
    from phyplan.bench.report import build

    print(build(args.dir))
    return 0


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--contexts", type=int, default=10, help="contexts (goal placements) to run (default 10)")
    p.add_argument("--trials", type=int, default=5, help="real trials per context (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the contexts and the planner (default 0)")
    p.add_argument("--simulator", default="pybullet", help="fine simulator plugin (default pybullet)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help="planner option")
    p.add_argument("--sim-option", action="append", default=[], metavar="KEY=VALUE", help="simulator option")
    p.add_argument("--no-log", action="store_true", help="write no Rerun recordings")
    p.add_argument(
        "--robot",
        action="store_true",
        help=f"carry out every real trial with the task's Franka Panda arms (simulator {ROBOT_SIMULATOR})",
    )


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="phyplan", description="Physical task planning with skill networks.")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("plugins", help="list installed plugins").set_defaults(func=cmd_plugins)

    p = sub.add_parser("check", help="validate task files")
    p.add_argument("files", nargs="+", help="task files (or task plugin ids)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("run", help="run a planner on a task")
    p.add_argument("task", help="task plugin id (e.g. bridge) or task file")
    p.add_argument("--planner", required=True, help="planner plugin id (e.g. random)")
    p.add_argument("--out", required=True, help="results directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    _add_run_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("demo", help="run the four benchmark tasks (the README's main job)")
    p.add_argument("--out", default="phyplan-demo", help="results directory (its task folders are replaced)")
    p.add_argument("--planner", default="phyplan", help="planner plugin id (default phyplan)")
    _add_run_args(p)
    p.set_defaults(contexts=5)
    p.set_defaults(func=cmd_demo)

    skills = sub.add_parser("skills", help="train or evaluate the learned skills").add_subparsers(
        dest="action", required=True
    )
    p = skills.add_parser("train", help="regenerate skill weights from fine-simulator rollouts")
    p.add_argument("--skill", action="append", help="skill id (repeatable; default: every learned skill)")
    p.add_argument(
        "--variant",
        action="append",
        choices=["pinn", "nn", "physics"],
        help="variant (repeatable; default: pinn and nn, the shipped ones)",
    )
    p.add_argument("--rollouts", type=int, help="fine-simulator rollouts of training data (default: per skill)")
    p.add_argument("--steps", type=int, default=2000, help="Adam steps (default 2000)")
    p.add_argument("--lbfgs-steps", type=int, default=500, help="L-BFGS iterations after Adam (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the data and the initialisation")
    p.add_argument("--out", help="write weights here (default: the package's shipped weights)")
    p.add_argument(
        "--perception",
        action="store_true",
        help="train on tracks a tracking camera perceives (colour detector, 60 frames/s) instead of ground truth; "
        "without --out this writes the shipped perception-trained weights",
    )
    p.set_defaults(func=cmd_skills_train)
    p = skills.add_parser("eval", help="validation error of the skill weights on held-out rollouts")
    p.add_argument("--skill", action="append", help="skill id (repeatable; default: every learned skill)")
    p.add_argument("--variant", action="append", choices=["pinn", "nn", "physics"], help="variant (repeatable)")
    p.add_argument("--weights", help="a folder of weights from `phyplan skills train --out` (default: shipped)")
    p.add_argument("--perception", action="store_true", help="the shipped perception-trained weights")
    p.set_defaults(func=cmd_skills_eval)

    baselines = sub.add_parser("baselines", help="train the learned baselines").add_subparsers(
        dest="action", required=True
    )
    p = baselines.add_parser("train", help="regenerate a baseline's weights from fine-simulator rollouts")
    p.add_argument("model", choices=["dqn", "ppo"], help="which baseline")
    p.add_argument("--task", action="append", help="task (repeatable; default: the four benchmark tasks)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the training order")
    p.add_argument("--out", help="write weights here (default: the package's shipped weights)")
    p.add_argument("--contexts", type=int, default=800, help="dqn: training contexts (default 800)")
    p.add_argument("--actions", type=int, default=20, help="dqn: random actions per context (default 20)")
    p.add_argument("--epochs", type=int, default=60, help="dqn: epochs (default 60)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="dqn: data processes (default: cores)")
    p.add_argument("--steps", type=int, default=20_000, help="ppo: environment steps (default 20000)")
    p.set_defaults(func=cmd_baselines_train)

    p = sub.add_parser("bench", help="run an experiment file: tasks × planners × seeds × contexts")
    p.add_argument("experiment", help="experiment file (YAML), e.g. experiments/smoke.yaml")
    p.add_argument("--out", required=True, help="results directory")
    p.add_argument("--executor", choices=["local", "ray", "inline"], default="local", help="where episodes run")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--address", help="ray: the address of an existing cluster (default: start a local one)")
    p.add_argument("--resume", action="store_true", help="skip the episodes already finished in --out")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("report", help="write DIR/report.md and plots from a sweep's results")
    p.add_argument("dir", help="results directory of `phyplan bench`")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("replay", help="open a run's recordings in the Rerun viewer")
    p.add_argument("dir", help="results directory")
    p.add_argument("--context", type=int, help="only this context")
    p.add_argument("--trial", type=int, help="only this trial")
    p.add_argument("--print", action="store_true", help="print the viewer command instead of running it")
    p.set_defaults(func=cmd_replay)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return int(args.func(args))
    except PhyPlanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished trials are saved (resume with --resume)", file=sys.stderr)
        return 130
