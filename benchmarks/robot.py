"""Robot execution against directly set actions: per task, the median wall time of one robot-executed trial and
of one directly set trial (and their ratio), and how far apart their landing points are over many contexts.

Each context gets one random action; the same action is run both ways. "arm s" is the simulated time the arms
take before the release; "max |realised - commanded|" is the largest gap between an action value as the arms
realised it and as it was commanded, over the contexts, in the parameter's unit.

    python benchmarks/robot.py [--contexts 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from phyplan.core import load_task, make_simulator

TASKS = ("launch", "slide", "bounce", "bridge")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=20, help="contexts per task (one action each)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    direct = make_simulator("pybullet")
    robot = make_simulator("pybullet-robot")
    head = ("task", "robot ms", "direct ms", "ratio", "arm s", "median cm", "worst cm", "max |realised - commanded|")
    print(f"{head[0]:<8}", *(f"{h:>{w}}" for h, w in zip(head[1:], (9, 10, 7, 6, 10, 9, 28), strict=True)))
    for name in TASKS:
        task = load_task(name)
        rng = np.random.default_rng(args.seed)
        first = task.context(args.seed, 0)
        robot.rollout(task, first, task.action_space.sample(rng))  # build the arms' world, warm both clients
        direct.rollout(task, first, task.action_space.sample(rng))
        t_robot, t_direct, gaps, arm_time, realised_gap = [], [], [], [], np.zeros(task.action_space.dim)
        for c in range(args.contexts):
            context = task.context(args.seed, c)
            action = task.action_space.sample(rng)
            t0 = time.perf_counter()
            (by_arm,) = robot.rollout(task, context, action)
            t1 = time.perf_counter()
            (set_directly,) = direct.rollout(task, context, action)
            t2 = time.perf_counter()
            t_robot.append(t1 - t0)
            t_direct.append(t2 - t1)
            gaps.append(float(np.hypot(*np.subtract(by_arm.landing, set_directly.landing)[:2])))
            arm_time.append(by_arm.execution.release_time)
            realised_gap = np.maximum(realised_gap, np.abs(by_arm.realised - action))
        realised = ", ".join(f"{p.name} {g:.1e}" for p, g in zip(task.action_space.params, realised_gap, strict=True))
        rm, dm = statistics.median(t_robot), statistics.median(t_direct)
        print(
            f"{name:<8} {rm * 1e3:>9.1f} {dm * 1e3:>10.2f} {rm / dm:>7.0f} {statistics.median(arm_time):>6.2f} "
            f"{statistics.median(gaps) * 100:>10.3f} {max(gaps) * 100:>9.3f} {realised:>28}"
        )
    robot.close()
    direct.close()


if __name__ == "__main__":
    main()
