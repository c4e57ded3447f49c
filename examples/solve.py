"""Plan on a task from Python: run PhyPlan and the random baseline on the same seeded contexts and compare.

    python examples/solve.py [--contexts N] [--trials T]
"""

import argparse

import phyplan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="launch")
    ap.add_argument("--contexts", type=int, default=3)
    ap.add_argument("--trials", type=int, default=3)
    args = ap.parse_args()
    for planner in ("phyplan", "random"):
        table = phyplan.solve(args.task, planner=planner, contexts=args.contexts, trials=args.trials, seed=0)
        last = [r for r in table if r["trial"] == args.trials - 1]
        solved = sum(r["solved"] for r in last) / len(last)
        regret = sum(r["regret"] for r in last) / len(last)
        print(f"{planner:<8} {len(table)} trials; after trial {args.trials}: mean regret {regret:.3f}, "
              f"solved {solved:.0%}")  # fmt: skip


if __name__ == "__main__":
    main()
