"""The MuJoCo backend: its scenes, contact mapping, action modes and determinism (the physics checks it shares with
pybullet are in test_physics.py)."""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from phyplan.core import LandingEvent, make_simulator
from phyplan.plugins.simulators.mujoco.builders import BUILDERS
from phyplan.plugins.simulators.mujoco.contact import MIN_RESTITUTION, damping_ratio, pair_attributes
from phyplan.taskfile.schema import OBJECT_TYPES
from phyplan.taskfile.task import load_task

from .conftest import write_task

G = 9.8


@pytest.fixture(scope="module")
def mj():
    with make_simulator("mujoco") as simulator:
        yield simulator


def test_every_object_type_of_the_schema_has_a_builder():
    assert set(BUILDERS) == set(OBJECT_TYPES)


@pytest.mark.parametrize("name", ["launch", "slide", "bounce", "bridge"])
def test_the_scene_compiles_and_pairs_skip_ignored_and_static_ones(tasks, mj, name):
    import mujoco  # after the plugin chose the headless GL backend (test_the_studio_...)

    task = tasks[name]
    ctx = task.context(0, 0)
    xml = mj.mjcf(task, ctx, task.action_space.sample(np.random.default_rng(0), 1)[0])
    mujoco.MjModel.from_xml_string(xml)
    root = ET.fromstring(xml)
    pairs = {tuple(sorted(p.get(g).split("/")[0] for g in ("geom1", "geom2"))) for p in root.iter("pair")}
    for a, b in task.spec.ignore_collisions:
        assert tuple(sorted((a, b))) not in pairs
    fixed = {o.name for o in task.spec.objects if o.type in ("plane", "goal") or getattr(o, "fixed", False)}
    assert not any(a in fixed and b in fixed for a, b in pairs), "static bodies never collide with each other"
    assert tuple(sorted((task.spec.piece, task.spec.scoring.landing_surfaces[0]))) in pairs


def test_friction_and_restitution_multiply_as_in_pybullet():
    from types import SimpleNamespace as S

    at = pair_attributes(S(friction=0.5, restitution=0.8), S(friction=0.4, restitution=0.5), 1 / 1200)
    assert at["friction"].split()[:2] == [repr(0.2)] * 2
    k, b = map(float, at["solref"].split())
    assert k < 0 and b < 0, "direct (stiffness, damping) form"
    assert -b / (2 * math.sqrt(-k)) == pytest.approx(damping_ratio(0.4))
    assert damping_ratio(1.0) == 0.0 and damping_ratio(0.0) == damping_ratio(MIN_RESTITUTION) == 1.0


SLIDE = """\
name: product_check
objects:
  - {name: floor, type: plane}
  - {name: table, type: box, size: [8, 8, 0.2], position: [0, 0, 0.1], fixed: true, friction: 0.4}
  - {name: puck, type: cylinder, radius: 0.02, height: 0.01, mass: 0.0025, position: [-2, 0, 0.205],
     friction: 0.5, inertia: [1, 1, 1], velocity: [2.0, 0, 0]}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.2, collide: false}
piece: puck
goal: goal
actions:
  - {name: turn, object: puck, mode: yaw, low: 0, high: 1, unit: rad}
context:
  goal:
    polar: {angle: [0, 1], distance: [1, 2]}
scoring:
  landing_surfaces: [floor]
"""


def test_a_puck_slides_as_far_as_the_product_of_the_frictions_says(tmp_path, mj):
    # MuJoCo alone would take the larger friction (0.5); the pairs carry the product 0.2 as pybullet has it
    task = load_task(write_task(tmp_path, SLIDE))
    outcome = mj.rollout(task, task.context(0, 0), [0.0])[0]
    assert outcome.event is LandingEvent.REST
    assert outcome.landing[0] + 2.0 == pytest.approx(2.0**2 / (2 * 0.2 * G), rel=0.02)


