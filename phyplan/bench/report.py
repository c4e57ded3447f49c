"""``phyplan report DIR``: a Markdown report and plots (PNG and PDF) from a results folder alone.

Any folder works: a ``phyplan run`` folder, a ``phyplan bench`` sweep or the demo's folder of runs. Regret after
each real trial per task (mean with a bootstrap 95% interval and each context's value: the paper's Fig. 5), the
fraction of contexts solved within k attempts (Wilson 95% intervals), AUCCESS (PHYRE's area under the success
curve, weights log(k+1) − log(k)), planning time per trial with the high-fidelity / PhyPlan ratio (the paper's
Table III), and the landing points relative to the goal's footprint over the trials of one task (the paper's
Bounce figure). The provenance printed is the one the results were written with.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from phyplan.bench.results import Results, load_results
from phyplan.run.provenance import describe
from phyplan.run.results import TrialRecord
from phyplan.run.stats import auccess, mean_ci

REPORT_FILE = "report.md"
FIGURE_FORMATS = ("png", "pdf")
BOOTSTRAP_SAMPLES = 2000
POINTS_UP_TO = 30  # draw each context's value when there are at most this many


def bootstrap_ci(values: Sequence[float], *, samples: int = BOOTSTRAP_SAMPLES, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap 95% interval of the mean (seeded, so a report is reproducible); a point for n = 1."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) < 2:
        return (float(x[0]), float(x[0])) if len(x) else (math.nan, math.nan)
    means = x[np.random.default_rng(seed).integers(0, len(x), size=(samples, len(x)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95% interval of a success rate: sensible at 0/n and n/n, unlike the normal interval."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _groups(records: list[TrialRecord]) -> dict[tuple[str, str], dict[int, list[TrialRecord]]]:
    """(task, planner) -> trial number -> records (one per seed and context)."""
    out: dict[tuple[str, str], dict[int, list[TrialRecord]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        out[(r.task, r.planner)][r.trial].append(r)
    return out


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _panels(plt: Any, tasks: list[str], trials: int, xlabel: str, ylabel: str) -> tuple[Any, list[Any]]:
    """One panel per task, side by side with one shared y-axis, x = 1..trials."""
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.0), squeeze=False, sharey=True)
    for ax, task in zip(axes[0], tasks, strict=True):
        ax.set_title(task)
        ax.set_xlabel(xlabel)
        ax.set_xticks(range(1, trials + 1))
    axes[0][0].set_ylabel(ylabel)
    return fig, list(axes[0])


def _series(
    axes: list[Any], tasks: list[str], planners: list[str], groups: dict[tuple[str, str], Any]
) -> Iterator[tuple[Any, str, str, dict[int, list[TrialRecord]]]]:
    """(panel, task, planner, records by trial) for every task's panel and every planner with results there."""
    for ax, task in zip(axes, tasks, strict=True):
        for planner in planners:
            by_trial = groups.get((task, planner))
            if by_trial:
                yield ax, task, planner, by_trial


def _save(plt: Any, fig: Any, path: Path) -> None:
    """The legend below the panels, outside the data; PNG (200 dpi) and PDF beside each other."""
    handles, labels = fig.axes[0].get_legend_handles_labels()
    for ax in fig.axes[1:]:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8, frameon=False)
    rows = math.ceil(len(labels) / 5) if handles else 0
    fig.tight_layout(rect=(0, 0.08 * rows, 1, 1))
    for fmt in FIGURE_FORMATS:
        fig.savefig(path.with_suffix(f".{fmt}"), dpi=200)
    plt.close(fig)


def _goal_size(task: str) -> tuple[float, float] | None:
    """The goal's (x, y) footprint from the task file, or None if the task cannot be loaded here."""
    from phyplan.core.errors import PhyPlanError
    from phyplan.taskfile.task import load_task

    try:
        spec = load_task(task).spec
    except (PhyPlanError, OSError):
        return None
    goal = next((o for o in spec.objects if o.name == spec.goal), None)
    return tuple(goal.size) if goal is not None and hasattr(goal, "size") else None


