"""The skill chain's fidelity on the built-in tasks: coarse-vs-fine landing error of N random actions per task, each
in its own context (true latents). It imports only ``load_task`` and ``make_simulator``, so the same file measures an
older checkout too (``PYTHONPATH=/path/to/old python benchmarks/chain_fidelity.py``) for a before/after comparison.

    python benchmarks/chain_fidelity.py [--actions 60] [--seed 0] [--tasks launch slide bounce bridge]
"""

from __future__ import annotations

import argparse

import numpy as np
from phyplan.taskfile.task import load_task

import phyplan
from phyplan.core import make_simulator


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--actions", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=["launch", "slide", "bounce", "bridge"])
    args = ap.parse_args()
    coarse, fine = make_simulator("skills"), make_simulator("pybullet")
    print(f"code: {phyplan.__file__}; {args.actions} random actions per task, seed {args.seed}")
    print(f"{'task':<8} {'median cm':>9} {'p90 cm':>7} {'max cm':>7}")
    for name in args.tasks:
        task = load_task(name)
        rng = np.random.default_rng([args.seed, 0xF1DE])
        errors = []
        for i in range(args.actions):
            context = task.context(args.seed, i)
            a = task.action_space.sample(rng, 1)
            c, f = coarse.landings(task, context, a)[0], fine.landings(task, context, a)[0]
            errors.append(float(np.hypot(*(c[:2] - f[:2]))))
        e = 100 * np.array(errors)
        print(f"{name:<8} {np.median(e):>9.1f} {np.percentile(e, 90):>7.1f} {e.max():>7.1f}")
    fine.close()


if __name__ == "__main__":
    main()
