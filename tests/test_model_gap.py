"""Where the coarse model was made to follow the fine simulator (issue 14): the goal's walls, the Bridge puck."""

from __future__ import annotations

import math

import numpy as np
import pytest
from phyplan.taskfile.task import load_task

from phyplan.compose.world import World
from phyplan.core import make_simulator


def test_a_piece_touches_the_goal_walls_as_in_the_fine_simulator():
    task = load_task("launch")
    context = task.context(0, 0)
    world = World(task, context, task.action_space.sample(np.random.default_rng(0), 1))
    goal, r = task.spec.object("goal"), 0.02
    g = np.array(context.goal[:2])
    base = world.bodies["goal"].position[0, 2]
    h = goal.size[1] / 2

    def height(dy: float) -> float:
        return float(world.contact_height("goal", (g + np.array([0.0, dy]))[None, None, :], np.array([0]), r)[0, 0])

    assert height(0.0) == pytest.approx(base + goal.thickness + r)  # the plate
    top = base + goal.thickness + goal.wall_height
    assert height(h - 0.004) == pytest.approx(top + r)  # on a wall
    assert height(h + r / 2) == pytest.approx(top + math.sqrt(r * r - r * r / 4))  # its outer edge
    assert height(h - 0.01 - r / 2) == pytest.approx(top + math.sqrt(r * r - r * r / 4))  # its inner edge
    assert math.isnan(height(h + 1.5 * r))  # beyond reach


def test_the_bridge_puck_slides_off_the_strike_and_the_model_follows_it():
    task = load_task("bridge")
    fine, coarse = make_simulator("pybullet"), make_simulator("skills")
    hops, errors = [], []
    for i in range(8):
        context = task.context(0, i)
        action = task.action_space.sample(np.random.default_rng(i), 1)[0]
        outcome = fine.rollout(task, context, action)[0]
        z = outcome.piece.positions[:, 2]
        on = z > z[0] - 3e-3
        hops.append((z[on] - z[0]).max())
        errors.append(np.hypot(*(coarse.landings(task, context, action)[0, :2] - np.array(outcome.landing[:2]))))
    assert max(hops) < 3e-3, "the struck puck stays on the table instead of hopping"
    assert np.median(errors) < 0.06
