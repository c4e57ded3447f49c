"""Robot execution against directly set actions: per task, the median wall time of one robot-executed trial and
of one directly set trial (and their ratio), how far apart their landing points are, and how close the arms
came to the scene, over many contexts.

Each context gets one random action; the same action is run both ways. "arm s" is the simulated time the arms
take before the release; "max pen mm" is the deepest penetration of an arm link or a carried tool into anything
over all of the task's trials, "min clr mm" the smallest clearance (measured up to 50 mm); "re-planned" counts
the trials in which a blocked motion went round an obstacle; "failed" counts the trials the arms could not carry out
(no collision-free path: the outcome says so, the piece stays where it started, and the trial is left out of the
other columns); "max |realised - commanded|" is the largest gap between an action value as the arms
realised it and as it was commanded, in the parameter's unit. Both simulators solve contacts in the same fixed
order (the pybullet engine's contact model), so the gap is what the arms moved the landing.

    python benchmarks/robot.py [--contexts 20] [--seed 0] [--tasks launch slide ...]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from phyplan.core import make_simulator
from phyplan.taskfile.task import load_task

TASKS = ("launch", "slide", "bounce", "bridge")
HEAD = (
    "task", "robot ms", "direct ms", "ratio", "arm s", "median cm", "worst cm", "max pen mm", "min clr mm",
    "re-planned", "failed", "max |realised - commanded|",
)  # fmt: skip
WIDTHS = (8, 9, 10, 6, 6, 10, 9, 11, 11, 11, 8, 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=20, help="contexts per task (one action each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    args = ap.parse_args()

    direct = make_simulator("pybullet")
    robot = make_simulator("pybullet-robot")
    print(" ".join(f"{h:>{w}}" if w else h for h, w in zip(HEAD, WIDTHS, strict=True)))
    for name in args.tasks:
        task = load_task(name)
        rng = np.random.default_rng(args.seed)
        first = task.context(args.seed, 0)
        robot.rollout(task, first, task.action_space.sample(rng))  # build the arms' world, warm both clients
        direct.rollout(task, first, task.action_space.sample(rng))
        t_robot, t_direct, gaps, arm_time, pens, clears = [], [], [], [], [], []
        realised_gap, replanned, failed = np.zeros(task.action_space.dim), 0, 0
        for c in range(args.contexts):
            context = task.context(args.seed, c)
            action = task.action_space.sample(rng)
            t0 = time.perf_counter()
            (by_arm,) = robot.rollout(task, context, action)
            t1 = time.perf_counter()
            if getattr(by_arm.execution, "failure", ""):
                failed += 1
                continue
            (set_directly,) = direct.rollout(task, context, action)
            t2 = time.perf_counter()
            t_robot.append(t1 - t0)
            t_direct.append(t2 - t1)
            gaps.append(float(np.hypot(*np.subtract(by_arm.landing, set_directly.landing)[:2])))
            done = by_arm.execution
            arm_time.append(done.release_time)
            pens.append(done.max_penetration_m)
            clears.append(done.min_clearance_m)
            replanned += bool(done.replanned)
            realised_gap = np.maximum(realised_gap, np.abs(by_arm.realised - action))
        if not gaps:
            print(f"{name:>8} every trial failed (no path)")
            continue
        realised = ", ".join(f"{p.name} {g:.1e}" for p, g in zip(task.action_space.params, realised_gap, strict=True))
        rm, dm = statistics.median(t_robot), statistics.median(t_direct)
        row = (
            name, f"{rm * 1e3:.1f}", f"{dm * 1e3:.2f}", f"{rm / dm:.0f}", f"{statistics.median(arm_time):.2f}",
            f"{statistics.median(gaps) * 100:.3f}", f"{max(gaps) * 100:.3f}", f"{max(pens) * 1e3:.2f}",
            f"{min(clears) * 1e3:.1f}", str(replanned), str(failed), realised,
        )  # fmt: skip
        print(" ".join(f"{v:>{w}}" if w else v for v, w in zip(row, WIDTHS, strict=True)), flush=True)
    robot.close()
    direct.close()


if __name__ == "__main__":
    main()
