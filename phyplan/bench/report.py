"""``phyplan report DIR``: a Markdown report and PNG plots from a sweep's results alone.

Regret after each real trial per task (mean and 95% CI band, one line per planner: the paper's Fig. 5), the
fraction of contexts solved within k attempts, AUCCESS (PHYRE's area under the success curve, weights
log(k+1) − log(k)), planning time per trial with the high-fidelity / PhyPlan ratio (the paper's Table III), and
the landing points relative to the goal over the trials of one task (the paper's Bounce figure).
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import subprocess
from collections import defaultdict
from collections.abc import Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from phyplan.bench.sweep import EXPERIMENT_FILE, SWEEPS_FILE, load_records
from phyplan.core.stats import mean_ci
from phyplan.core.types import TrialRecord

REPORT_FILE = "report.md"
PACKAGES = ("phyplan", "torch", "pybullet", "gpytorch", "numpy", "rerun-sdk", "stable-baselines3", "ray")


def auccess(solved_within: Sequence[float]) -> float:
    """PHYRE's AUCCESS: Σ_k w_k s_k / Σ_k w_k over attempts k = 1..T, w_k = log(k+1) − log(k)."""
    weights = [math.log(k + 1) - math.log(k) for k in range(1, len(solved_within) + 1)]
    return sum(w * s for w, s in zip(weights, solved_within, strict=True)) / sum(weights)


def _groups(records: list[TrialRecord]) -> dict[tuple[str, str], dict[int, list[TrialRecord]]]:
    """(task, planner) -> trial number -> records (one per seed and context)."""
    out: dict[tuple[str, str], dict[int, list[TrialRecord]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        out[(r.task, r.planner)][r.trial].append(r)
    return out


def _commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    if head.returncode != 0:
        return "unknown (not a git checkout)"
    return head.stdout.strip() + (" (with local changes)" if dirty.stdout.strip() else "")


def _versions() -> str:
    found = []
    for name in PACKAGES:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(found)


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _panels(plt: Any, tasks: list[str], trials: int, xlabel: str, ylabel: str) -> tuple[Any, list[Any]]:
    """One panel per task, side by side, x = 1..trials."""
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.6), squeeze=False)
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


