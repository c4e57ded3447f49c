"""The compose helpers (phyplan/compose/motion.py): each motion, driven by a closed-form skill, ends where the
physics says; and the declarative data source reads a track at its steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from phyplan.compose.motion import at_event, event_time, first_crossing, fly, glide, on_surface, swing_to_bottom
from phyplan.compose.world import PieceBatch, World
from phyplan.core.errors import PhyPlanError, SimulationError
from phyplan.core.skill import Skill
from phyplan.core.types import LandingEvent
from phyplan.pinn import NetworkSkill, ranges
from phyplan.pinn.data import data_task
from phyplan.pinn.source import Rollouts
from phyplan.plugins.skills.hit import Hit
from phyplan.plugins.skills.throw import Throw

G = 9.8


class Exact(Skill):
    """A closed-form time skill; ``motion`` maps the input columns to the output columns."""

    time_input = "t"
    gravity = G

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self._forward(torch.as_tensor(x, dtype=torch.float64)).numpy()


class Flight(Exact):
    id = "flight-test"
    inputs = ranges(t=(0.0, 0.1), vh0=(0.0, 6.0), vz0=(-6.0, 6.0))  # short: a fall is chained piecewise
    outputs = ("dh", "dz", "vh", "vz")

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        t, vh, vz = x.unbind(dim=1)
        return torch.stack([vh * t, vz * t - G * t * t / 2, vh, vz - G * t], dim=1)


class Friction(Exact):
    id = "friction-test"
    inputs = ranges(t=(0.0, 0.5), v0=(0.0, 5.0), mu=(0.0, 1.0))
    outputs = ("s", "v")

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        t, v0, mu = x.unbind(dim=1)
        stop = v0 / (mu * G)
        tt = torch.minimum(t, stop)
        return torch.stack([v0 * tt - mu * G * tt * tt / 2, torch.clamp(v0 - mu * G * t, min=0.0)], dim=1)


class Harmonic(Exact):
    """A small-angle pendulum: θ = θ0 cos wt + (ω0 / w) sin wt."""

    id = "harmonic-test"
    inputs = ranges(t=(0.0, 0.1), theta0=(-1.0, 1.0), omega0=(-5.0, 5.0), length=(0.1, 2.0))
    outputs = ("theta", "omega")

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        t, th, om, length = x.unbind(dim=1)
        w = torch.sqrt(G / length)
        c, s = torch.cos(w * t), torch.sin(w * t)
        return torch.stack([th * c + om / w * s, -th * w * s + om * c], dim=1)


def scene(objects: list[dict], actions: list[dict], physics: dict | None = None) -> World:
    task = data_task("motion_test", objects, "ball", actions, landing=["floor"], physics=physics)
    return task


def world_of(task, actions: list[list[float]]) -> tuple[World, PieceBatch]:
    world = World(task, task.context(0, 0), np.array(actions, dtype=np.float64))
    return world, PieceBatch.start(world, record=True)


FLOOR = {"name": "floor", "type": "plane"}
VX = {"name": "vx", "object": "ball", "mode": "vx", "low": 0, "high": 5, "unit": "m/s"}


def test_first_crossing_event_time_and_at_event_interpolate_to_the_crossing():
    height = np.array([[1.0, 0.5, -0.5, -1.0], [1.0, 0.9, 0.8, 0.7]])
    k, frac = first_crossing(height, np.zeros_like(height))
    assert k.tolist() == [2, -1] and frac[0] == pytest.approx(0.5)
    values = np.array([[0.0, 10.0, 20.0, 30.0], [0.0, 1.0, 2.0, 3.0]])
    assert at_event(values, k, frac).tolist() == pytest.approx([15.0, 3.0])  # no event: the last sample
    t = np.linspace(0.0, 0.3, 4)
    assert event_time(t, k, frac, t[-1]).tolist() == pytest.approx([0.15, 0.3])


@pytest.mark.parametrize("gravity", [9.8, 3.0])
def test_fly_lands_a_fall_where_the_closed_form_does_over_many_stretches_and_under_any_gravity(gravity):
    h, vh = 1.0, 1.5
    ball = {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [0, 0, h]}
    world, batch = world_of(scene([FLOOR, ball], [VX], {"gravity": gravity}), [[vh], [0.0]])
    fly(Flight(), world, batch, np.arange(2), lambda vh, vz: {"vh0": vh, "vz0": vz})
    t_fall = math.sqrt(2 * (h - 0.02) / gravity)  # 0.45 s or more: several stretches of the skill's time range
    assert batch.done.all() and set(batch.event) == {LandingEvent.CONTACT.value} and set(batch.surface) == {"floor"}
    assert batch.time == pytest.approx([t_fall, t_fall], abs=1e-3)
    assert batch.position[0, 0] == pytest.approx(vh * t_fall, abs=1e-3)
    assert batch.position[:, 2] == pytest.approx([0.02, 0.02], abs=1e-6)
    stretch = Flight.input_ranges["t"][1] * G / gravity  # the skill's time range in the world's time
    assert len(batch.segments) == math.ceil(t_fall / stretch) >= 3


def test_fly_hands_a_piece_that_comes_down_on_a_ledge_to_the_next_skill_and_a_slow_one_times_out():
    ledge = {"name": "ledge", "type": "box", "size": [1, 1, 0.2], "position": [1, 0, 0.1], "fixed": True}
    ball = {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [0, 0, 1.0]}
    world, batch = world_of(scene([FLOOR, ledge, ball], [VX], {"max_time": 0.3}), [[2.5], [0.0]])
    fly(Flight(), world, batch, np.arange(2), lambda vh, vz: {"vh0": vh, "vz0": vz})
    # row 0 reaches the ledge (x in 0.5..1.5 while it falls 0.78 m, t ≈ 0.4 s) only after max_time: it times out
    assert batch.event[0] == LandingEvent.TIMEOUT.value and batch.event[1] == LandingEvent.TIMEOUT.value
    world, batch = world_of(scene([FLOOR, ledge, ball], [VX]), [[2.5]])
    fly(Flight(), world, batch, np.arange(1), lambda vh, vz: {"vh0": vh, "vz0": vz})
    assert not batch.done[0] and batch.support[0] == "ledge" and batch.velocity[0, 2] == 0.0
    assert batch.position[0, 2] == pytest.approx(0.22, abs=1e-6)


def test_glide_rests_a_piece_where_friction_stops_it_across_several_stretches():
    table = {"name": "table", "type": "box", "size": [20, 2, 0.2], "position": [0, 0, 0.1], "fixed": True}
    ball = {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [-9, 0, 0.22]}
    world, batch = world_of(scene([FLOOR, table, ball], [VX]), [[3.0]])
    mu = 0.2
    glide(Friction(), world, batch, on_surface(batch, np.arange(1)), lambda v0, on: {"v0": v0, "mu": np.full(1, mu)})
    assert batch.done[0] and batch.event[0] == LandingEvent.REST.value
    assert batch.position[0, 0] + 9 == pytest.approx(3.0**2 / (2 * mu * G), rel=1e-3)  # 2.3 m, stops after 1.5 s
    assert batch.time[0] == pytest.approx(3.0 / (mu * G), abs=0.01)


def _puck(x: float, y: float, level: bool) -> dict:
    """A puck (the piece) on a 0.2 m high table: ``level`` gives it the large inertia that keeps it from tipping."""
    puck = {"name": "ball", "type": "cylinder", "radius": 0.02, "height": 0.01, "mass": 0.0025}
    puck["position"] = [x, y, 0.205]
    return puck | ({"inertia": [1, 1, 1]} if level else {})


def _slid(objects: list[dict], v0: float) -> tuple[World, PieceBatch]:
    world, batch = world_of(scene(objects, [VX]), [[v0]])
    mu = np.full(1, 0.01)
    glide(Friction(), world, batch, on_surface(batch, np.arange(1)), lambda v0, on: {"v0": v0, "mu": mu})
    return world, batch


def test_glide_keeps_a_level_puck_on_until_its_whole_footprint_is_off_and_a_tipping_one_until_its_centre():
    table = {"name": "table", "type": "box", "size": [2, 2, 0.2], "position": [0, 0, 0.1], "fixed": True}
    for level, leaves_at in ((True, 1.02), (False, 1.0)):
        world, batch = _slid([FLOOR, table, _puck(0.5, 0.0, level)], 3.0)
        assert world.overhang == pytest.approx(0.02 if level else 0.0)
        assert not batch.done[0] and batch.support[0] == "" and batch.velocity[0, 0] > 2.9  # in the air, for a throw
        assert batch.position[0, 0] == pytest.approx(leaves_at, abs=1e-9)
    # a box's footprint grown by the overhang has rounded corners: toward a corner, the puck leaves off its arc
    world, _ = world_of(scene([FLOOR, table, _puck(0.9, 0.9, True)], [VX]), [[0.0]])
    heading = np.array([[1.0, 1.0]]) / math.sqrt(2)
    d = world.exit_distance("table", np.array([[0.9, 0.9]]), heading, np.arange(1), world.overhang)
    assert d[0] == pytest.approx(0.1 * math.sqrt(2) + 0.02)


def test_glide_hands_a_level_puck_on_to_a_support_its_footprint_reaches_though_its_centre_misses_it():
    table = {"name": "table", "type": "box", "size": [2, 2, 0.2], "position": [0, 0, 0.1], "fixed": True}
    plank = {"name": "plank", "type": "box", "size": [0.5, 0.17, 0.2], "position": [1.25, 0.115, 0.1], "fixed": True}
    # the puck's centre passes 15 mm beside the plank, which its 20 mm radius overlaps: it rides on to the plank's
    # rounded far corner, (1.5, 0.03) grown by 20 mm, and only then falls
    _, batch = _slid([FLOOR, table, plank, _puck(0.5, 0.015, True)], 3.0)
    assert batch.position[0, 0] == pytest.approx(1.5 + math.sqrt(0.02**2 - 0.015**2), abs=1e-9)
    assert not batch.done[0] and batch.support[0] == ""
    _, batch = _slid([FLOOR, table, plank, _puck(0.5, 0.015, False)], 3.0)  # a tipping puck falls at the table
    assert batch.position[0, 0] == pytest.approx(1.0, abs=1e-9)


def test_swing_to_bottom_gives_the_bob_speed_and_the_quarter_period_and_needs_a_pendulum():
    length, theta0 = 0.5, 0.3
    pendulum = {
        "name": "pendulum",
        "type": "pendulum",
        "pivot": [0.1, 0, 0.52],
        "length": length,
        "bob_size": 0.03,
        "bob_mass": 0.5,
    }
    ball = {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [0, 0, 0.02]}
    release = {"name": "theta", "object": "pendulum", "mode": "release_angle", "low": 0, "high": 1, "unit": "rad"}
    world, batch = world_of(scene([FLOOR, pendulum, ball], [release]), [[theta0]])

    def inputs(theta, omega, spec):
        return {"theta0": theta, "omega0": omega, "length": np.full(len(theta), spec.length)}

    swing_to_bottom(Harmonic(), world, batch, np.arange(1), inputs)
    w = math.sqrt(G / length)
    assert batch.time[0] == pytest.approx(math.pi / 2 / w, abs=1e-3)  # 0.35 s: four stretches of the 0.1 s skill
    assert np.linalg.norm(batch.striker[0]) == pytest.approx(length * theta0 * w, rel=1e-3)
    assert batch.striker_body[0] == "pendulum"
    world, batch = world_of(scene([FLOOR, ball], [VX]), [[1.0]])
    with pytest.raises(SimulationError, match="skill 'harmonic-test' needs a pendulum"):
        swing_to_bottom(Harmonic(), world, batch, np.arange(1), inputs)
    with pytest.raises(SimulationError, match="skill 'hit' needs a striking tool"):
        Hit().compose(world, batch, np.arange(1))


def test_rollouts_at_steps_read_the_track_at_its_own_steps_within_the_time_range():
    data = Throw.generate(2, seed=0)
    t = data.x[:, 0].double().numpy()
    assert len(t) > 20 and (t <= Throw.input_ranges["t"][1]).all()
    assert np.allclose(t * 240, np.round(t * 240), atol=1e-3)  # at simulated steps (240 Hz)
    t, vh0, vz0 = data.x.double().unbind(dim=1)
    assert torch.allclose(data.y[:, 0].double(), vh0 * t, atol=0.03)  # measured from the placed start
    assert torch.allclose(data.y[:, 1].double(), vz0 * t - G * t * t / 2, atol=0.03)


def test_rollouts_refuse_an_unknown_reading_mode():
    class Odd(NetworkSkill):
        id = "odd-test"
        inputs = ranges(t=(0, 1), vh0=(0, 1), vz0=(0, 1))
        outputs = ("dh",)
        time_input = "t"
        source = Rollouts(Throw.source.scene, measure={"dh": "x"}, at="frames")  # type: ignore[arg-type]

    with pytest.raises(PhyPlanError, match=r"Rollouts\.at is 'times' or 'steps'"):
        Odd.generate(1, 0)