def build(out: str | Path) -> Path:
    """Write ``out/report.md`` and its plots; return the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    results = load_results(out)
    if not results.records:
        from phyplan.core.errors import ResultsError

        raise ResultsError(f"{out}: no finished trials to report on yet")
    lines = _header(results)
    records, experiment = results.records, results.experiment
    groups = _groups(records)
    # in the experiment file's order where it names them
    order = {name: i for i, name in enumerate(experiment.get("tasks", []))}
    tasks = sorted(dict.fromkeys(r.task for r in records), key=lambda t: order.get(t, len(order)))
    order = {p.get("name") or p["id"]: i for i, p in enumerate(experiment.get("planners", []))}
    planners = sorted(dict.fromkeys(r.planner for r in records), key=lambda p: order.get(p, len(order)))
    trials = max((r.trial for r in records), default=-1) + 1
    lines += [f"- seeds: {sorted({r.seed for r in records})}; trials per context: {trials}; "
              f"planners: {', '.join(planners)}", ""]  # fmt: skip

    # regret per trial, the paper's Fig. 5
    lines += [
        "## Regret after each real trial",
        "",
        "Best-so-far regret, mean ± 95% CI over contexts (and seeds; Student t) in the table. The plot draws the mean "
        "with a bootstrap 95% interval and, for few contexts, each context's value.",
        "",
    ]
    head = ["task", "planner", "contexts", *[f"regret@{k}" for k in range(1, trials + 1)]]
    rows = []
    fig, axes = _panels(plt, tasks, trials, "real trials", "best-so-far regret")
    colours = {p: f"C{i}" for i, p in enumerate(planners)}
    offsets = {p: (i - (len(planners) - 1) / 2) * 0.08 for i, p in enumerate(planners)}
    for ax, task, planner, by_trial in _series(axes, tasks, planners, groups):
        ks = [k for k in range(trials) if by_trial.get(k)]
        values = [[r.regret for r in by_trial[k]] for k in ks]
        stats = [mean_ci(v) for v in values]
        rows.append([task, planner, str(len(by_trial[ks[0]])),
                     *[f"{m:.3f} ± {c:.3f}" for m, c in stats]])  # fmt: skip
        x = np.array(ks) + 1 + offsets[planner]
        mean = np.array([m for m, _ in stats])
        band = np.array([bootstrap_ci(v) for v in values])
        colour = colours[planner]
        ax.plot(x, mean, marker="o", ms=3.5, color=colour, label=planner)
        ax.fill_between(x, band[:, 0], band[:, 1], color=colour, alpha=0.18, lw=0)
        if max(len(v) for v in values) <= POINTS_UP_TO:
            for xi, v in zip(x, values, strict=True):
                ax.scatter(np.full(len(v), xi), v, s=6, color=colour, alpha=0.35, lw=0)
    axes[0].set_ylim(bottom=0)
    _save(plt, fig, out / "regret.png")
    lines += [*_table(head, rows), "", "![regret](regret.png) ([PDF](regret.pdf))", ""]

    # success within k attempts and AUCCESS
    lines += [
        "## Contexts solved within k attempts",
        "",
        "The fraction of contexts whose piece reached the goal in one of the first k trials (the plot's bars are "
        "Wilson 95% intervals); AUCCESS weights attempt k by log(k+1) − log(k) (PHYRE).",
        "",
    ]
    head = ["task", "planner", *[f"solved@{k}" for k in range(1, trials + 1)], "AUCCESS"]
    rows = []
    fig, axes = _panels(plt, tasks, trials, "attempts", "fraction of contexts solved")
    for ax, task, planner, by_trial in _series(axes, tasks, planners, groups):
        ks = [k for k in range(trials) if by_trial.get(k)]
        counts = [(sum(r.solved for r in by_trial[k]), len(by_trial[k])) for k in ks]
        solved = [s / n for s, n in counts]
        rows.append([task, planner, *[f"{s:.0%}" for s in solved], f"{auccess(solved):.3f}"])
        x = np.array(ks) + 1 + offsets[planner]
        interval = np.array([wilson(s, n) for s, n in counts])
        colour = colours[planner]
        ax.step(x, solved, where="post", color=colour, lw=1.2, label=planner)
        ax.errorbar(x, solved, yerr=[np.array(solved) - interval[:, 0], interval[:, 1] - np.array(solved)],
                    fmt="o", ms=3.5, color=colour, capsize=2, lw=0.8)  # fmt: skip
    axes[0].set_ylim(0, 1.02)
    _save(plt, fig, out / "solved.png")
    lines += [*_table(head, rows), "", "![solved](solved.png) ([PDF](solved.pdf))", ""]

    # planning time, the paper's Table III
    lines += ["## Planning time per trial", "", "Median seconds of planning (the planner's search) per trial.", ""]
    head = ["planner", *tasks]
    rows = []
    median = {
        key: statistics.median(r.plan_seconds for rs in by_trial.values() for r in rs)
        for key, by_trial in groups.items()
    }
    for planner in planners:
        rows.append([planner, *[f"{median[(t, planner)]:.3f}" if (t, planner) in median else "–" for t in tasks]])
    if "hifi-mcts" in planners and "phyplan" in planners:
        ratio = [
            f"{median[(t, 'hifi-mcts')] / median[(t, 'phyplan')]:.1f}×"
            if (t, "hifi-mcts") in median and (t, "phyplan") in median
            else "–"
            for t in tasks
        ]
        rows.append(["hifi-mcts / phyplan", *ratio])
    lines += [*_table(head, rows), ""]

    # landing points over trials, the paper's Bounce figure of GP adaptation
    task = "bounce" if "bounce" in tasks else tasks[0]
    planner = "phyplan" if (task, "phyplan") in groups else next(p for p in planners if (task, p) in groups)
    lines += _landings(plt, out, task, planner, groups[(task, planner)], trials)
    if results.failed:
        lines += ["## Failed episodes", ""] + [f"- `{f['key']}`: {f['error']}" for f in results.failed] + [""]
    path = out / REPORT_FILE
    path.write_text("\n".join(lines))
    return path


def _header(results: Results) -> list[str]:
    """The title, and the provenance of every session that wrote the results (not of the reader's environment)."""
    experiment = results.experiment
    lines = [f"# PhyPlan report: {experiment.get('name', results.directory.name)}", ""]
    if experiment.get("description"):
        lines += [experiment["description"].strip(), ""]
    lines += [f"Results: `{results.directory}` ({results.kind}), {len(results.records)} trials.", ""]
    for s in results.sweeps:
        lines.append(
            f"- sweep finished {s['finished_at']}: {s['episodes']} episodes ({s['skipped']} already done) on "
            f"`{s['executor']}` with {s['workers']} worker(s), {s['wall_seconds']:.0f} s, {len(s['failed'])} failed"
        )
    if not results.provenance:
        lines.append("- provenance: not recorded (results written before PhyPlan recorded it)")
    for what, prov in results.provenance:
        lines += [f"- **{what}**", *("  " + line for line in describe(prov))]
    return lines


def _landings(
    plt: Any, out: Path, task: str, planner: str, by_trial: dict[int, list[TrialRecord]], trials: int
) -> list[str]:
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    cmap = plt.get_cmap("viridis", trials)
    size = _goal_size(task)
    if size is not None:
        ax.add_patch(Rectangle((-size[0] / 2, -size[1] / 2), size[0], size[1], fill=False, ec="crimson", lw=1.2,
                               label="goal footprint"))  # fmt: skip
    for k in range(trials):
        if not by_trial.get(k):
            continue
        d = np.array([[r.landing[0] - r.goal[0], r.landing[1] - r.goal[1]] for r in by_trial[k]])
        ax.scatter(d[:, 0], d[:, 1], s=12, color=cmap(k), label=f"trial {k + 1}")
    ax.axhline(0, color="0.8", lw=0.6, zorder=0)
    ax.axvline(0, color="0.8", lw=0.6, zorder=0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("landing x − goal x (m)")
    ax.set_ylabel("landing y − goal y (m)")
    ax.set_title(f"{task}, {planner}")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1), frameon=False)
    fig.tight_layout()
    for fmt in FIGURE_FORMATS:
        fig.savefig(out / f"landings.{fmt}", dpi=200, bbox_inches="tight")
    plt.close(fig)
    dist = [statistics.median(r.distance for r in by_trial[k]) for k in range(trials) if by_trial.get(k)]
    return [
        f"## Landing points relative to the goal: {task}, {planner}",
        "",
        "Median distance to the goal by trial: "
        + ", ".join(f"{d:.3f} m" for d in dist)
        + "."
        + (" The rectangle is the goal's footprint." if size is not None else ""),
        "",
        "![landings](landings.png) ([PDF](landings.pdf))",
        "",
        "The skills' data-efficiency plot (the paper's Fig. 8) comes from `python benchmarks/skills.py`, which "
        "writes `benchmarks/skills.png`.",
        "",
    ]