def test_a_puck_placed_on_a_table_stays_at_rest(tmp_path, mj):
    # each pair's margin is where its spring holds a body at rest: the puck neither falls into the table for a
    # step (which the rest detector would read as moving and stopping) nor sinks
    task = load_task(write_task(tmp_path, SLIDE.replace("velocity: [2.0, 0, 0]", "velocity: [0, 0, 0]")))
    outcome = mj.rollout(task, task.context(0, 0), [0.0])[0]
    assert outcome.event is LandingEvent.TIMEOUT
    assert np.abs(outcome.piece.positions - outcome.piece.positions[0]).max() < 2e-4
    assert np.linalg.norm(outcome.piece.velocities, axis=1).max() < task.spec.scoring.rest_speed


def _steps(monkeypatch) -> list[tuple[int, float]]:
    """(MuJoCo steps, step length) of every chunk MuJoCo's rollout loop runs from now on."""
    from mujoco import rollout

    chunks: list[tuple[int, float]] = []
    original = rollout.Rollout.rollout

    def spy(self, model, data, *args, **kwargs):
        chunks.append((kwargs["nstep"], float(model[0].opt.timestep)))
        return original(self, model, data, *args, **kwargs)

    monkeypatch.setattr(rollout.Rollout, "rollout", spy)
    return chunks


@pytest.mark.parametrize("name", ["launch", "slide", "bounce", "bridge"])
def test_substeps_only_near_contacts_land_where_substeps_throughout_do(tasks, monkeypatch, name):
    from phyplan.plugins.simulators.mujoco.simulator import Engine

    task = tasks[name]
    ctx = task.context(0, 0)
    actions = task.action_space.sample(np.random.default_rng(2), 8)
    chunks = _steps(monkeypatch)
    with make_simulator("mujoco") as sim:
        adaptive = sim.rollout(task, ctx, actions)
    step = task.spec.physics.timestep
    coarse = sum(n for n, dt in chunks if dt == step)
    fine = sum(n for n, dt in chunks if dt < step)
    assert fine > 0, "the strike or the bounce is taken in substeps"
    assert coarse > 2 * fine / 5, "most task steps are taken whole"
    monkeypatch.setattr(Engine, "_busy", staticmethod(lambda sensed, *_: (np.ones(len(sensed), bool),) * 2))
    before = len(chunks)
    with make_simulator("mujoco") as sim:
        throughout = sim.rollout(task, ctx, actions)
    assert all(dt < step for _, dt in chunks[before:]), "every pair always near: substeps throughout"
    pairs = zip(adaptive, throughout, strict=True)
    gaps = [np.linalg.norm(np.subtract(a.landing[:2], b.landing[:2])) for a, b in pairs]
    assert [a.event for a in adaptive] == [b.event for b in throughout]
    assert np.median(gaps) < 0.015, gaps


MODES = """\
name: modes_check
physics: {max_time: 2.0}
objects:
  - {name: floor, type: plane}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.03, position: [0.3, 0, 0.5]}
  - {name: pendulum, type: pendulum, pivot: [2, 2, 1.0], length: 0.3, bob_size: 0.03, bob_mass: 0.5}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0, collide: false}
piece: ball
goal: goal
actions:
  - {name: x, object: ball, mode: x, low: -1, high: 1, unit: m}
  - {name: y, object: ball, mode: y, low: -1, high: 1, unit: m}
  - {name: z, object: ball, mode: z, low: 0.3, high: 1, unit: m}
  - {name: yaw, object: ball, mode: yaw, pivot: [0, 0], low: -3, high: 3, unit: rad}
  - {name: vx, object: ball, mode: vx, low: -2, high: 2, unit: m/s}
  - {name: vy, object: ball, mode: vy, low: -2, high: 2, unit: m/s}
  - {name: vz, object: ball, mode: vz, low: -2, high: 2, unit: m/s}
  - {name: phi, object: pendulum, mode: yaw, low: 0, high: 3, unit: rad}
  - {name: theta, object: pendulum, mode: release_angle, low: 0, high: 1.5, unit: rad}
  - {name: omega, object: pendulum, mode: release_velocity, low: -3, high: 3, unit: rad/s}
context:
  goal:
    polar: {angle: [0, 1], distance: [1, 2]}
scoring:
  landing_surfaces: [floor]
"""


