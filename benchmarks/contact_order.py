"""What the order pybullet solves contacts in does to a landing: per task, random actions set directly, each run with
the engine's contact model (``engine.CONTACT_ENGINE``: contacts in a fixed order, ``deterministicOverlappingPairs``)
and again with the broadphase's own order, and how far apart the two landings are (cm); then how far a scene reused
across calls (``Engine.landing``, a planner's fine rollouts) lands from a fresh build, both orders, the reused scene's
calls in reverse order.

    python benchmarks/contact_order.py [--actions 100] [--seed 5] [--tasks launch slide ...]
"""

from __future__ import annotations

import argparse

import numpy as np

import phyplan.plugins.simulators.pybullet.engine as engine
from phyplan.core.task import Task
from phyplan.core.types import Context
from phyplan.taskfile.task import load_task

TASKS = ("launch", "slide", "bounce", "bridge")


def landings(
    task: Task, contexts: list[Context], actions: list[np.ndarray], order: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fresh builds, and a reused scene called in reverse order (per action, the first context's latents)."""
    saved = dict(engine.CONTACT_ENGINE)
    engine.CONTACT_ENGINE["deterministicOverlappingPairs"] = order
    fresh, reused = engine.Engine(), engine.Engine()
    try:
        built = np.array([fresh.rollout(task, c, a).landing for c, a in zip(contexts, actions, strict=True)])
        again = np.array([reused.landing(task, contexts[0], a).landing for a in actions[::-1]])[::-1]
        first = np.array([fresh.rollout(task, contexts[0], a).landing for a in actions])
    finally:
        fresh.close()
        reused.close()
        engine.CONTACT_ENGINE.clear()
        engine.CONTACT_ENGINE.update(saved)
    return built, np.hypot(*(again - first)[:, :2].T)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=100)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    args = ap.parse_args()
    print("task     | fixed vs own order, cm: moved / median / p90 / max | reused vs fresh, cm max: fixed / own order")
    for name in args.tasks:
        task = load_task(name)
        rng = np.random.default_rng(args.seed)
        contexts = [task.context(args.seed, c) for c in range(args.actions)]
        actions = [task.action_space.sample(rng) for _ in range(args.actions)]
        fixed, reuse_fixed = landings(task, contexts, actions, 1)
        own, reuse_own = landings(task, contexts, actions, 0)
        d = np.hypot(*(fixed - own)[:, :2].T) * 100
        print(
            f"{name:<8} | {int((d > 0).sum())} of {len(d)} / {np.median(d):.4f} / {np.quantile(d, 0.9):.4f} / "
            f"{d.max():.3f} | {reuse_fixed.max() * 100:.1e} / {reuse_own.max() * 100:.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
