"""The ``phyplan`` command line."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phyplan.compose.reach import REFUSE_SHARE
from phyplan.core.errors import PhyPlanError, TaskFileError, short_repr
from phyplan.taskfile.safeyaml import parse_yaml

if TYPE_CHECKING:
    from phyplan.core.registry import Registry
    from phyplan.core.trainable import Trainable
    from phyplan.pinn import NetworkSkill

DEMO_CONTEXTS = 5
VERBOSE_HELP = "log what PhyPlan does to stderr (-v: info, -vv: debug)"


def _benchmark_tasks() -> list[str]:
    """PhyPlan's own task plugins, in the order it registers them: the benchmark tasks."""
    from phyplan.core.hookspecs import PROJECT
    from phyplan.core.registry import get_registry

    return [i for i, info in get_registry().entries["task"].items() if info.distribution == PROJECT]


def trainable(id: str, registry: Registry | None = None) -> Trainable:
    """The class of planner ``id``, if it is :class:`Trainable`; else an error naming those that are."""
    from phyplan.core.errors import PluginLoadError
    from phyplan.core.registry import get_registry
    from phyplan.core.trainable import Trainable

    reg = registry or get_registry()
    cls = reg.load("planner", id)
    if isinstance(cls, type) and isinstance(cls, Trainable):
        return cls
    found = []
    for other in reg.ids("planner"):
        try:
            target = reg.load("planner", other)
        except PluginLoadError:  # a broken plugin is not the question here
            continue
        if isinstance(target, Trainable) and not reg.get("planner", other).options:
            found.append(other)
    raise PluginLoadError(f"planner {id!r} has nothing to train; trainable planners: {', '.join(found) or 'none'}")


def variant(registry: Registry, kind: str, id: str, which: str) -> str:
    """The id of plugin ``id``'s variant ``which`` (``id`` itself if it is one), e.g. pybullet's ``robot``."""
    info = registry.get(kind, id)
    if info.variant_of is not None and info.variant_of[1] == which:
        return id
    found = [i.id for i in registry.entries[kind].values() if i.variant_of == (id, which)]
    if found:
        return found[0]
    having = [f"{v[0]} ({i.id})" for i in registry.entries[kind].values() if (v := i.variant_of) and v[1] == which]
    raise PhyPlanError(f"{kind} {id!r} has no {which} variant; {kind}s with one: {', '.join(having) or 'none'}")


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
            out[key] = float(value) if _is_float(value) else parse_yaml(value, f"option {key!r}", "option value")
        except TaskFileError as exc:
            problem = exc.problems[0][1]
            raise PhyPlanError(f"option {short_repr(pair)}: the value is not valid YAML ({problem})") from None
    return out