def test_every_action_mode_means_what_it_means_in_pybullet(tmp_path, mj):
    task = load_task(write_task(tmp_path, MODES))
    ctx = task.context(0, 0)
    actions = task.action_space.sample(np.random.default_rng(1), 4)
    with make_simulator("pybullet") as pb:
        reference = pb.rollout(task, ctx, actions)
    for ours, theirs in zip(mj.rollout(task, ctx, actions), reference, strict=True):
        assert ours.event is theirs.event is LandingEvent.CONTACT
        assert np.allclose(ours.piece.positions[0], theirs.piece.positions[0], atol=1e-9), "placement"
        assert np.allclose(ours.piece.velocities[0], theirs.piece.velocities[0], atol=1e-9), "initial velocity"
        assert np.linalg.norm(np.subtract(ours.landing, theirs.landing)[:2]) < 0.01
        bob, ref = ours.tracks["pendulum"], theirs.tracks["pendulum"]
        n = min(len(bob.times), len(ref.times))
        # the same path (pybullet's link positions lag its velocities by a step, so the path is compared, not
        # sample by sample): every sample of ours within 5 mm of one of pybullet's
        gap = np.linalg.norm(bob.positions[:n, None] - ref.positions[None, :n], axis=2).min(axis=1)
        assert gap.max() < 0.005, "the swing, from its release"
        assert np.abs(bob.velocities[:n] - ref.velocities[:n]).max() < 0.05


def test_a_reused_model_gives_the_outcome_of_a_fresh_one_bitwise(tasks, mj):
    task = tasks["bounce"]
    ctx = task.context(2, 0)
    actions = task.action_space.sample(np.random.default_rng(3), 3)
    mj.rollout(task, ctx, actions[::-1])  # the model is compiled and used for other poses first
    warm = mj.rollout(task, ctx, actions)
    with make_simulator("mujoco") as fresh:
        cold = [fresh.rollout(task, ctx, a)[0] for a in actions]
    for a, b in zip(warm, cold, strict=True):
        assert a.landing == b.landing and a.time == b.time
        assert np.array_equal(a.piece.positions, b.piece.positions)


@pytest.mark.parametrize("name", ["launch", "bridge"])
def test_a_known_scene_template_gets_its_poses_without_building_its_mjcf(tasks, monkeypatch, name):
    # a placement whose template is made takes only its poses (a pendulum's body framed at its bob), the same as a
    # scene built from scratch gives them
    from phyplan.plugins.simulators.mujoco import builders
    from phyplan.taskfile.scene import place

    task = tasks[name]
    ctx = task.context(1, 0)
    first, second = (place(task, ctx, a) for a in task.action_space.sample(np.random.default_rng(4), 2))
    known: dict = {}
    made = builders.scene(task, first, known)
    fresh = builders.scene(task, second)
    monkeypatch.setattr(builders, "BUILDERS", {})  # building a body now fails
    reused = builders.scene(task, second, known)
    assert reused.template == fresh.template == made.template and reused.poses == fresh.poses
    assert reused.poses != made.poses and reused.xml() == fresh.xml()


SCRIPT = """
import numpy as np
from phyplan.core import make_simulator
from phyplan.taskfile.task import load_task
task = load_task("{task}")
actions = task.action_space.sample(np.random.default_rng(7), 3)
with make_simulator("mujoco") as sim:
    print([o.landing for o in sim.rollout(task, task.context(4, 2), actions)])
"""


@pytest.mark.parametrize("name", ["slide", "launch"])
@pytest.mark.slow
def test_another_process_gives_bitwise_identical_landings(tasks, mj, name):
    task = tasks[name]
    actions = task.action_space.sample(np.random.default_rng(7), 3)
    here = [o.landing for o in mj.rollout(task, task.context(4, 2), actions)]
    there = subprocess.run([sys.executable, "-c", SCRIPT.format(task=name)], capture_output=True, text=True, check=True)
    assert there.stdout.strip() == repr(here)


