"""Where the piece can fly: no arm's base may stand there.

An arm's base and shoulder (``panda_link0`` and ``panda_link1``) do not move out of the way: an arm can fold
itself away from the piece, its base cannot. :func:`check_bases` runs the task's piece, with actions set directly
(the ``pybullet`` simulator, no arms), over actions spread across the whole action space (its corners and a
Halton sequence) and contexts, and raises a :class:`TaskFileError` naming the robot, the action and how close
the piece came when one of them passes within ``SWEEP_MARGIN`` of a base. It is a sampled check: it cannot
prove that no action between the samples reaches a base, so the samples are dense enough to find a base that
a direction of the piece's flight points at (64 directions over a full turn of a yaw).
"""

from __future__ import annotations

import itertools

import numpy as np
import pybullet as pb

from phyplan.core.errors import TaskFileError
from phyplan.core.task import Task
from phyplan.plugins.simulators.pybullet.engine import Engine
from phyplan.plugins.simulators.pybullet.robot.arm import Arm

SWEEP_SAMPLES = 64  # Halton actions, besides the action space's corners
SWEEP_CONTEXTS = 4  # the contexts (seed 0) the samples take turns in
SWEEP_MARGIN = 0.02  # m: the piece keeps this far from every base and shoulder
BASE_LINKS = (-1, 0)  # panda_link0 and panda_link1: the parts that stay put whatever the arm does
NEAR = 0.6  # m: a piece farther than this from a base cannot touch its base or shoulder links


def _halton(n: int, dim: int) -> np.ndarray:
    """The first ``n`` points (from the second) of the Halton sequence in ``[0, 1]^dim``."""
    primes = [p for p in range(2, 200) if all(p % d for d in range(2, p))][:dim]
    assert len(primes) == dim, f"a Halton sequence here has at most {len(primes)} dimensions"
    out = np.empty((n, dim))
    for j, p in enumerate(primes):
        for i in range(n):
            f, r, k = 1.0, 0.0, i + 1
            while k:
                f /= p
                r += f * (k % p)
                k //= p
            out[i, j] = r
    return out


def sweep_actions(task: Task, n: int = SWEEP_SAMPLES) -> np.ndarray:
    """Actions spread over ``task``'s action space: its corners, then ``n`` Halton points."""
    space = task.action_space
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=space.dim)))
    return space.denormalise(np.vstack([corners, _halton(n, space.dim)]))


def _piece_paths(task: Task) -> tuple[list[tuple[np.ndarray, np.ndarray]], float]:
    """The piece's positions to its landing for each of :func:`sweep_actions` (set directly, no arms), and the
    radius of a sphere round the piece."""
    spec, out, reach = task.spec, [], 0.0
    engine = Engine()
    try:
        for i, action in enumerate(sweep_actions(task)):
            placed, bodies = engine.build_scene(task, task.context(0, i % SWEEP_CONTEXTS), action)
            piece = bodies[spec.piece]
            assert piece is not None  # the piece always has a body
            lo, hi = pb.getAABB(piece, -1, physicsClientId=engine.cid)
            reach = max(reach, float(np.linalg.norm(np.subtract(hi, lo))) / 2)
            out.append((action, engine.simulate(task, placed, bodies).piece.positions))
    finally:
        engine.close()
    return out, reach


def check_bases(task: Task, arms: list[Arm]) -> None:
    """Raise a :class:`TaskFileError` if the piece, over actions spread across the action space, passes within
    ``SWEEP_MARGIN`` of an arm's base or shoulder (measured on the arms' planning twins, as they stand)."""
    paths, reach = _piece_paths(task)
    problems = []
    for k, arm in enumerate(arms):
        cid = arm.plan_cid
        probe = pb.createMultiBody(
            0, pb.createCollisionShape(pb.GEOM_SPHERE, radius=reach, physicsClientId=cid), physicsClientId=cid
        )
        worst: tuple[float, np.ndarray] | None = None
        try:
            base = np.array(arm.base_position)
            for action, path in paths:
                near = path[np.linalg.norm(path - base, axis=1) < NEAR]  # the rest cannot touch links 0 and 1
                for point in near:
                    pb.resetBasePositionAndOrientation(probe, point.tolist(), (0, 0, 0, 1), physicsClientId=cid)
                    for link in BASE_LINKS:
                        for hit in pb.getClosestPoints(probe, arm.twin, SWEEP_MARGIN, -1, link, physicsClientId=cid):
                            if worst is None or hit[8] < worst[0]:
                                worst = (float(hit[8]), action)
        finally:
            pb.removeBody(probe, physicsClientId=cid)
        if worst is not None:
            gap, action = worst
            values = ", ".join(f"{n}={v:.3f}" for n, v in zip(task.action_space.names, action, strict=True))
            problems.append(
                (
                    f"robots[{k}].position",
                    f"robot {arm.name!r} stands where the piece {task.spec.piece!r} flies: at {values} (set "
                    f"directly) it comes within {gap * 1e3:.1f} mm of the arm's base or shoulder (it must keep "
                    f"{SWEEP_MARGIN * 1e3:.0f} mm); place the base outside the region the piece reaches over the "
                    "action space, or hang it above the piece's path (mount: ceiling)",
                )
            )
    if problems:
        raise TaskFileError(task.source, problems)
