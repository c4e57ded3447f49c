"""Perception: camera geometry, the colour detector on rendered and on synthetic frames, clear errors for a camera
that cannot see, noise, the perceived-data simulator, and perception-mode runs of every task."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
import rerun as rr
import torch

from phyplan.cli import main
from phyplan.core import (
    Observation,
    PerceptionError,
    PluginLoadError,
    PluginSpec,
    Registry,
    SimulationError,
    TaskFileError,
    hookimpl,
    make_planner,
)
from phyplan.core.registry import get_registry
from phyplan.perception import Camera, Perceiver, default_camera
from phyplan.perception.detection import Appearance, Detection, Frame, Perception, appearances, make_perception
from phyplan.pinn.data import first_impact
from phyplan.plugins.perception.color import ColorDetector
from phyplan.plugins.simulators.pybullet.perceived import PerceivedSimulator
from phyplan.run.runner import RunConfig, run
from phyplan.taskfile.schema import validate_task_dict
from phyplan.taskfile.task import load_task

from .conftest import BUILTIN_TASKS


@pytest.fixture(scope="module")
def perceivers(tasks):
    made = {name: Perceiver(task) for name, task in tasks.items()}
    yield made
    for p in made.values():
        p.close()


def test_projection_and_back_projection_are_inverse():
    cam = Camera.look_at("c", (0.3, -0.2, 1.5), (0.0, 0.1, 0.0), width=64, height=48, fov=50)
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.3, -0.2, 0.0], [0.3, 0.3, 0.4], (20, 3))
    uv, depth = cam.project(points)
    assert cam.sees(points).all()
    # back-projection takes pixel indices; the camera's sampling convention maps them to image coordinates
    back = cam.backproject(uv[:, 1] - 1.0, uv[:, 0], depth)
    np.testing.assert_allclose(back, points, atol=1e-9)
    assert not cam.sees([[0.3, -0.2, 2.0]])[0]  # behind the camera


def _synthetic_frame(cam: Camera, centre: np.ndarray, radius: float, color, floor_color) -> Frame:
    """Ray-cast a shaded sphere over a floor at z=0 in numpy: no simulator involved."""
    rows, cols = np.mgrid[0 : cam.height, 0 : cam.width]
    rows, cols = rows.ravel(), cols.ravel()
    direction = cam.backproject(rows, cols, np.ones(len(rows))) - cam.position  # unit depth along the axis
    o = cam.position - centre
    b = direction @ o
    a = (direction**2).sum(axis=1)
    disc = b**2 - a * ((o**2).sum() - radius**2)
    s_sphere = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
    s_floor = -cam.position[2] / direction[:, 2]
    hit_sphere = s_sphere < s_floor
    depth = np.where(hit_sphere, s_sphere, s_floor)
    normal = (cam.position + depth[:, None] * direction - centre) / radius
    shade = np.clip(-(normal * direction).sum(axis=1) / np.linalg.norm(direction, axis=1), 0.3, 1.0)
    rgb = np.where(hit_sphere[:, None], shade[:, None] * np.array(color), np.array(floor_color))
    return Frame(
        cam,
        rgb.reshape(cam.height, cam.width, 3).astype(np.uint8),
        depth.reshape(cam.height, cam.width).astype(np.float32),
    )


def test_detector_reads_frames_alone_and_corrects_for_the_visible_surface():
    """Arrays and calibration in, a position out: the detector gets no simulator, no body ids, no truth."""
    assert "pybullet" not in vars(sys.modules[ColorDetector.__module__])
    cam = Camera.look_at("synthetic", (0.1, 0.0, 1.2), (0.0, 0.0, 0.0), width=160, height=120, fov=45)
    centre = np.array([0.07, -0.05, 0.03])
    scene = [Appearance("ball", (30, 90, 220), 2 * 0.03 / 3), Appearance("floor", (200, 200, 200))]
    frame = _synthetic_frame(cam, centre, 0.03, scene[0].color, scene[1].color)
    found = ColorDetector().locate(frame, scene, ["ball"])["ball"]
    assert np.linalg.norm(found.position - centre) < 0.003
    naive = ColorDetector().locate(frame, [Appearance("ball", (30, 90, 220)), scene[1]], ["ball"])["ball"]
    assert naive.position[2] > centre[2] + 0.01  # without the offset it reports the visible cap, not the centre
    u0, v0, u1, v1 = found.box
    assert found.mask[v0:v1, u0:u1].sum() == found.pixels == found.mask.sum()


@pytest.mark.parametrize("name", BUILTIN_TASKS)
def test_detector_finds_goal_and_piece_in_rendered_scenes(tasks, perceivers, name):
    task, perceiver = tasks[name], perceivers[name]
    errors = []
    for c in range(4):
        truth = task.context(3, c)
        seen, info = perceiver.perceive_context(truth)
        errors.append(math.dist(seen.goal[:2], truth.goal[:2]))
        errors.append(math.dist(seen.piece_start, truth.piece_start))
        assert seen.latents == {} and seen.index == truth.index
        assert math.isclose(seen.init_distance, math.dist(seen.goal[:2], seen.piece_start[:2]))
        assert {task.spec.goal, task.spec.piece} <= set(info.detections)
    assert max(errors) < 0.01, errors
    assert min(errors) > 0.0  # perceived, not copied


def test_detector_finds_the_wedge(tasks, perceivers):
    task = tasks["bounce"]
    _, info = perceivers["bounce"].perceive_context(task.context(3, 0))
    wedge = task.spec.object("wedge")
    slope = np.add(wedge.position, [0, 0, wedge.size[1] * math.tan(wedge.incline) / 2])  # its slope's centroid
    assert math.dist(info.detections["wedge"].position, slope) < 0.01


def test_a_simulator_that_cannot_draw_has_no_studio(tasks):
    from phyplan.core import make_simulator

    with make_simulator("skills") as coarse, pytest.raises(SimulationError, match="cannot film"):
        coarse.studio(tasks["slide"])
    perceiver = Perceiver(tasks["slide"], renderer="skills")
    with pytest.raises(SimulationError, match="cannot film"):
        perceiver.snapshot(tasks["slide"].context(0, 0))
    perceiver.close()
    with PerceivedSimulator() as sim, sim.studio(tasks["slide"]) as studio:  # it films through the pybullet one
        studio.stage(tasks["slide"].context(0, 0))
        rgb, depth = studio.capture(default_camera(tasks["slide"]))
    assert rgb.shape == (240, 320, 3) and np.isfinite(depth).all()


def test_frames_hold_no_ground_truth(tasks, perceivers):
    """The same arrays, detached from the simulator (its client closed), give the same detections."""
    task = tasks["bounce"]
    perceiver = Perceiver(task)
    frame = perceiver.snapshot(task.context(0, 1))
    names = [task.spec.goal, task.spec.piece]
    before = perceiver.detector.detect(frame, perceiver.scene, names)
    perceiver.close()
    copy = Frame(frame.camera, frame.rgb.copy(), frame.depth.copy(), frame.time)
    after = ColorDetector().detect(copy, appearances(task), names)
    for n in names:
        np.testing.assert_array_equal(before[n].position, after[n].position)


def _with_camera(task, camera: dict):
    data = json.loads(task.spec.model_dump_json())
    data["cameras"] = [camera]
    return load_task_from(data)


def load_task_from(data):
    from phyplan.core.task import Task

    return Task(validate_task_dict(data, "<test>"))


def test_a_camera_that_cannot_see_the_object_is_a_clear_error(tasks):
    task = _with_camera(tasks["slide"], {"name": "wall_cam", "position": [5, 5, 0.5], "target": [9, 9, 0.5], "fov": 40})
    perceiver = Perceiver(task)
    try:
        with pytest.raises(PerceptionError, match=r"camera 'wall_cam'.*cannot see 'goal', 'puck'"):
            perceiver.perceive_context(task.context(0, 0))
    finally:
        perceiver.close()


def test_camera_spec_errors_name_the_yaml_path(tasks):
    data = json.loads(tasks["launch"].spec.model_dump_json())
    data["cameras"] = [{"name": "top", "position": [0, 0, 2], "target": [0, 0, 0], "up": [0, 0, 1], "fov": 60}]
    with pytest.raises(TaskFileError, match=r"cameras\[0\]: .*`up` not parallel"):
        validate_task_dict(data, "<t>")
    data["cameras"] = [{"name": "top", "position": [0, 0, 2], "target": [0, 0, 0], "fov": 60, "fx": 300, "fy": 300}]
    with pytest.raises(TaskFileError, match=r"cameras\[0\]: .*either `fov`"):
        validate_task_dict(data, "<t>")


def test_declared_camera_is_used_and_noise_is_seeded(tasks):
    camera = {
        "name": "noisy",
        "position": [0, -0.3, 2.0],
        "target": [-0.3, -0.3, 0.1],
        "fx": 250,
        "fy": 240,
        "width": 160,
        "height": 120,
        "noise": {"depth": 0.002, "pixel": 4},
    }
    task = _with_camera(tasks["launch"], camera)
    cam = default_camera(task)
    assert (cam.name, cam.width, cam.fx, cam.fy, cam.depth_noise) == ("noisy", 160, 250.0, 240.0, 0.002)
    a, b = Perceiver(task, seed=1), Perceiver(task, seed=2)
    try:
        ctx = task.context(0, 0)
        f1, f2, f3 = a.snapshot(ctx, key=(0,)), a.snapshot(ctx, key=(0,)), b.snapshot(ctx, key=(0,))
        np.testing.assert_array_equal(f1.rgb, f2.rgb)
        np.testing.assert_array_equal(f1.depth, f2.depth)
        assert not np.array_equal(f1.depth, f3.depth)
        seen, _ = a.perceive_context(ctx)
        assert math.dist(seen.goal[:2], ctx.goal[:2]) < 0.02
    finally:
        a.close()
        b.close()


def _launch_rollout(tasks, sim, unit: list[float]):
    """A Launch rollout in the fine simulator: task, context, action (from normalised ``unit``) and outcome."""
    task = tasks["launch"]
    ctx = task.context(0, 2)
    action = task.action_space.denormalise(np.array(unit))
    (truth,) = sim.rollout(task, ctx, action)
    return task, ctx, action, truth


def test_perceived_tracks_follow_the_rollout(tasks, sim):
    task, ctx, action, truth = _launch_rollout(tasks, sim, [0.4, 0.7])
    perceiver = Perceiver(task)
    try:
        outcome, seen = perceiver.perceive_outcome(ctx, action, truth)
    finally:
        perceiver.close()
    track = outcome.piece
    assert seen.frames == len(track.times) and len(track.times) < len(truth.piece.times)
    assert np.all(np.diff(track.times) > 0) and track.times[-1] == pytest.approx(truth.time)
    k = np.searchsorted(truth.piece.times, track.times - 1e-9)
    assert np.median(np.linalg.norm(track.positions - truth.piece.positions[k], axis=1)) < 0.01
    assert math.dist(outcome.landing[:2], truth.landing[:2]) < 0.01
    flying = (track.times > 0.4) & (track.times < truth.time - 0.1)
    if flying.sum() >= 3:
        v_err = np.linalg.norm(track.velocities[flying] - truth.piece.velocities[k[flying]], axis=1)
        assert np.median(v_err) < 0.3 * np.median(np.linalg.norm(truth.piece.velocities[k[flying]], axis=1))


def test_first_impact_from_noisy_frames_of_a_bounce():
    # a ball falls, bounces off a slope at t = 0.3 s and flies on; seen at 60 frames/s with 1 mm of noise
    g, t_hit = 9.8, 0.3
    v0, v1 = np.array([0.4, 0.0, 0.0]), np.array([1.5, 0.2, 2.0])
    p_hit = np.array([0.0, 0.0, 1.0]) + v0 * t_hit - [0, 0, g * t_hit**2 / 2]
    times = np.arange(0, 0.5, 1 / 60)
    early, start = times < t_hit, np.array([0.0, 0.0, 1.0])
    positions = np.where(
        early[:, None],
        start + np.outer(times, v0) - np.outer(g * times**2 / 2, [0, 0, 1]),
        p_hit + np.outer(times - t_hit, v1) - np.outer(g * (times - t_hit) ** 2 / 2, [0, 0, 1]),
    )
    noisy = positions + np.random.default_rng(0).normal(0, 0.001, positions.shape)
    found = first_impact(times, noisy, gravity=g)
    assert found is not None
    t, before, after = found
    assert abs(t - t_hit) < 1 / 60
    np.testing.assert_allclose(before, v0 - [0, 0, g * t_hit], atol=0.1)
    np.testing.assert_allclose(after, v1, atol=0.15)
    assert first_impact(times[early], positions[early]) is None  # free flight throughout
    found = 0  # noisier cameras: the threshold grows with the noise the fits show
    for seed in range(40):
        noisy = positions + np.random.default_rng(seed).normal(0, 0.003, positions.shape)
        hit = first_impact(times, noisy, gravity=g)
        found += hit is not None and abs(hit[0] - t_hit) < 1 / 60
    assert found >= 38


def test_a_lost_piece_is_a_skipped_rollout_not_a_failed_run(monkeypatch):
    throw = get_registry().load("skill", "throw")
    real, calls = Perceiver.follow, []

    def lose_the_first(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise PerceptionError("the tracking camera saw 'ball' in 1 of 60 frames")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Perceiver, "follow", lose_the_first)
    with PerceivedSimulator() as sim:
        data = throw.generate(3, 0, simulator=sim)
    assert data.rollout.unique().tolist() == [1, 2]  # the first rollout's rows are missing, the rest are there
    monkeypatch.setattr(Perceiver, "follow", lambda *a, **k: (_ for _ in ()).throw(PerceptionError("lost")))
    with PerceivedSimulator() as sim, pytest.raises(SimulationError, match="skill 'throw': none of the 2 rollouts"):
        throw.generate(2, 0, simulator=sim)


def test_tracking_camera_follows_a_fast_body(tasks, sim):
    task, ctx, action, truth = _launch_rollout(tasks, sim, [0.9, 0.9])
    perceiver = Perceiver(task)
    try:
        wide = default_camera(task)
        track = perceiver.follow(
            ctx, action, truth, task.spec.piece, start=truth.piece.positions[0], fps=60.0, wide=wide
        )
    finally:
        perceiver.close()
    k = np.searchsorted(truth.piece.times, track.times - 1e-9)
    assert len(track.times) >= 0.9 * truth.time * 60
    assert np.median(np.linalg.norm(track.positions - truth.piece.positions[k], axis=1)) < 0.005
    assert float(np.max(np.linalg.norm(truth.piece.velocities, axis=1))) > 1.0  # it did move fast


@pytest.mark.parametrize("skill", ["swing", "hit", "bounce", "slide"])
@pytest.mark.slow
def test_perceived_simulator_gives_skill_data_from_the_camera(skill):
    cls = get_registry().load("skill", skill)
    with PerceivedSimulator() as sim:
        perceived = cls.generate(4, 0, simulator=sim)
    truth = cls.generate(4, 0)
    assert len(perceived) >= 0.75 * len(truth)
    exact = {"hit": [1, 2, 3], "bounce": [2, 3, 4]}.get(skill)  # the inputs copied from the draws, not measured
    if exact:  # one row per rollout: pair each perceived row with the ground-truth row of the same rollout
        pairs = [(i, j) for i in range(len(perceived)) for j in range(len(truth))
                 if torch.equal(perceived.x[i, exact], truth.x[j, exact])]  # fmt: skip
        assert len(pairs) == len(perceived)
        seen, true = perceived.x[[i for i, _ in pairs]], truth.x[[j for _, j in pairs]]
        np.testing.assert_allclose(seen, true, rtol=0.05, atol=0.05)
        ys, yt = perceived.y[[i for i, _ in pairs]], truth.y[[j for _, j in pairs]]
        assert 0.0 < float((ys - yt).norm() / yt.norm()) < 0.1
    # rows at frame times rather than simulated steps: the ground-truth-trained skill predicts them closely
    predicted = torch.as_tensor(cls("pinn").predict(perceived.x.numpy()))
    assert 0.0 < float((predicted - perceived.y).norm() / perceived.y.norm()) < 0.1


def test_skills_train_perception_writes_perception_trained_weights(tmp_path, capsys, monkeypatch):
    import phyplan.pinn

    real = phyplan.pinn.validation_data
    monkeypatch.setattr(phyplan.pinn, "validation_data", lambda cls: real(cls, rollouts=2))
    swing = get_registry().load("skill", "swing")
    monkeypatch.setattr(swing, "weights_dir", tmp_path)  # where the shipped weights would be written
    code = main(
        ["skills", "train", "--skill", "swing", "--variant", "nn", "--perception", "--rollouts", "1", "--steps", "3",
         "--lbfgs-steps", "0"]
    )  # fmt: skip
    assert code == 0
    meta = json.loads((tmp_path / "perception" / "swing-nn.pt.json").read_text())
    assert meta["config"]["training"]["data_source"] == "perception"
    assert not (tmp_path / "swing-nn.pt").exists()  # the ground-truth weights are left alone
    assert swing("nn", data="perception").training["rollouts"] == 1
    assert main(["skills", "eval", "--skill", "swing", "--variant", "nn", "--perception"]) == 0
    assert main(["skills", "eval", "--skill", "swing", "--perception", "--weights", str(tmp_path)]) != 0
    assert "give one" in capsys.readouterr().err


def test_shipped_perception_trained_skills(tasks):
    from phyplan.core.factory import make_simulator

    for skill in ("swing", "throw", "slide", "hit", "bounce"):
        cls = get_registry().load("skill", skill)
        seen, true = cls("pinn", data="perception"), cls("pinn")
        assert seen.training["data_source"] == "perception" and true.training.get("data_source") != "perception"
        assert not torch.equal(seen.net[0].weight, true.net[0].weight)
    with pytest.raises(ValueError, match="data must be one of"):
        cls("pinn", data="camera")
    with pytest.raises(PluginLoadError, match="'data': Input should be 'truth' or 'perception'"):
        make_simulator("skills", data="camera")
    task = tasks["bounce"]
    ctx = task.context(0, 0)
    actions = task.action_space.denormalise(np.random.default_rng(0).uniform(size=(16, task.action_space.dim)))
    with make_simulator("skills") as a, make_simulator("skills", data="perception") as b:
        gap = np.linalg.norm(a.landings(task, ctx, actions) - b.landings(task, ctx, actions), axis=1)
    assert 0.0 < np.median(gap) < 0.05  # close, not the same: skills trained on what a camera saw


def test_perception_plugin_kind_is_listed():
    reg = get_registry()
    assert "color" in reg.ids("perception")
    assert "pybullet-perceived" in reg.ids("simulator")
    assert reg.get("planner", "phyplan-perception").options == {"perception": True}


@pytest.mark.parametrize("name", BUILTIN_TASKS)
@pytest.mark.slow
def test_perception_mode_runs_every_task(tasks, tmp_path, name):
    options = {"samples": 6, "iterations": 3}
    out = tmp_path / name
    records = run(
        RunConfig(
            name,
            "phyplan-perception",
            out,
            contexts=1,
            trials=2,
            planner_options=options,
            log=name == "slide",
            simulator="pybullet",
        )
    )
    assert [r.trial for r in records] == [0, 1]
    truth = tasks[name].context(0, 0)
    assert records[0].goal == list(truth.goal)  # scored on the ground truth
    planner = make_planner("phyplan-perception", load_task(name), **options)
    try:
        planner.start(truth)
        assert planner.context is not None and planner.context.goal != truth.goal
        assert math.dist(planner.context.goal[:2], truth.goal[:2]) < 0.01
    finally:
        planner.close()
    if name == "slide":
        entities = set(
            rr.chunk.RrdReader(out / "recordings" / "context-000" / "trial-01.rrd").store().schema().entity_paths()
        )
        assert {"/camera/scene/rgb", "/camera/scene/depth", "/camera/scene/rgb/detections"} <= entities
        assert {"/world/perceived/goal", "/world/perceived/trajectory", "/metrics/perception_error/goal"} <= entities


def test_a_lost_piece_is_noted_and_not_learned_from(tasks, sim, monkeypatch):
    task = tasks["launch"]
    planner = make_planner("phyplan-perception", task, samples=4, iterations=2)
    try:
        ctx = task.context(0, 0)
        planner.start(ctx)
        action = planner.propose(np.random.default_rng(0))
        (outcome,) = sim.rollout(task, ctx, action)

        def lost(*args, **kwargs):
            raise PerceptionError("camera 'overhead' cannot see 'ball'")

        monkeypatch.setattr(planner.perceiver, "perceive_outcome", lost)
        planner.observe(Observation(action, outcome, task.score(ctx, outcome)))
        assert planner.history == [] and "cannot see 'ball'" in planner.report.notes
    finally:
        planner.close()


class Centre(Perception):
    """A stand-in learned detector: every object at the image centre, 1 m in front of the camera."""

    id = "centre"

    def detect(self, frame, scene, names):
        cam = frame.camera
        point = cam.backproject(np.array([cam.height / 2 - 1]), np.array([cam.width / 2]), np.array([1.0]))[0]
        return {n: Detection(n, point, 1, (0, 0, 1, 1), np.zeros(frame.rgb.shape[:2], bool)) for n in names}


def test_a_perception_plugin_from_another_distribution_is_used(tasks):
    class Plugin:
        @hookimpl
        def phyplan_perceptions(self):
            return [PluginSpec("centre", f"{__name__}:Centre", "test detector")]

    reg = Registry(autoload=False)
    reg.register(Plugin(), name="test-perception")
    detector = make_perception("centre", registry=reg)
    task = tasks["slide"]
    perceiver = Perceiver(task, detector)
    try:
        seen, _ = perceiver.perceive_context(task.context(0, 0))
    finally:
        perceiver.close()
    cam = perceiver.camera
    assert seen.goal[:2] == pytest.approx(tuple(cam.position[:2]), abs=0.01)