def test_landing_surfaces_end_the_rollout_at_the_substep_of_contact(tasks, mj):
    task = tasks["launch"]
    outcome = mj.rollout(task, task.context(0, 0), [0.8, 1.2])[0]
    assert outcome.event is LandingEvent.CONTACT and outcome.surface in ("floor", "goal")
    radius = task.spec.object("ball").radius
    assert outcome.landing[2] - radius < task.spec.object("floor").height + 0.003, "touching, not sunk in or above"
    assert np.all(np.diff(outcome.piece.times) > 0)


@pytest.mark.parametrize("name", ["launch", "slide"])
@pytest.mark.slow
def test_the_studio_films_a_scene_that_perception_can_read(tasks, name):
    from phyplan.perception import Perceiver

    task = tasks[name]
    ctx = task.context(1, 0)
    perceiver = Perceiver(task, renderer="mujoco")
    seen, _ = perceiver.perceive_context(ctx)
    assert np.linalg.norm(np.subtract(seen.goal[:2], ctx.goal[:2])) < 0.015
    assert np.linalg.norm(np.subtract(seen.piece_start, ctx.piece_start)) < 0.015
    a, b = perceiver.snapshot(ctx, key=(3,)), perceiver.snapshot(ctx, key=(3,))
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)


def test_the_studio_refuses_to_film_before_a_scene_is_staged(tasks, mj):
    from phyplan.core import SimulationError
    from phyplan.perception import default_camera

    with mj.studio(tasks["bounce"]) as studio, pytest.raises(SimulationError, match="stage"):
        studio.capture(default_camera(tasks["bounce"]))


@pytest.mark.slow
def test_run_bench_and_the_gymnasium_env_take_the_mujoco_simulator(tmp_path, capsys):
    import gymnasium as gym

    from phyplan.bench import load_records, sweep
    from phyplan.bench.experiment import load_experiment
    from phyplan.cli import main

    assert main(["run", "bounce", "--planner", "random", "--simulator", "mujoco", "--contexts", "1", "--trials", "2",
                 "--no-log", "--out", str(tmp_path / "run")]) == 0  # fmt: skip
    experiment = tmp_path / "experiment.yaml"
    experiment.write_text("name: engines\ntasks: [launch]\nplanners: [random]\ncontexts: 1\ntrials: 2\nseeds: [0]\n"
                          "simulator: mujoco\n")  # fmt: skip
    sweep(load_experiment(experiment), tmp_path / "bench", executor="local", workers=1)
    bench, failed = load_records(tmp_path / "bench")
    assert bench and not failed
    with make_simulator("mujoco") as sim:  # the sweep's trials are MuJoCo's
        task = load_task("launch")
        action = task.action_space.from_dict(bench[0].action)
        assert list(sim.rollout(task, task.context(0, 0), action)[0].landing) == bench[0].landing
    env = gym.make("phyplan.envs:phyplan/Slide-v0", simulator="mujoco")
    env.reset(seed=1)
    _, reward, terminated, _, info = env.step(env.action_space.sample())
    assert terminated and isinstance(reward, float) and len(info["landing"]) == 3
    env.close()


def test_skills_train_takes_its_data_from_mujoco(tmp_path, monkeypatch, capsys):
    import json

    import phyplan.pinn
    from phyplan.cli import main

    real = phyplan.pinn.validation_data
    monkeypatch.setattr(phyplan.pinn, "validation_data", lambda cls: real(cls, rollouts=2))
    calls = []
    original = type(make_simulator("mujoco"))._rollout

    def counted(self, task, context, actions):
        calls.append(len(actions))
        return original(self, task, context, actions)

    monkeypatch.setattr(type(make_simulator("mujoco")), "_rollout", counted)
    args = ["skills", "train", "--skill", "slide", "--variant", "nn", "--rollouts", "4", "--steps", "3",
            "--lbfgs-steps", "0", "--simulator", "mujoco"]  # fmt: skip
    assert main(args) != 0 and "--out" in capsys.readouterr().err, "the shipped (pybullet) weights stay"
    assert main([*args, "--out", str(tmp_path)]) == 0
    assert sum(calls) == 4, "every training rollout ran in MuJoCo"
    meta = json.loads((tmp_path / "slide-nn.pt.json").read_text())
    assert meta["config"]["training"]["data_source"] == "mujoco"


