"""Physics checks of the fine simulators (pybullet and MuJoCo, the same tolerances) against closed forms, and their
determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from phyplan.core import LandingEvent, make_simulator, make_skill
from phyplan.taskfile.task import load_task

from .conftest import write_task

G = 9.8
#: the fine simulators every physics check runs on, with the options of a second instance for the determinism check
FINE = {"pybullet": {"workers": 2}, "mujoco": {}}


@pytest.fixture(scope="module", params=list(FINE))
def fine(request):
    with make_simulator(request.param) as simulator:
        yield simulator


@pytest.mark.parametrize("theta", [math.pi / 12, math.pi / 4, math.pi / 3, math.pi / 2])
def test_bob_speed_at_the_bottom(tasks, fine, theta):
    task = tasks["launch"]
    outcome = fine.rollout(task, task.context(0, 0), [0.3, theta])[0]
    bob = outcome.tracks["pendulum"]
    bottom = int(np.argmin(bob.positions[:, 2]))
    assert 0 < bottom < len(bob.times) - 1, "the bob reached its lowest point during the rollout"
    speed = float(np.linalg.norm(bob.velocities[bottom]))
    length = task.spec.object("pendulum").length
    expected = math.sqrt(2 * G * length * (1 - math.cos(theta)))
    assert speed == pytest.approx(expected, rel=0.02)


SLIDE = """\
name: slide_check
objects:
  - {{name: floor, type: plane}}
  - {{name: table, type: box, size: [8, 8, 0.2], position: [0, 0, 0.1], fixed: true, friction: {mu}}}
  - {{name: puck, type: cylinder, radius: 0.02, height: 0.01, mass: 0.0025, position: [-2, 0, 0.205],
     friction: 1.0, inertia: [1, 1, 1], velocity: [{v0}, 0, 0]}}
  - {{name: goal, type: goal, size: [0.1, 0.1], z: 0.2, collide: false}}
piece: puck
goal: goal
actions:
  - {{name: turn, object: puck, mode: yaw, low: 0, high: 1, unit: rad}}
context:
  goal:
    polar: {{angle: [0, 1], distance: [1, 2]}}
scoring:
  landing_surfaces: [floor]