def _save(plt: Any, fig: Any, axes: list[Any], path: Path) -> None:
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def build(out: str | Path) -> Path:
    """Write ``out/report.md`` and its plots; return the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    records, failed = load_records(out)
    experiment = json.loads((out / EXPERIMENT_FILE).read_text()) if (out / EXPERIMENT_FILE).exists() else {}
    sweeps = (
        [json.loads(x) for x in (out / SWEEPS_FILE).read_text().splitlines()] if (out / SWEEPS_FILE).exists() else []
    )
    groups = _groups(records)
    # in the experiment file's order where it names them
    order = {name: i for i, name in enumerate(experiment.get("tasks", []))}
    tasks = sorted(dict.fromkeys(r.task for r in records), key=lambda t: order.get(t, len(order)))
    order = {p.get("name") or p["id"]: i for i, p in enumerate(experiment.get("planners", []))}
    planners = sorted(dict.fromkeys(r.planner for r in records), key=lambda p: order.get(p, len(order)))
    trials = max((r.trial for r in records), default=-1) + 1

    lines = [f"# PhyPlan report: {experiment.get('name', out.name)}", ""]
    if experiment.get("description"):
        lines += [experiment["description"].strip(), ""]
    seeds = sorted({r.seed for r in records})
    lines += [
        f"- commit: {_commit()}",
        f"- packages: {_versions()}",
        f"- machine: {platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPU cores",
        f"- seeds: {seeds}; trials per context: {trials}; planners: {', '.join(planners)}",
    ]
    for s in sweeps:
        lines.append(
            f"- sweep finished {s['finished_at']}: {s['episodes']} episodes ({s['skipped']} already done) on "
            f"`{s['executor']}` with {s['workers']} worker(s), {s['wall_seconds']:.0f} s, {len(s['failed'])} failed"
        )
    lines.append("")

    # regret per trial, the paper's Fig. 5
    lines += ["## Regret after each real trial", "", "Mean ± 95% CI over contexts (and seeds); best-so-far regret.", ""]
    head = ["task", "planner", "contexts", *[f"regret@{k}" for k in range(1, trials + 1)]]
    rows = []
    fig, axes = _panels(plt, tasks, trials, "real trials", "regret (mean, 95% CI)")
    for ax, task, planner, by_trial in _series(axes, tasks, planners, groups):
        stats = [mean_ci([r.regret for r in by_trial[k]]) for k in range(trials)]
        rows.append([task, planner, str(len(by_trial[0])), *[f"{m:.3f} ± {c:.3f}" for m, c in stats]])
        ks = np.arange(1, trials + 1)
        mean = np.array([m for m, _ in stats])
        ci = np.array([c for _, c in stats])
        ax.plot(ks, mean, marker="o", label=planner)
        ax.fill_between(ks, mean - ci, mean + ci, alpha=0.2)
    for ax in axes:
        ax.set_ylim(bottom=0)
    _save(plt, fig, axes, out / "regret.png")
    lines += [*_table(head, rows), "", "![regret](regret.png)", ""]

    # success within k attempts and AUCCESS
    lines += [
        "## Contexts solved within k attempts",
        "",
        "The fraction of contexts whose piece reached the goal in one of the first k trials; AUCCESS weights "
        "attempt k by log(k+1) − log(k) (PHYRE).",
        "",
    ]
    head = ["task", "planner", *[f"solved@{k}" for k in range(1, trials + 1)], "AUCCESS"]
    rows = []
    fig, axes = _panels(plt, tasks, trials, "attempts", "fraction of contexts solved")
    for ax, task, planner, by_trial in _series(axes, tasks, planners, groups):
        solved = [statistics.mean(r.solved for r in by_trial[k]) for k in range(trials)]
        rows.append([task, planner, *[f"{s:.0%}" for s in solved], f"{auccess(solved):.3f}"])
        ax.step(range(1, trials + 1), solved, where="post", marker="o", label=planner)
    for ax in axes:
        ax.set_ylim(0, 1.02)
    _save(plt, fig, axes, out / "solved.png")
    lines += [*_table(head, rows), "", "![solved](solved.png)", ""]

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
    planner = "phyplan" if (task, "phyplan") in groups else planners[0]
    by_trial = groups[(task, planner)]
    fig, ax = plt.subplots(figsize=(4.6, 4.2))
    cmap = plt.get_cmap("viridis", trials)
    for k in range(trials):
        d = np.array([[r.landing[0] - r.goal[0], r.landing[1] - r.goal[1]] for r in by_trial[k]])
        ax.scatter(d[:, 0], d[:, 1], s=12, color=cmap(k), label=f"trial {k + 1}")
    ax.axhline(0, color="0.7", lw=0.8)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("landing x − goal x (m)")
    ax.set_ylabel("landing y − goal y (m)")
    ax.set_title(f"{task}, {planner}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "landings.png", dpi=110)
    plt.close(fig)
    dist = [statistics.median(r.distance for r in by_trial[k]) for k in range(trials)]
    lines += [
        f"## Landing points relative to the goal: {task}, {planner}",
        "",
        "Median distance to the goal by trial: " + ", ".join(f"{d:.3f} m" for d in dist) + ".",
        "",
        "![landings](landings.png)",
        "",
        "The skills' data-efficiency plot (the paper's Fig. 8) comes from `python benchmarks/skills.py`, which "
        "writes `benchmarks/skills.png`.",
        "",
    ]
    if failed:
        lines += ["## Failed episodes", ""] + [f"- `{f['key']}`: {f['error']}" for f in failed] + [""]
    path = out / REPORT_FILE
    path.write_text("\n".join(lines))
    return path
