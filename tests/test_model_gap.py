"""Where the coarse model was made to follow the fine simulator (issue 14): the goal's walls, the Bridge puck."""

from __future__ import annotations

import math

import numpy as np
import pytest

from phyplan.compose.world import World
from phyplan.core import make_simulator
from phyplan.taskfile.task import load_task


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
    # 1.7 cm; 3.8 cm when the model let the level puck fall once its centre passed an edge (World.overhang)
    assert np.median(errors) < 0.025


def _strike_ratios(task_id: str, thetas: np.ndarray) -> np.ndarray:
    """The piece's speed just after the strike over the bob's just before it, per release angle (phi = 0.3)."""
    from phyplan.plugins.simulators.pybullet.engine import Engine

    task, engine, ratios = load_task(task_id), Engine(), []
    try:
        for theta in thetas:
            outcome = engine.rollout(task, task.context(0, 0), np.array([0.3, theta, 0.3][: task.action_space.dim]))
            v = np.linalg.norm(outcome.piece.velocities[:, :2], axis=1)
            k = int(np.nonzero(v > 1e-3)[0][0])
            ratios.append(v[k : k + 3].max() / np.linalg.norm(outcome.tracks["pendulum"].velocities[k - 1]))
    finally:
        engine.close()
    return np.array(ratios)


def test_a_strike_does_not_depend_on_the_phase_of_the_time_step(monkeypatch):
    from phyplan.plugins.simulators.pybullet import engine

    thetas = np.linspace(0.45, 1.45, 12)  # the contact begins at every phase of the 1/240 s step
    launch = _strike_ratios("launch", thetas)
    assert launch.min() > 1.995 and launch.max() < 2.008  # the ideal elastic strike of a light ball: 2.000
    slide = _strike_ratios("slide", thetas)
    assert slide.max() - slide.min() < 0.01
    monkeypatch.setattr(engine, "CONTACT_ENGINE", {})  # pybullet's own contact settings: the phase shows
    monkeypatch.setattr(engine, "CONTACT_BODY", {})
    assert np.ptp(_strike_ratios("launch", thetas)) > 0.05


def _bounce_energy_ratios(heights: np.ndarray) -> np.ndarray:
    """sqrt(v² + 2gz) a step after the ball leaves the wedge over a step before it arrives, per release height."""
    from phyplan.plugins.simulators.pybullet.engine import Engine

    task, engine, ratios = load_task("bounce"), Engine(), []
    try:
        for height in heights:
            track = engine.rollout(task, task.context(0, 0), np.array([0.3, height])).piece
            v, z = track.velocities, track.positions[:, 2]
            k = int(np.nonzero(np.diff(v[:, 2]) > 0.5)[0][0])
            energy = [np.sqrt(v[j] @ v[j] + 2 * 9.8 * z[j]) for j in (k - 1, k + 3)]
            ratios.append(energy[1] / energy[0])
    finally:
        engine.close()
    return np.array(ratios)


def test_a_bounce_off_a_frictionless_elastic_wedge_does_not_depend_on_the_phase(monkeypatch):
    from phyplan.plugins.simulators.pybullet import engine

    heights = np.linspace(0.5, 1.5, 12)
    ratios = _bounce_energy_ratios(heights)
    assert ratios.max() < 1.01 and np.ptp(ratios) < 0.004  # within 1% of elastic, whatever the phase
    monkeypatch.setattr(engine, "CONTACT_ENGINE", {})
    monkeypatch.setattr(engine, "CONTACT_BODY", {})
    assert np.ptp(_bounce_energy_ratios(heights)) > 0.02


def test_the_pendulum_track_is_read_at_the_step_it_belongs_to():
    import pybullet as pb

    from phyplan.plugins.simulators.pybullet.engine import BUILDERS, Engine

    task, engine = load_task("slide"), Engine()
    try:
        placed, bodies = engine.build_scene(task, task.context(0, 0), np.array([0.3, 1.0]))
        spec, body = placed["pendulum"], bodies["pendulum"]
        for _ in range(30):
            pb.stepSimulation(physicsClientId=engine.cid)
        angle, spin = pb.getJointState(body, 0, physicsClientId=engine.cid)[:2]
        position, velocity = BUILDERS["pendulum"].track(engine.cid, body)
    finally:
        engine.close()
    pivot, length = np.array(spec.position), spec.spec.length
    assert np.linalg.norm(np.array(position) - pivot) == pytest.approx(length, abs=1e-6)
    assert np.linalg.norm(velocity) == pytest.approx(abs(spin) * length, rel=1e-4)
    assert spec.spec.swing_angle(spec.position, spec.yaw, np.array(position)) == pytest.approx(angle, abs=1e-6)
