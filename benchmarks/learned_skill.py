"""The learned-skill example (examples/phyplan-learned-skill): how long its skill takes to train, and how well its
task plans with it, against random, on the same seeded contexts.

The example is installed into a temporary folder as pip would; ``phyplan skills train --skill roll --out DIR`` is
timed end to end (a fresh process: data generation, both shipped variants, validation; wall and CPU seconds);
then ``roll_off`` is run with PhyPlan (planning with the weights just trained, found through
PHYPLAN_SKILL_WEIGHTS) and with random, and the table gives regret after each trial (mean ± 95% CI over the
contexts) and the fraction solved.

    python benchmarks/learned_skill.py [--contexts 20] [--trials 5] [--seed 0] [--shipped]

``--shipped`` plans with the example's shipped weights instead of training first.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "phyplan-learned-skill"
TASK, SKILL = "roll_off", "roll"


def _child_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes so far: on a shared machine, the wall time
    also counts the others' work."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def phyplan(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, "-m", "phyplan", *args], env=env, capture_output=True, text=True)
    if result.returncode:
        raise SystemExit(f"phyplan {' '.join(args)} failed:\n{result.stderr}")
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=20)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--shipped", action="store_true", help="plan with the shipped weights; do not train")
    args = ap.parse_args()

    from phyplan.run.results import read_results
    from phyplan.run.stats import summarize

    with tempfile.TemporaryDirectory() as tmp:
        site, weights = Path(tmp) / "site", Path(tmp) / "weights"
        pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation"]
        subprocess.run([*pip, "--target", str(site), str(EXAMPLE)], check=True, capture_output=True)
        path = os.pathsep.join(p for p in (str(site), str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
        env = {**os.environ, "PYTHONPATH": path}
        if not args.shipped:
            started, cpu = time.perf_counter(), _child_cpu()
            out = phyplan(env, "skills", "train", "--skill", SKILL, "--out", str(weights), "--seed", str(args.seed))
            seconds, cpu = time.perf_counter() - started, _child_cpu() - cpu
            print(f"`phyplan skills train --skill {SKILL}`: {seconds:.1f} s wall, {cpu:.1f} s CPU (target <= 60 s)")
            print("\n".join("  " + line for line in out.stdout.splitlines()))
            env["PHYPLAN_SKILL_WEIGHTS"] = str(weights)
        rows = {}
        for planner in ("phyplan", "random"):
            out_dir = Path(tmp) / planner
            phyplan(env, "run", TASK, "--planner", planner, "--contexts", str(args.contexts), "--trials",
                    str(args.trials), "--seed", str(args.seed), "--out", str(out_dir), "--no-log")  # fmt: skip
            rows[planner] = summarize(read_results(out_dir))
    weights_used = "shipped weights" if args.shipped else "weights just trained"
    print(f"\n{TASK} ({weights_used}), {args.contexts} contexts, seed {args.seed}: regret (mean ± 95% CI), solved")
    print(f"{'trial':>5}  {'phyplan':>24}  {'random':>24}  {'random / phyplan':>16}")
    for a, b in zip(rows["phyplan"], rows["random"], strict=True):
        ratio = b.regret_mean / a.regret_mean if a.regret_mean > 0 else float("inf")
        print(
            f"{a.trial + 1:>5}  {a.regret_mean:>7.3f} ± {a.regret_ci:5.3f} {a.success_rate:>6.0%}    "
            f"{b.regret_mean:>7.3f} ± {b.regret_ci:5.3f} {b.success_rate:>6.0%}  {ratio:>16.1f}"
        )


if __name__ == "__main__":
    main()