"""


@pytest.mark.parametrize(("mu", "v0"), [(0.2, 1.5), (0.3, 2.5), (0.45, 3.0)])
def test_puck_sliding_distance(tmp_path, fine, mu, v0):
    task = load_task(write_task(tmp_path, SLIDE.format(mu=mu, v0=v0)))
    outcome = fine.rollout(task, task.context(0, 0), [0.0])[0]
    assert outcome.event is LandingEvent.REST
    distance = outcome.landing[0] - (-2.0)
    assert distance == pytest.approx(v0**2 / (2 * mu * G), rel=0.06)
    assert abs(outcome.landing[1]) < 1e-3, "the puck slides straight"


@pytest.mark.parametrize(("mu", "v0"), [(0.3, 3.0), (0.45, 4.0)])
def test_a_fast_sliding_puck_stays_on_the_table(tmp_path, fine, mu, v0):
    """A slide does not throw the puck up (MuJoCo's convex contact pushes a slipping body off the surface in
    proportion to its friction's pull on the slip; with the pull of ``contact.FRICTION_DAMPING`` it stays down)."""
    task = load_task(write_task(tmp_path, SLIDE.format(mu=mu, v0=v0)))
    puck = fine.rollout(task, task.context(0, 0), [0.0])[0].piece
    assert puck.positions[:, 2].max() - puck.positions[0, 2] < 2e-3


THROW = """\
name: throw_check
physics: {max_time: 2.0}
objects:
  - {name: floor, type: plane}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.03, position: [0, 0, 0.5], velocity: [1.5, 0.5, 0.5]}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0}
piece: ball
goal: goal
actions:
  - {name: x0, object: ball, mode: x, low: -0.5, high: 0.5, unit: m}
context:
  goal:
    polar: {angle: [0, 1], distance: [1, 2]}
scoring:
  landing_surfaces: [floor]
"""


def test_projectile_matches_the_closed_form(tmp_path, fine):
    """A flight as long as Launch's (~0.37 s). Bullet's semi-implicit Euler lags the closed form by g·dt·t/2."""
    task = load_task(write_task(tmp_path, THROW))
    outcome = fine.rollout(task, task.context(0, 0), [0.2])[0]
    assert outcome.event is LandingEvent.CONTACT and outcome.time > 0.3
    track = outcome.piece
    skill = make_skill("projectile")
    for axis, v in ((0, 1.5), (1, 0.5)):
        inputs = torch.tensor([[t, (0.2 if axis == 0 else 0.0), 0.5, v, 0.5] for t in track.times], dtype=torch.float64)
        predicted = skill.forward(inputs).numpy()
        assert np.abs(track.positions[:, axis] - predicted[:, 0]).max() < 0.01
        assert np.abs(track.positions[:, 2] - predicted[:, 1]).max() < 0.01


@pytest.mark.slow
def test_the_same_inputs_give_bitwise_identical_outcomes(tasks, fine):
    task = tasks["bridge"]
    ctx = task.context(3, 1)
    actions = task.action_space.sample(np.random.default_rng(5), 6)
    first = fine.rollout(task, ctx, actions)
    again = fine.rollout(task, ctx, actions[::-1])[::-1]
    with make_simulator(fine.id, **FINE[fine.id]) as pool:  # another instance (pybullet: two workers)
        parallel = pool.rollout(task, ctx, actions)
    for a, b, c in zip(first, again, parallel, strict=True):
        assert a.landing == b.landing == c.landing
        assert np.array_equal(a.piece.positions, b.piece.positions)
        assert np.array_equal(a.piece.positions, c.piece.positions)


def test_latents_come_from_the_context(tasks, fine):
    task = tasks["slide"]
    ctx = task.context(0, 0)
    action = [0.8, 0.6]
    slippery = fine.rollout(task, ctx.with_latents({"table_friction": 0.15}), action)[0]
    sticky = fine.rollout(task, ctx.with_latents({"table_friction": 0.45}), action)[0]
    d = [math.hypot(*o.landing[:2]) for o in (slippery, sticky)]
    assert d[0] == pytest.approx(3 * d[1], rel=0.1), "slide distance goes as 1/mu"


def test_a_planner_context_cannot_drive_the_fine_simulator(tasks, fine):
    from phyplan.core import SimulationError

    task = tasks["slide"]
    with pytest.raises(SimulationError, match="table_friction"):
        fine.rollout(task, task.context(0, 0).public(), [0.8, 0.6])


@pytest.mark.slow
def test_each_task_reaches_its_goals(tasks, fine):
    # a sanity check of the geometry: random actions land across the goal distribution's range
    for name, task in tasks.items():
        ctx = task.context(0, 0)
        actions = task.action_space.sample(np.random.default_rng(0), 24)
        outcomes = fine.rollout(task, ctx, actions)
        reach = [math.hypot(o.landing[0] - ctx.piece_start[0], o.landing[1] - ctx.piece_start[1]) for o in outcomes]
        assert max(reach) > ctx.init_distance, f"{name}: no action reaches as far as the goal"
        assert max(task.score(ctx, o).reward for o in outcomes) > 0.5, name


BOUNCE = """\
name: bounce_check
physics: {{max_time: 1.0}}
objects:
  - {{name: floor, type: plane}}
  - {{name: wedge, type: wedge, size: [0.3, 0.3], incline: {alpha}, fixed: true, friction: 0.0, restitution: 1.0}}
  - {{name: ball, type: sphere, radius: 0.02, mass: 0.0335, position: [0, 0, {z0}], friction: 0.0,
     restitution: {e}}}
  - {{name: goal, type: goal, size: [0.1, 0.1], z: 0, collide: false}}
piece: ball
goal: goal
actions:
  - {{name: vy, object: ball, mode: vy, low: -1, high: 1, unit: m/s}}
context:
  goal:
    polar: {{angle: [0, 1], distance: [1, 2]}}
scoring:
  landing_surfaces: [floor]
"""


@pytest.mark.parametrize(
    ("alpha", "e", "vy"), [(math.pi / 4, 1.0, 0.0), (math.pi / 6, 0.8, 0.4), (math.pi / 3, 0.6, -0.3)]
)
def test_a_ball_bounces_off_an_incline_by_the_reflection_law(tmp_path, fine, alpha, e, vy):
    """Frictionless: the tangential velocity is kept, the normal one reverses scaled by e (the product of the two
    restitutions). The ball falls 0.5 m onto the incline's middle; velocities from the track either side of the
    impact, gravity taken out."""
    z0 = 0.15 * math.tan(alpha) + 0.02 / math.cos(alpha) + 0.5
    task = load_task(write_task(tmp_path, BOUNCE.format(alpha=alpha, e=e, z0=z0)))
    track = fine.rollout(task, task.context(0, 0), [vy])[0].piece
    dt = np.diff(track.times)[:, None]
    jump = np.linalg.norm(np.diff(track.velocities, axis=0) - np.array([0, 0, -G]) * dt, axis=1)
    k = int(np.flatnonzero(jump > 0.05)[0])  # velocities[k] is the last one before the impact
    before = track.velocities[k]
    after = track.velocities[k + 6] + np.array([0, 0, G]) * (track.times[k + 6] - track.times[k + 1])
    normal = np.array([0.0, -math.sin(alpha), math.cos(alpha)])  # the incline rises toward +y
    expected = before - (1 + e) * (before @ normal) * normal
    cos = after @ expected / (np.linalg.norm(after) * np.linalg.norm(expected))
    assert math.degrees(math.acos(min(1.0, cos))) < 2.0, "bounce angle"
    assert -(after @ normal) / (before @ normal) == pytest.approx(e, rel=0.06), "restitution"
    assert after[0] == pytest.approx(before[0], abs=0.02), "no sideways push"


def test_the_bounce_lands_where_an_elastic_reflection_sends_it(tasks, fine):
    """Bounce's ball, dropped from h onto the 45° e = 1 wedge, leaves it horizontally at the speed of its fall and
    lands at R = 2·sqrt((h - z_imp)(z_imp - z_land)) from the release point, in any direction (ψ). At a 1/240 s step
    pybullet sent it 1-6% too far and MuJoCo 1-4% short (docs/explanation/tasks.md, departures)."""
    task = tasks["bounce"]
    wedge, ball = task.spec.object("wedge"), task.spec.object("ball")
    z_imp = wedge.position[2] + wedge.size[1] / 2 * math.tan(wedge.incline) + ball.radius / math.cos(wedge.incline)
    z_land = task.spec.object("floor").height + ball.radius
    heights = [0.5, 0.75, 1.0, 1.25, 1.5]
    actions = np.array([[psi, h] for h in heights for psi in (-2.0, 0.4)])
    outcomes = fine.rollout(task, task.context(0, 0), actions)
    for (psi, h), o in zip(actions, outcomes, strict=True):
        reach = math.hypot(o.landing[0], o.landing[1])
        assert reach == pytest.approx(2 * math.sqrt((h - z_imp) * (z_imp - z_land)), rel=0.015), (psi, h)
        assert math.atan2(o.landing[0], -o.landing[1]) == pytest.approx(psi, abs=0.01), "leaves along the yaw"