@pytest.mark.slow
def test_the_engine_benchmarks_run():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def run(*args: str) -> list[str]:
        done = subprocess.run([sys.executable, *args], cwd=root, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout.splitlines()

    timing = [line.split() for line in run("benchmarks/fine_sim.py", "--rollouts", "2") if line.startswith("slide")]
    assert len(timing) == 1 and float(timing[0][-1]) > 0  # pybullet's time over MuJoCo's
    rows = [line for line in run("benchmarks/cross_engine.py", "--contexts", "1", "--trials", "2", "--tasks", "launch")
            if line.startswith("launch |")]  # fmt: skip
    assert len(rows) == 5 and "cross engine (mujoco)" in rows[1]
    shipped = "phyplan/plugins/skills/weights"  # stands in for MuJoCo-trained weights: the reverse rows run
    rows = run("benchmarks/cross_engine.py", "--contexts", "1", "--trials", "2", "--tasks", "launch", "--directions",
               "reverse", "--mujoco-skills", shipped, "--no-ablations")  # fmt: skip
    labels = [r.split(" | ")[1] for r in rows if r.startswith("launch |")]
    assert labels[:2] == ["mujoco skills, same engine (mujoco)", "mujoco skills, cross engine (pybullet)"]
    assert len(labels) == 3 and int(labels[2]) <= 100, "the points table"
    args = ["benchmarks/cross_engine.py", "--tasks", "launch", "--directions", "reverse", "--mujoco-skills", "nowhere"]
    done = subprocess.run([sys.executable, *args], cwd=root, capture_output=True, text=True)
    assert done.returncode != 0 and "no weights for" in done.stderr
    assert "--skill hit --skill swing --skill throw --out nowhere" in done.stderr, "the command that trains them"


@pytest.mark.slow
def test_the_reach_ceiling_runs():
    from pathlib import Path

    args = ["benchmarks/cross_engine.py", "--reach", "8", "--contexts", "2", "--tasks", "launch"]
    done = subprocess.run([sys.executable, *args], cwd=Path(__file__).resolve().parents[1], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    (reach,) = [r.split(" | ") for r in done.stdout.splitlines() if r.startswith("launch |")]
    assert reach[1] == "2" and all(cell in ("0%", "50%", "100%") for cell in reach[2:]), "a share of 2 contexts"


def test_rolling_friction_slows_a_rolling_ball_as_much_as_in_pybullet():
    # a 2 cm ball launched along a 40 m table slips, then rolls; the table's rolling resistance takes speed off in
    # both engines alike (MuJoCo solves it in condim-6 pairs, pybullet with its rollingFriction)
    from phyplan.pinn.data import data_task, rollouts

    objects = [
        {"name": "floor", "type": "plane"},
        {"name": "table", "type": "box", "size": [40, 4, 0.2], "position": [0, 0, 0.1], "fixed": True},
        {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [-19, 0, 0.22], "friction": 1.0},
    ]
    actions = [{"name": "v0", "object": "ball", "mode": "vx", "low": 0, "high": 10, "unit": "m/s"}]

    def speed(engine: str, rolling: float) -> float:
        table = {**objects[1], "rolling_friction": rolling}
        task = data_task("roll", [objects[0], table, objects[2]], "ball", actions, max_time=1.5,
                         physics={"max_angular_speed": 1000.0})  # fmt: skip
        return float(rollouts(task, np.array([[4.0]]), simulator=make_simulator(engine))[0].piece.velocities[-1, 0])

    lost = {engine: speed(engine, 0.0) - speed(engine, 0.002) for engine in ("pybullet", "mujoco")}
    assert lost["mujoco"] > 0.5
    assert lost["mujoco"] == pytest.approx(lost["pybullet"], rel=0.2)
