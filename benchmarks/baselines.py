"""Baselines: random, DQN, PPO (with and without GP adaptation) and the LLM planner (offline stub) on the same
seeded contexts, then what each learned baseline cost to train.

The contexts (seed 0) are held out: the DQN's and PPO's training contexts come from another seed.

    python benchmarks/baselines.py [--contexts 50] [--trials 5] [--tasks launch slide ...]
"""

from __future__ import annotations

import argparse
import json

from planning import compare

from phyplan.core.weights import meta_path
from phyplan.plugins.planners import dqn, ppo

PLANNERS = ("random", "dqn", "dqn-noadapt", "ppo", "ppo-noadapt", "llm")


def training_costs(tasks: list[str]) -> None:
    """The shipped weights' own record of their training: fine-simulator rollouts and seconds."""
    print("\nmodel | task | rollouts | train s | data | weights KB")
    for module, name in ((dqn, "dqn"), (ppo, "ppo")):
        for task in tasks:
            path = module.weights_path(task)
            meta = json.loads(meta_path(path).read_text())
            if name == "dqn":
                data = f"{meta['contexts']} contexts × {meta['actions_per_context']} actions"
            else:
                data = f"{meta['rollouts']} env steps"
            print(
                f"{name} | {task} | {meta['rollouts']} | {meta['seconds']:.0f} | {data} | {path.stat().st_size // 1024}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contexts", type=int, default=50)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=["launch", "slide", "bounce", "bridge"])
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS))
    args = ap.parse_args()
    compare(args.tasks, args.planners, contexts=args.contexts, trials=args.trials, seed=args.seed)
    training_costs(args.tasks)


if __name__ == "__main__":
    main()
