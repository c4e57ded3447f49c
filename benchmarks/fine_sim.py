"""Fine-simulator speed: per task, the median wall time of one warm pybullet rollout and rollouts per second with
1 and 2 worker processes, and the median MuJoCo rollout of the same actions, measured side by side in one run
(pb / mj: how many times faster MuJoCo is, by wall time and by CPU time; on a machine shared with other work the
CPU time is the steadier figure, as other processes' load does not count in it).

    python benchmarks/fine_sim.py [--rollouts 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from phyplan.core import make_simulator
from phyplan.taskfile.task import load_task

TASKS = ("launch", "slide", "bounce", "bridge")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=200, help="random-action rollouts per task and setting")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    serial = make_simulator("pybullet")
    pool = make_simulator("pybullet", workers=2)
    mujoco = make_simulator("mujoco")
    head = ("task", "median ms", "p90 ms", "sim s", "1 worker /s", "2 workers /s", "2w / 1w", "mujoco ms", "pb / mj",
            "pb cpu ms", "mj cpu ms", "cpu pb / mj")  # fmt: skip
    widths = (10, 8, 6, 12, 13, 8, 10, 8, 10, 10, 11)
    print(f"{head[0]:<8}", *(f"{h:>{w}}" for h, w in zip(head[1:], widths, strict=True)))
    for name in TASKS:
        task = load_task(name)
        ctx = task.context(args.seed, 0)
        actions = task.action_space.sample(np.random.default_rng(args.seed), args.rollouts)
        serial.rollout(task, ctx, actions[:5])  # warm the client
        mujoco.rollout(task, ctx, actions[:5])  # compile the scene's model
        pool.rollout(task, ctx, actions[:8])  # start and warm the workers
        times, mj_times, cpu, mj_cpu, sim_time = [], [], [], [], 0.0
        for a in actions:  # the two engines in turn, so that a change in the machine's load hits both alike
            t0, c0 = time.perf_counter(), time.process_time()
            (outcome,) = serial.rollout(task, ctx, a)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            sim_time += outcome.time
            t0, c0 = time.perf_counter(), time.process_time()
            mujoco.rollout(task, ctx, a)
            mj_times.append(time.perf_counter() - t0)
            mj_cpu.append(time.process_time() - c0)
        rate1 = len(actions) / sum(times)
        t0 = time.perf_counter()
        pool.rollout(task, ctx, actions)
        rate2 = len(actions) / (time.perf_counter() - t0)
        q = np.quantile(times, 0.9)
        print(
            f"{name:<8} {statistics.median(times) * 1e3:>10.2f} {q * 1e3:>8.2f} {sim_time / len(actions):>6.2f} "
            f"{rate1:>12.0f} {rate2:>13.0f} {rate2 / rate1:>8.2f} {statistics.median(mj_times) * 1e3:>10.2f} "
            f"{statistics.median(times) / statistics.median(mj_times):>8.2f} {sum(cpu) / len(cpu) * 1e3:>10.2f} "
            f"{sum(mj_cpu) / len(mj_cpu) * 1e3:>10.2f} {sum(cpu) / sum(mj_cpu):>11.2f}"
        )
    serial.close()
    pool.close()
    mujoco.close()


if __name__ == "__main__":
    main()