def cmd_plugins(args: argparse.Namespace) -> int:
    from phyplan.core.registry import get_registry

    reg = get_registry()
    if args.options:
        return _print_options(reg)
    rows = [(i.kind, i.id, i.distribution, i.version, i.target, i.summary) for i in reg.all()]
    head = ("kind", "id", "distribution", "version", "source", "summary")
    widths = [max(len(str(r[c])) for r in [head, *rows]) for c in range(len(head))]
    for row in [head, *rows]:
        print("  ".join(str(v).ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
    if reg.failures:
        print(f"\n{len(reg.failures)} plugin(s) failed to load:")
        for f in reg.failures:
            print(f"  {f.plugin} ({f.distribution}) at {f.stage}: {f.error}")
    return 0


def _print_table(rows: list[list[str]], indent: str = "  ") -> None:
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    for row in rows:
        print(indent + "  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())


def _print_options(reg: Any) -> int:
    """``phyplan plugins --options``: each plugin class's options once; a preset as the defaults it changes."""
    from phyplan.core.factory import options_of
    from phyplan.core.trainable import Trainable
    from phyplan.docgen import describe

    first: dict[tuple[str, str], str] = {}  # (kind, target) -> the id whose table lists the class's options
    for info in sorted(reg.all(), key=lambda i: bool(i.options)):  # a class's plain id before its presets
        first.setdefault((info.kind, info.target), info.id)
    for info in reg.all():
        if info.kind == "task":
            continue
        head = f"{info.kind} {info.id}"
        owner = first[(info.kind, info.target)]
        if owner != info.id:
            changed = ", ".join(f"{k}={v!r}" for k, v in info.options.items())
            print(f"{head}: the options of {info.kind} {owner}" + (f", with {changed}" if changed else ""))
            continue
        try:
            model = options_of(info.kind, info.id, reg)
        except PhyPlanError as exc:
            print(f"{head}: {exc}")
            continue
        tables = [("options", model, info.options)]
        cls = reg.load(info.kind, info.id)
        if isinstance(cls, Trainable):
            tables.append((f"train options (baselines train {info.id} --option KEY=VALUE)", cls.TrainOptions, {}))
        for title, options, preset in tables:
            rows = [[r["name"], r["type"], r["default"], r["range"], r["doc"]] for r in describe(options, preset)]
            print(f"{head} {title}:" if rows else f"{head}: no {title}")
            if rows:
                _print_table([["name", "type", "default", "range", "description"], *rows])
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from phyplan.compose.check import analyse
    from phyplan.taskfile.task import load_task

    for flag, value, low in (("--reach", args.reach, 0), ("--reach-actions", args.reach_actions, 8),
                             ("--confirm", args.confirm, 0), ("--samples", args.samples, 1)):  # fmt: skip
        if value < low:
            raise PhyPlanError(f"{flag} must be an integer >= {low}, got {value}")
    if not 0 < args.refuse_share <= 1:
        raise PhyPlanError(f"--refuse-share must be a share in (0, 1], got {args.refuse_share}")
    failed = 0
    for name in args.files:
        try:
            task = load_task(name)
            report = analyse(
                task,
                name,
                samples=args.samples,
                fidelity_n=args.fidelity,
                reach_contexts=args.reach,
                reach_actions=args.reach_actions,
                confirm=args.confirm,
                refuse_share=args.refuse_share,
            )
        except PhyPlanError as exc:
            print(exc, file=sys.stderr)
            failed += 1
            continue
        spec = task.spec
        verdict = f"refused: {len(report.errors)} error(s)" if report.errors else "ok"
        print(
            f"{name}: {verdict} — task {task.id!r}: {len(spec.objects)} objects, actions "
            f"{list(task.action_space.names)}, latents {[lat.name for lat in spec.latents]}, "
            f"skills {spec.skill_ids}"
        )
        for line in report.lines():
            print(line, file=sys.stderr if line.lstrip().startswith("error") else sys.stdout)
        failed += bool(report.errors)
    return 1 if failed else 0


def _print_summary(records: list, title: str) -> None:
    from phyplan.run.stats import efficiency, format_efficiency, format_table, summarize

    print(format_table(summarize(records), title))
    print(format_efficiency(efficiency(records)))


def _print_estimates(records: list, task_name: str) -> None:
    """For a task with hidden latents: how often the planner planned with an estimate, and its error."""
    from phyplan.run.estimates import format_estimates, summarize_estimates
    from phyplan.taskfile.task import load_task

    task = load_task(task_name)
    if task.spec.latents:
        print("latent estimates the planner planned with, trials 2 onwards, against each context's truth:")
        print(format_estimates(summarize_estimates(records, task)))


def _run(task: str, planner: str, args: argparse.Namespace, out: Path) -> list:
    from tqdm import tqdm

    from phyplan.core.registry import get_registry
    from phyplan.run.runner import RunConfig, run

    simulator = variant(get_registry(), "simulator", args.simulator, "robot") if args.robot else args.simulator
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
    from phyplan.run.results import check_out_dir

    if not args.out.strip():
        check_out_dir(args.out)  # the clear error for an empty --out, before anything is built
    records = _run(args.task, args.planner, args, Path(args.out))
    _print_summary(records, f"{args.task} · planner {args.planner} · seed {args.seed} · results in {args.out}")
    _print_estimates(records, args.task)
    from phyplan.compose.chain import out_of_range_summary

    line = out_of_range_summary(r.predicted for r in records)
    if line:
        print(line)
    from phyplan.run.runner import execution_failures

    if execution_failures(records):
        print(execution_failures(records))
    if not args.no_log:
        print(f"replay: phyplan replay {args.out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from phyplan.run.results import check_out_dir

    out = check_out_dir(args.out)
    args.resume = True  # a demo run already in --out/<task> is continued; nothing there is ever deleted
    for task in _benchmark_tasks():
        records = _run(task, args.planner, args, out / task)
        _print_summary(records, f"\n{task} · planner {args.planner} · seed {args.seed}")
    print(f"\nresults and Rerun recordings in {out}/<task>; replay one with: phyplan replay {out}/bridge --context 0")
    return 0


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_replay(args: argparse.Namespace) -> int:
    from phyplan.run.recording import RECORDINGS, recording_files

    root = Path(args.dir) / RECORDINGS
    if not root.is_dir():
        raise PhyPlanError(f"{args.dir}: no recordings here (expected {root}/); was the run made with --no-log?")
    files = recording_files(args.dir, args.context, args.trial)
    if not files:
        raise PhyPlanError(f"{root}: no recording matches context {args.context}, trial {args.trial}")
    if args.web:
        return _replay_web(files, args.port)
    command = ["rerun", *map(str, files)]
    if args.print or not _has_display() or shutil.which("rerun") is None:
        print("No display here; open the recordings on a machine with one:" if not args.print else "", file=sys.stderr)
        print(" ".join(command))
        return 0
    return subprocess.call(command)


def _replay_web(files: list[Path], port: int) -> int:
    """Serve ``files`` with Rerun's web viewer on the loopback interface until Ctrl-C."""
    import signal

    from phyplan import viewer

    # a shell starts a background job with SIGINT ignored, and Python then installs no handler: Ctrl-C (or a
    # SIGINT from the script that started us) must still stop the viewer
    signal.signal(signal.SIGINT, signal.default_int_handler)
    process = viewer.serve(files, port)
    print(f"Rerun web viewer for {len(files)} file(s), on this machine only: {viewer.url(port)}")
    print(f"from another machine, tunnel both ports first: {viewer.tunnel_hint(port)}")
    print("then open the address above there; Ctrl-C stops the viewer", flush=True)
    try:
        return process.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.stop(process)


def _network_skills(ids: list[str] | None) -> list[type[NetworkSkill]]:
    from phyplan.core.registry import get_registry
    from phyplan.pinn import NetworkSkill

    reg = get_registry()
    chosen = ids or reg.ids("skill")
    classes = [reg.load("skill", i) for i in chosen]
    for i, cls in zip(chosen, classes, strict=True):
        if ids and not (isinstance(cls, type) and issubclass(cls, NetworkSkill)):
            raise PhyPlanError(f"skill {i!r} is not a learned skill: nothing to train or evaluate")
    return [c for c in classes if isinstance(c, type) and issubclass(c, NetworkSkill)]


def _variants(cls: type[NetworkSkill], wanted: list[str] | None) -> list[str]:
    from phyplan.pinn import SHIPPED_VARIANTS
    from phyplan.pinn.skill import VARIANTS

    unknown = [v for v in wanted or () if v not in VARIANTS]
    if unknown:
        raise PhyPlanError(f"--variant {unknown[0]!r}: expected one of {', '.join(VARIANTS)}")
    return [v for v in (wanted or SHIPPED_VARIANTS) if v in cls.variants]


def cmd_skills_train(args: argparse.Namespace) -> int:
    from phyplan.run.runner import single_threaded

    with single_threaded():  # as `run`: extra threads only contend for the cores with other work
        return _train(args)


def _train(args: argparse.Namespace) -> int:
    from phyplan.core.factory import make_simulator
    from phyplan.core.registry import get_registry

    if args.cover:
        return _train_cover(args)
    own = args.simulator != "pybullet"  # pybullet's data is the ground truth, generated by each skill itself
    source = "perception" if args.perception else args.simulator if own else "truth"
    if args.perception and own:
        raise PhyPlanError(f"--perception films pybullet rollouts; drop --simulator {args.simulator}")
    if own and not args.out:
        raise PhyPlanError(f"skills trained on {args.simulator!r} data need --out: the shipped weights are pybullet's")
    fine = variant(get_registry(), "simulator", args.simulator, "perceived") if args.perception else args.simulator
    simulator = make_simulator(fine) if args.perception or own else None
    try:
        print(f"{'skill':<8} {'variant':<8} {'rollouts':>8} {'seconds':>8} {'val rel L2':>11}")
        for cls in _network_skills(args.skill):
            _train_variants(cls, args, source, simulator)
    finally:
        if simulator is not None:
            simulator.close()
    if args.out:
        print(f"runs use these weights with PHYPLAN_SKILL_WEIGHTS={Path(args.out).resolve()}")
    return 0


def _train_cover(args: argparse.Namespace) -> int:
    """``skills train --cover TASK``: retrain the task's skills over input ranges that cover its queries, into the
    task's weights folder (where a run of the task finds them) or ``--out``."""
    from phyplan.compose.check import cover_ranges
    from phyplan.taskfile.task import load_task, weights_folder

    if args.perception:
        raise PhyPlanError("--cover trains on the fine simulator's ground truth; drop --perception")
    task = load_task(args.cover)
    folder = Path(args.out) if args.out else weights_folder(task)
    if folder is None:
        raise PhyPlanError(f"{args.cover}: not a task file; give --out DIR")
    wanted = cover_ranges(task)
    if args.skill:
        wanted = {k: v for k, v in wanted.items() if k in args.skill}
    if not wanted:
        print(f"{args.cover}: every skill of the chain is queried inside its training range; nothing to train")
        return 0
    args.out = str(folder)
    print(f"{'skill':<8} {'variant':<8} {'rollouts':>8} {'seconds':>8} {'val rel L2':>11}  ranges (into {folder})")
    for cls in _network_skills(list(wanted)):
        _train_variants(cls, args, "truth", None, ranges=wanted[cls.id])
    if args.out != str(weights_folder(task)):
        print(f"a run of the task uses them with `skill_weights: {folder}` in the task file")
    return 0


def _train_variants(
    cls: type[NetworkSkill], args: argparse.Namespace, source: str, simulator: Any, ranges: dict | None = None
) -> None:
    """One skill's data (from ``simulator``: None for the ground truth), then each asked-for variant trained on it."""
    from tqdm import tqdm

    from phyplan.pinn import relative_l2, train_skill, validation_data

    validation, _ = validation_data(cls)  # held-out ground truth, also for perception-trained weights
    data = cls.generate(args.rollouts or cls.default_rollouts, args.seed, ranges, simulator=simulator)
    steps = cls.steps if args.steps is None else args.steps
    lbfgs = cls.lbfgs_steps if args.lbfgs_steps is None else args.lbfgs_steps
    for variant in _variants(cls, args.variant):
        with tqdm(total=steps + lbfgs, desc=f"{cls.id} {variant}", unit="step", disable=None, leave=False) as bar:

            def progress(done: int, total: int) -> None:
                bar.n = done
                bar.refresh()

            skill = train_skill(
                cls, variant, data=data, seed=args.seed, steps=steps, lbfgs_steps=lbfgs, progress=progress
            )
        out = Path(args.out) / f"{cls.id}-{variant}.pt" if args.out else cls.shipped_weights(variant, source)
        skill.training = {**skill.training, "data_source": source}
        if ranges:  # what the data covered, beyond the declared training range
            skill.training["ranges"] = {k: list(ranges.get(k, v)) for k, v in cls.input_ranges.items()}
        skill.save(out)
        print(
            f"{cls.id:<8} {variant:<8} {skill.training['rollouts']:>8} {skill.training['seconds']:>8.1f} "
            f"{relative_l2(skill, validation):>11.2e}" + (f"  {ranges}" if ranges else "")
        )


def cmd_skills_eval(args: argparse.Namespace) -> int:
    from phyplan.pinn import relative_l2, validation_data
    from phyplan.pinn.ablation import has_ansatz, zeroed

    if args.perception and args.weights:
        raise PhyPlanError("--perception picks the shipped perception-trained weights, --weights others: give one")
    print(f"{'skill':<8} {'variant':<8} {'rollouts':>8} {'val rel L2':>11} {'extrap rel L2':>14}")
    notes = []
    for cls in _network_skills(args.skill):
        validation, extrapolation = validation_data(cls)
        formula = None
        for variant in _variants(cls, args.variant):
            path = Path(args.weights) / f"{cls.id}-{variant}.pt" if args.weights else "shipped"
            skill = cls(variant, weights=path, data="perception" if args.perception else "truth")
            errors = relative_l2(skill, validation), relative_l2(skill, extrapolation)
            rollouts = skill.training.get("rollouts", 0)
            print(f"{cls.id:<8} {variant:<8} {rollouts:>8} {errors[0]:>11.2e} {errors[1]:>14.2e}")
            if has_ansatz(cls):  # the ansatz with the network's correction off: what the learning adds to
                off = zeroed(skill)
                formula = formula or (relative_l2(off, validation), relative_l2(off, extrapolation))
                for where, mine, theirs in zip(("inside", "outside"), errors, formula, strict=True):
                    if mine >= theirs:
                        notes.append(
                            f"{cls.id} {variant} does not beat its formula {where} the training range "
                            f"({mine:.2e} against {theirs:.2e})"
                        )
        if formula is not None:
            print(f"{cls.id:<8} {'formula':<8} {'-':>8} {formula[0]:>11.2e} {formula[1]:>14.2e}")
    for note in notes:
        print(f"note: {note}")
    return 0


def cmd_baselines_train(args: argparse.Namespace) -> int:
    from phyplan.core.options import option_problems
    from phyplan.taskfile.task import load_task

    cls = trainable(args.model)
    budget, problems = option_problems(cls.TrainOptions, _options(args.option))
    if problems:
        raise PhyPlanError(f"baselines train {args.model}: " + "; ".join(f"option {k!r}: {m}" for k, m in problems))
    print(f"{'model':<6} {'task':<8} {'rollouts':>8} {'seconds':>8}  weights")
    for name in args.task or _benchmark_tasks():
        task = load_task(name)
        model, info = cls.train(name, seed=args.seed, progress=True, **budget)
        out = Path(args.out) / cls.weights_path(task.id).name if args.out else cls.weights_path(task.id)
        cls.save(model, out, task, info)
        print(f"{args.model:<6} {task.id:<8} {info['rollouts']:>8} {info['seconds']:>8.1f}  {out}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from phyplan.bench import load_experiment, sweep
    from phyplan.bench.pools import check_workers

    check_workers(args.workers)
    if not args.out.strip():
        raise PhyPlanError("--out is empty; expected the path of a results folder")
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
            tasks=args.task,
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


def cmd_export(args: argparse.Namespace) -> int:
    from phyplan.bench.export import export

    path = export(args.dir, args.format, args.out)
    print(path)
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    import json

    if args.kind == "options":
        from phyplan.docgen import options_schemas

        print(json.dumps(options_schemas(), indent=2))
        return 0
    from phyplan.docgen import schemas

    print(json.dumps(schemas()[args.kind], indent=2))
    return 0


def _add_run_args(p: argparse.ArgumentParser, contexts: int = 10) -> None:
    p.add_argument(
        "--contexts", type=int, default=contexts, help="contexts (goal placements) to run (default %(default)s)"
    )
    p.add_argument("--trials", type=int, default=5, help="real trials per context (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the contexts and the planner (default %(default)s)")
    p.add_argument("--simulator", default="pybullet", help="fine simulator plugin (default %(default)s)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help="planner option")
    p.add_argument("--sim-option", action="append", default=[], metavar="KEY=VALUE", help="simulator option")
    p.add_argument("--no-log", action="store_true", help="write no Rerun recordings")
    p.add_argument(
        "--robot",
        action="store_true",
        help="carry out every real trial with the task's Franka Panda arms (the simulator's robot variant)",
    )


def _add_global_args(ap: argparse.ArgumentParser) -> None:
    from phyplan.run.provenance import version

    ap.add_argument("--version", action="version", version=f"phyplan {version()}")
    ap.add_argument("-v", "--verbose", action="count", default=0, help=VERBOSE_HELP)


def _verbose_everywhere(ap: argparse.ArgumentParser) -> None:
    """``-v`` after any (sub)command as well as before it; a subcommand's own default must not reset the count."""
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                sub.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS, help=VERBOSE_HELP)
                _verbose_everywhere(sub)


def _configure_logging(verbose: int) -> None:
    """``logging.getLogger("phyplan")`` to stderr at INFO (-v) or DEBUG (-vv); warnings always."""
    import logging

    logger = logging.getLogger("phyplan")
    for old in [h for h in logger.handlers if h.get_name() == "phyplan-cli"]:  # main() called again in-process
        logger.removeHandler(old)
    handler = logging.StreamHandler(sys.stderr)
    handler.set_name("phyplan-cli")
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="phyplan", description="Physical task planning with skill networks.")
    _add_global_args(ap)
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plugins", help="list installed plugins")
    p.add_argument("--options", action="store_true", help="list each plugin's options: type, default, range, doc")
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser("check", help="validate task files")
    p.add_argument("files", nargs="+", help="task files (or task plugin ids)")
    p.add_argument("--samples", type=int, default=512, help="actions sampled through the skill chain (default 512)")
    p.add_argument(
        "--fidelity", type=int, default=0, metavar="N", help="also compare N random actions in the coarse and fine sims"
    )
    p.add_argument(
        "--reach", type=int, default=12, metavar="K", help="contexts the goal's reachability is searched in (0: off)"
    )
    p.add_argument("--reach-actions", type=int, default=192, metavar="N", help="coarse actions searched per context")
    p.add_argument("--confirm", type=int, default=3, metavar="M", help="fine rollouts of the best actions per context")
    p.add_argument(
        "--refuse-share",
        type=float,
        default=REFUSE_SHARE,
        metavar="S",
        help="refuse the task where the goal is out of reach in at least this share of the contexts (0.5)",
    )
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("run", help="run a planner on a task")
    p.add_argument("task", help="task plugin id (e.g. bridge) or task file")
    p.add_argument("--planner", required=True, help="planner plugin id (e.g. random)")
    p.add_argument("--out", required=True, help="results directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    _add_run_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("demo", help="run the four benchmark tasks (the README's main job)")
    p.add_argument(
        "--out",
        default="phyplan-demo",
        help="results directory; a task's folder from an earlier demo with the same planner and seed is continued, "
        "one from a different run is refused (nothing is deleted)",
    )
    p.add_argument("--planner", default="phyplan", help="planner plugin id (default %(default)s)")
    _add_run_args(p, contexts=DEMO_CONTEXTS)
    p.set_defaults(func=cmd_demo)

    skills = sub.add_parser("skills", help="train or evaluate the learned skills").add_subparsers(
        dest="action", required=True
    )
    p = skills.add_parser("train", help="regenerate skill weights from fine-simulator rollouts")
    p.add_argument("--skill", action="append", help="skill id (repeatable; default: every learned skill)")
    p.add_argument("--variant", action="append", help="skill variant (repeatable; default: the shipped ones)")
    p.add_argument("--rollouts", type=int, help="fine-simulator rollouts of training data (default: per skill)")
    p.add_argument("--steps", type=int, help="Adam steps (default: the skill's, 2000 unless it sets `steps`)")
    p.add_argument(
        "--lbfgs-steps", type=int, help="L-BFGS iterations after Adam (default: the skill's, 500 unless it sets it)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the data and the initialisation")
    p.add_argument(
        "--out",
        help="write weights here (default: the skill's own weights/ folder); a run finds them with "
        "PHYPLAN_SKILL_WEIGHTS=DIR",
    )
    p.add_argument(
        "--cover",
        metavar="TASK",
        help="widen the training ranges of the skills TASK's chain queries outside them; the weights go to the task's "
        "weights folder (TASK's skill_weights, default <TASK stem>.skills beside it), where runs of TASK find them",
    )
    p.add_argument(
        "--perception",
        action="store_true",
        help="train on tracks a tracking camera perceives (colour detector, 60 frames/s) instead of ground truth; "
        "without --out this writes the shipped perception-trained weights",
    )
    p.add_argument("--simulator", default="pybullet", help="fine simulator of the skill data (default pybullet)")
    p.set_defaults(func=cmd_skills_train)
    p = skills.add_parser("eval", help="validation error of the skill weights on held-out rollouts")
    p.add_argument("--skill", action="append", help="skill id (repeatable; default: every learned skill)")
    p.add_argument("--variant", action="append", help="skill variant (repeatable)")
    p.add_argument("--weights", help="a folder of weights from `phyplan skills train --out` (default: shipped)")
    p.add_argument("--perception", action="store_true", help="the shipped perception-trained weights")
    p.set_defaults(func=cmd_skills_eval)

    baselines = sub.add_parser("baselines", help="train the learned baselines").add_subparsers(
        dest="action", required=True
    )
    p = baselines.add_parser("train", help="regenerate a baseline's weights from fine-simulator rollouts")
    p.add_argument("model", help="a trainable planner plugin id, e.g. dqn")
    p.add_argument("--task", action="append", help="task (repeatable; default: the benchmark tasks)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the training order")
    p.add_argument("--out", help="write weights here (default: the package's shipped weights)")
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="training budget, e.g. epochs=30 (the model's train options: `phyplan plugins --options`)",
    )
    p.set_defaults(func=cmd_baselines_train)

    p = sub.add_parser("bench", help="run an experiment file: tasks × planners × seeds × contexts")
    p.add_argument("experiment", help="experiment file (YAML), e.g. experiments/smoke.yaml")
    p.add_argument("--out", required=True, help="results directory")
    p.add_argument("--executor", choices=["local", "ray", "inline"], default="local", help="where episodes run")
    p.add_argument("--workers", type=int, help="worker processes, at least 1 (default: one per core)")
    p.add_argument("--address", help="ray: the address of an existing cluster (default: start a local one)")
    p.add_argument("--resume", action="store_true", help="skip the episodes already finished in --out")
    p.add_argument(
        "--task",
        action="append",
        help="run only this task's episodes (repeatable); `--resume` without it runs the rest into the same --out",
    )
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("report", help="write DIR/report.md and plots (PNG, PDF) from a results folder")
    p.add_argument("dir", help="results directory (of `phyplan run`, `phyplan bench` or `phyplan demo`)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("export", help="write one row per trial, every field, as CSV or Parquet")
    p.add_argument("dir", help="results directory (of `phyplan run`, `phyplan bench` or `phyplan demo`)")
    p.add_argument("--format", choices=["csv", "parquet"], default="csv", help="file format (default: %(default)s)")
    p.add_argument("--out", help="output file (default: DIR/trials.FORMAT)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("schema", help="print the JSON schema of task or experiment files, or of plugin options")
    p.add_argument(
        "kind", choices=["task", "experiment", "options"], help="which file format (options: by plugin kind and id)"
    )
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("replay", help="open a run's recordings in the Rerun viewer")
    p.add_argument("dir", help="results directory")
    p.add_argument("--context", type=int, help="only this context")
    p.add_argument("--trial", type=int, help="only this trial")
    p.add_argument("--print", action="store_true", help="print the viewer command instead of running it")
    p.add_argument("--web", action="store_true", help="serve Rerun's web viewer on 127.0.0.1 (headless machines)")
    p.add_argument(
        "--port", type=int, default=9090, help="--web: the viewer's port; gRPC uses the next (default %(default)s)"
    )
    p.set_defaults(func=cmd_replay)
    _verbose_everywhere(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    _configure_logging(args.verbose)
    try:
        return int(args.func(args))
    except PhyPlanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file or folder the command could not read or write
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (RecursionError, MemoryError) as exc:
        print(f"error: the input is too large or too deeply nested ({type(exc).__name__})", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished trials are saved (resume with --resume)", file=sys.stderr)
        return 130
