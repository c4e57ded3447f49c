"""Robot execution: inverse kinematics, pick-and-place, the pendulum release, reach errors, and runs with --robot."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path
from typing import ClassVar

import numpy as np
import pybullet as pb
import pytest
import rerun as rr
import yaml

from phyplan.cli import main
from phyplan.core import PluginSpec, Registry, TaskFileError, hookimpl
from phyplan.core.planner import Planner
from phyplan.plugins.simulators.pybullet.robot.arm import HOME, LINKS, SOLVED, Arm
from phyplan.plugins.simulators.pybullet.robot.collision import NoPathError
from phyplan.plugins.simulators.pybullet.robot.executor import ARM_STEP, RECORD_EVERY, TUCK, Executor, _Disturbed
from phyplan.plugins.simulators.pybullet.robot.simulator import RobotSimulator
from phyplan.run.recording import recording_path
from phyplan.run.results import read_results
from phyplan.run.runner import RunConfig, run
from phyplan.taskfile.schema import RobotSpec
from phyplan.taskfile.task import load_task

from .conftest import BUILTIN_TASKS


@pytest.fixture(scope="module")
def robot_sim():
    simulator = RobotSimulator()
    yield simulator
    simulator.close()


def test_ik_reaches_sampled_reachable_poses_within_5mm():
    cid, plan_cid = pb.connect(pb.DIRECT), pb.connect(pb.DIRECT)
    try:
        arm = Arm(RobotSpec(name="arm", position=(0.2, -0.1, 0.1), yaw=0.7), cid, plan_cid)
        rng = np.random.default_rng(1)
        for _ in range(12):
            # a shell in front of the base where a hand pointing down is within the Panda's reach
            heading = 0.7 + rng.uniform(-1.2, 1.2)
            radius, height = rng.uniform(0.3, 0.6), rng.uniform(0.05, 0.5)
            target = np.array([0.2 + radius * math.cos(heading), -0.1 + radius * math.sin(heading), 0.1 + height])
            yaw = arm.neutral_yaw(target) + rng.uniform(-1.5, 1.5)
            q, residual = arm.solve(target, yaw, np.array(HOME))
            assert residual < 5e-3
            # the simulated arm, driven there by position control, holds the hand on the target
            arm.reset(np.array(HOME))
            arm.command(q)
            for _ in range(480):
                pb.stepSimulation(physicsClientId=cid)
            pos, orn = arm.hand()
            assert np.linalg.norm(pos - target) < 5e-3
            down = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
            assert down[2] < -0.999  # the hand points straight down
    finally:
        pb.disconnect(cid)
        pb.disconnect(plan_cid)


def test_warm_solves_converge_with_a_joint_held_at_its_limit():
    """Poses reached with a joint at its limit, each from a seed close by with that joint at the limit: the
    Gauss-Newton steps take the joint out of the step while the step would push it further (clipped back, it
    stalled the others: 22 of these 40 converged, the rest fell back on pybullet's slow solver)."""
    cid, plan_cid = pb.connect(pb.DIRECT), pb.connect(pb.DIRECT)
    try:
        arm = Arm(RobotSpec(name="arm", position=(0.0, 0.0, 0.0)), cid, plan_cid)
        rng = np.random.default_rng(0)
        converged = 0
        for _ in range(40):
            joint = int(rng.integers(0, 7))
            goal = np.array(HOME) + rng.uniform(-0.4, 0.4, 7)
            goal[joint] = arm.lower[joint] if rng.random() < 0.5 else arm.upper[joint]
            pos, orn = arm.pose(goal)
            seed = np.clip(goal + rng.uniform(-0.05, 0.05, 7), arm.lower, arm.upper)
            seed[joint] = goal[joint]
            found = arm._newton(pos, list(orn), seed, SOLVED)
            if found is not None:
                converged += 1
                assert np.linalg.norm(arm.pose(found[0])[0] - pos) < SOLVED
        assert converged >= 35
    finally:
        pb.disconnect(cid)
        pb.disconnect(plan_cid)


@pytest.mark.slow
def test_pick_and_place_of_the_wedge_realises_the_yaw_within_2_degrees(tasks):
    task = tasks["bounce"]
    executor = Executor(task)
    try:
        context = task.context(0, 0)
        for psi in (-3.1, -1.2, 0.4, 2.9):
            done = executor.execute(context, np.array([psi, 1.0]))
            wedge = done.placed["wedge"]
            assert abs(wedge.yaw - psi) < math.radians(2)
            assert done.realised[0] == pytest.approx(wedge.yaw)  # the realised action is the measured yaw
            assert np.linalg.norm(np.subtract(wedge.position, (0, 0, 0.1))) < 5e-3  # set back where it stood
            # the wedge moved with the hand: it turned by psi over the recorded samples
            first, last = done.objects["wedge"][0], done.objects["wedge"][-1]
            assert abs(pb.getEulerFromQuaternion(first[3:])[2]) < 1e-9
            assert abs(pb.getEulerFromQuaternion(last[3:])[2] - psi) < math.radians(2)
    finally:
        executor.close()


def _bob_speed(outcome):
    return float(np.linalg.norm(outcome.tracks["pendulum"].velocities, axis=1).max())


@pytest.mark.parametrize("theta", [math.pi / 12, math.pi / 3])
def test_pendulum_release_by_the_arm_gives_the_directly_set_bob_speed_within_3_percent(tasks, sim, robot_sim, theta):
    task = tasks["launch"]
    context = task.context(0, 0)
    action = np.array([0.6, theta])
    (by_arm,) = robot_sim.rollout(task, context, action)
    (direct,) = sim.rollout(task, context, action)
    assert by_arm.execution.release_time > 1.0  # the arm really did swing it out
    assert abs(_bob_speed(by_arm) / _bob_speed(direct) - 1) < 0.03
    assert abs(by_arm.realised[1] - theta) < math.radians(1)
    assert by_arm.realised[1] != theta  # measured from the bob, not copied from the command


def _bounce_file(tmp_path, **changes):
    data = yaml.safe_load(Path(load_task("bounce").source).read_text())
    for name, position in changes.items():
        for robot in data["robots"]:
            if robot["name"] == name:
                robot["position"] = position
    path = tmp_path / "far.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_an_unreachable_placement_is_rejected_with_a_clear_error(tmp_path):
    path = _bounce_file(tmp_path, wedge_arm=[2.5, 2.5, 0.1])
    with pytest.raises(TaskFileError) as err:
        RobotSimulator().prepare(load_task(path))
    text = str(err.value)
    for part in (str(path), "actions[0].object", "'wedge'", "'psi'", "wedge_arm", "m from the grasp point"):
        assert part in text
    # the runner checks before it writes anything
    out = tmp_path / "out"
    with pytest.raises(TaskFileError):
        run(RunConfig(str(path), "random", out, contexts=1, trials=1, simulator="pybullet-robot"))
    assert not (out / "run.json").exists()


def test_a_base_in_the_pieces_path_is_rejected_with_a_clear_error(tmp_path):
    # bounce's wedge arm on the floor where it stood before: the ball, bounced off the wedge at some yaw, flies
    # straight into its base
    data = yaml.safe_load(Path(load_task("bounce").source).read_text())
    data["robots"][0].update(position=[-0.5, 0.5, 0.1], yaw="-pi/4", mount="floor")
    path = tmp_path / "floor.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TaskFileError) as err:
        RobotSimulator().prepare(load_task(path))
    text = str(err.value)
    for part in (str(path), "robots[0].position", "'wedge_arm'", "'ball' flies", "psi=", "mount: ceiling"):
        assert part in text
    assert "robots[1]" not in text  # the ball's arm stands above its path


def test_robot_specs_are_validated(tmp_path):
    data = yaml.safe_load(Path(load_task("launch").source).read_text())
    data["robots"] = [{"name": "arm", "position": [0.5, 0.5, 0.1]}, {"name": "arm", "position": [0, 1, 0], "mount": 3}]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TaskFileError, match=r"robots\[1\]\.mount"):
        load_task(path)
    data["robots"][1].pop("mount")
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TaskFileError, match=r"robots\[1\]\.name: duplicate robot name 'arm'"):
        load_task(path)
    data.pop("robots")
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TaskFileError, match="lists no robots"):
        RobotSimulator().prepare(load_task(path))
    data["robots"] = [{"name": "arm", "position": [0.5, 0.5, 0.1]}]
    data["actions"].append({"name": "omega", "object": "pendulum", "mode": "release_velocity", "low": 0, "high": 1})
    data["actions"][-1]["unit"] = "rad/s"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(
        TaskFileError, match=r"actions\[2\]\.mode: the arms cannot set 'release_velocity' of 'pendulum'"
    ):
        RobotSimulator().prepare(load_task(path))


class _Learner(Planner):
    """Proposes the middle of the action space and keeps what it observed."""

    id = "learner"
    seen: ClassVar[list[np.ndarray]] = []

    def _propose(self, rng):
        return (self.task.action_space.low + self.task.action_space.high) / 2

    def _observe(self, observation):
        _Learner.seen.append(observation.action)


def _learner_registry(tasks: list[PluginSpec]) -> Registry:
    """A registry of the learner planner, the robot simulator and ``tasks``; the learner has seen nothing yet."""
    reg = Registry(autoload=False, blocked=())

    class Plugin:
        @hookimpl
        def phyplan_planners(self):
            return [PluginSpec("learner", f"{__name__}:_Learner")]

        @hookimpl
        def phyplan_tasks(self):
            return tasks

        @hookimpl
        def phyplan_simulators(self):
            return [PluginSpec("pybullet-robot", "phyplan.plugins.simulators.pybullet.robot.simulator:RobotSimulator")]

    reg.register(Plugin(), name="learner-plugin")
    _Learner.seen.clear()
    return reg


@pytest.mark.slow
def test_the_planner_learns_from_the_realised_action(tmp_path):
    reg = _learner_registry([PluginSpec("slide", "phyplan.plugins.tasks:slide.yaml")])
    (record,) = run(
        RunConfig("slide", "learner", tmp_path / "r", contexts=1, trials=1, simulator="pybullet-robot", log=False),
        registry=reg,
    )
    realised = np.array([record.realised_action[n] for n in ("phi", "theta")])
    assert np.array_equal(_Learner.seen[0], realised)
    assert not np.array_equal(realised, [record.action["phi"], record.action["theta"]])


@pytest.mark.parametrize("task_id", BUILTIN_TASKS)
@pytest.mark.slow
def test_robot_smoke_run(tmp_path, capsys, task_id):
    out = tmp_path / task_id
    argv = ["run", task_id, "--planner", "random", "--robot", "--contexts", "1", "--trials", "1", "--out", str(out)]
    assert main(argv) == 0
    assert json.loads((out / "run.json").read_text())["simulator"] == "pybullet-robot"
    (record,) = read_results(out)
    assert set(record.realised_action) == set(record.action)
    assert all(abs(record.realised_action[k] - v) < 0.02 for k, v in record.action.items())
    assert 0 <= record.max_penetration_m <= 0.005  # measured for every robot trial, in results.jsonl
    assert 0 < record.min_clearance_m <= 0.05
    path = recording_path(out, 0, 0)
    verify = subprocess.run(["rerun", "rrd", "verify", str(path)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    reader = rr.chunk.RrdReader(path)
    entities = set(reader.store().schema().entity_paths())
    task = load_task(task_id)
    for robot in task.spec.robots:
        for link in ("panda_link0", "panda_link4", "panda_hand", "panda_leftfinger"):
            assert f"/world/robots/{robot.name}/{link}" in entities
    assert "/metrics/robot_clearance_m" in entities and "/log/robots" in entities  # and in the recording

    def sim_times(entity):
        chunks = reader.stream().filter(content=entity).to_chunks()
        return np.concatenate(
            [
                c.to_record_batch().column("sim_time").to_numpy().astype(np.int64)
                for c in chunks
                if "sim_time" in c.to_record_batch().schema.names
            ]
        )

    arm = sim_times(f"/world/robots/{task.spec.robots[0].name}/panda_hand")
    piece = sim_times("/world/piece")
    assert arm.min() == 0 and len(arm) > 50  # the arm moves from the start
    assert piece.min() == 0  # the piece is drawn where it waits from the start,
    assert arm.max() >= piece.max() > 0  # and the arms stay in the world until it lands, on the same timeline


# -- one world with contacts: detours, the rod, the flight, no path ---------------------------------------------
def _task_with(tmp_path, task_id, *objects, name="scene.yaml"):
    """``task_id``'s task file with extra fixed boxes: (name, size, position) each."""
    data = yaml.safe_load(Path(load_task(task_id).source).read_text())
    for box, size, position in objects:
        data["objects"].append(
            {"name": box, "type": "box", "size": list(size), "position": [float(v) for v in position], "fixed": True}
        )
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return load_task(path)


@pytest.mark.slow
def test_an_obstacle_on_the_straight_path_makes_the_arm_go_round_it(tmp_path, sim):
    base, action = load_task("bounce"), np.array([0.4, 1.0])
    hands: list[np.ndarray] = []  # where the wedge arm's hand goes on its first motion, with nothing in the way
    executor = Executor(base)
    executor.starts = dict(executor.homes)  # it starts folded (not ready over the wedge): a long reach
    move, step, reaching = executor._move, executor._step, []

    def traced(arm, path, job=None, **kw):  # the other arm works meanwhile
        on = kw["why"] == "reaching above it"
        if on:
            reaching.append(arm)
        try:
            return (yield from move(arm, path, job, **kw))
        finally:
            if on:
                reaching.remove(arm)

    def stepped():
        step()
        if reaching:
            hands.append(reaching[0].hand()[0])

    executor._move, executor._step = traced, stepped  # type: ignore[method-assign]
    try:
        executor.trial(base.context(0, 0), action)
    finally:
        executor.close()
    assert len(hands) > 10
    crate = hands[int(0.6 * len(hands))]  # three fifths of the way there (clear of the folded pose)
    task = _task_with(tmp_path, "bounce", ("crate", (0.06, 0.06, 0.06), crate))
    executor = Executor(task)
    executor.starts = dict(executor.homes)
    try:
        context = task.context(0, 0)
        outcome = executor.trial(context, action)
        done = outcome.execution
        assert "wedge_arm: reaching above it (round crate)" in done.replanned
        assert done.max_penetration_m <= 0.005
        (direct,) = sim.rollout(task, context, action)
        assert np.hypot(*np.subtract(outcome.landing, direct.landing)[:2]) < 0.01
    finally:
        executor.close()


def test_an_arm_whose_straight_path_crosses_the_rod_goes_round_it(tasks):
    executor = Executor(tasks["launch"])
    try:
        executor.trial(tasks["launch"].context(0, 0), np.array([0.5, 0.8]))  # a trial, to leave the world as after one
        executor._begin(tasks["launch"].context(0, 0), np.array([0.5, 0.8]))  # a world restored for a trial
        arm = executor.arms[0]
        arm.reset(np.array(TUCK))
        pendulum = tasks["launch"].spec.object("pendulum")
        middle = np.array(pendulum.pivot) - [0.0, 0.0, pendulum.length / 2]  # halfway down the rod
        across = np.array([middle[1] - arm.base_position[1], arm.base_position[0] - middle[0], 0.0])
        across /= np.linalg.norm(across)  # level, square to the way from the arm's base to the rod
        yaw = arm.neutral_yaw(middle)
        executor._run(executor._joint_move(arm, arm.reach(middle + 0.12 * across, yaw)[0], "to one side of the rod"))
        line = executor._line(arm, middle - 0.12 * across, yaw)
        # the straight line puts the hand through the rod: some waypoint's twin touches the pendulum
        executor._sync_plan()
        hits = [executor._check(arm, arm.solve(*line(s), arm.q)[0]) for s in np.linspace(0.3, 0.9, 13)]
        assert min(h.distance for h in hits) < 0 and "pendulum" in {h.obstacle for h in hits}
        executor._run(executor._move(arm, line, why="passing the rod", free=True))
        assert executor._replanned == ["arm: passing the rod (round pendulum)"]
        assert executor._deepest.distance > -0.005  # measured on the simulated arm, against the rod too
    finally:
        executor.close()


@pytest.mark.parametrize("task_id", ["launch", "bounce"])
@pytest.mark.slow
def test_the_retreating_arm_does_not_disturb_the_flight(tasks, sim, robot_sim, task_id):
    task = tasks[task_id]
    rng = np.random.default_rng(7)
    for c in range(3):
        context, action = task.context(1, c), task.action_space.sample(rng)
        (by_arm,) = robot_sim.rollout(task, context, action)
        (direct,) = sim.rollout(task, context, action)
        done = by_arm.execution
        assert np.hypot(*np.subtract(by_arm.landing, direct.landing)[:2]) < 0.01
        # the releasing arm was still moving in the world after the release: it backed away during the flight
        releasing = {j.arm.name for j in robot_sim.executor(task).jobs if j.releases}
        track = next(t for t in done.arms if t.name in releasing)
        after = done.times >= done.release_time
        hand = track.poses[after, LINKS.index(8), :3]
        assert np.linalg.norm(hand[-1] - hand[0]) > 0.1
        assert done.max_penetration_m <= 0.005 and done.min_clearance_m > 0


def test_a_task_whose_arm_finds_no_path_gets_a_clear_error(tmp_path):
    # a crate over the wedge: the hand cannot get above the wedge to take it
    task = _task_with(tmp_path, "bounce", ("crate", (0.4, 0.4, 0.3), (0.0, 0.0, 0.45)), name="boxed.yaml")
    executor = Executor(task)
    try:
        context = task.context(0, 0)
        outcome = executor.trial(context, np.array([0.4, 1.0]))
        text = outcome.execution.failure
        for part in (str(task.source), "robot 'wedge_arm'", "for 'wedge'", "crate", "Move the robot"):
            assert part in text
        # one failed trial: nothing was released, the piece stays where it started, no action was realised
        assert outcome.landing == context.piece_start and outcome.realised is None
        assert task.score(context, outcome).reward == pytest.approx(0.0)
        assert outcome.execution.release_time == 0.0  # it stopped before its first motion
    finally:
        executor.close()


@pytest.mark.slow
def test_a_run_whose_arm_finds_no_path_records_failed_trials_and_goes_on(tmp_path, capsys):
    task = _task_with(tmp_path, "bounce", ("crate", (0.4, 0.4, 0.3), (0.0, 0.0, 0.45)), name="boxed.yaml")
    out = tmp_path / "run"
    argv = ["run", str(task.source), "--planner", "random", "--robot", "--contexts", "2", "--trials", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    records = read_results(out)
    assert [(r.context, r.trial) for r in records] == [(0, 0), (0, 1), (1, 0), (1, 1)]  # the run went on
    for r in records:
        assert "robot 'wedge_arm'" in r.execution_error and "crate" in r.execution_error
        assert r.reward == pytest.approx(0.0) and not r.success and r.realised_action is None
    assert "4 of 4 trials failed in execution" in capsys.readouterr().out
    verify = subprocess.run(["rerun", "rrd", "verify", str(recording_path(out, 1, 1))], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    # resumed, the failed trials replay to what their records say
    assert main([*argv, "--out", str(out), "--resume"]) == 0
    # and the planner is not shown a trial that was not carried out: no physics was observed
    reg = _learner_registry([])
    config = RunConfig(str(task.source), "learner", tmp_path / "l", contexts=1, trials=2, simulator="pybullet-robot")
    assert [r.execution_error is not None for r in run(config, registry=reg)] == [True, True]
    assert _Learner.seen == []


def test_the_arms_and_the_scene_share_one_world_to_the_landing(tasks, robot_sim):
    task = tasks["bounce"]
    executor = robot_sim.executor(task)
    outcome = executor.trial(task.context(2, 0), np.array([0.3, 0.9]))
    # the piece landed in the arms' own world: its body there is one step (the contact's) on from where the outcome
    # says it touched down, at the speed that step left it
    ball = executor.bodies[task.spec.piece]
    at = np.array(pb.getBasePositionAndOrientation(ball, physicsClientId=executor.cid)[0])
    speed = np.array(pb.getBaseVelocity(ball, physicsClientId=executor.cid)[0])
    assert at - np.array(outcome.landing) == pytest.approx(speed * task.spec.physics.timestep, abs=1e-12)
    assert {a.cid for a in executor.arms} == {executor.cid}
    assert outcome.execution.times[-1] > outcome.execution.release_time + 0.9 * outcome.time  # arms recorded on


def test_the_arms_move_at_their_own_step_and_the_flight_at_the_tasks(tasks, sim, robot_sim):
    task = tasks["bounce"]  # its flight steps at 1/960 s, finer than the arms need
    assert task.spec.physics.timestep < ARM_STEP
    context, action = task.context(2, 1), np.array([-0.2, 1.1])
    (by_arm,) = robot_sim.rollout(task, context, action)
    done = by_arm.execution
    before = np.diff(done.times[done.times < done.release_time])
    assert np.allclose(before, RECORD_EVERY * ARM_STEP)  # samples every RECORD_EVERY steps of the arms' step
    assert np.allclose(np.diff(by_arm.piece.times), task.spec.physics.timestep)  # the flight at the task's step
    (direct,) = sim.rollout(task, context, action)
    assert np.hypot(*np.subtract(by_arm.landing, direct.landing)[:2]) < 0.01


def test_a_trial_does_not_depend_on_the_trials_before_it(tasks, robot_sim):
    task = tasks["bounce"]
    rng = np.random.default_rng(3)
    actions = [task.action_space.sample(rng) for _ in range(3)]
    after_others = [robot_sim.rollout(task, task.context(4, c), a)[0] for c, a in enumerate(actions)][-1]
    fresh = Executor(task)
    try:
        alone = fresh.trial(task.context(4, 2), actions[2])
    finally:
        fresh.close()
    assert alone.landing == after_others.landing  # bitwise


def test_a_tool_set_down_rests_level_where_it_was_commanded(tasks, robot_sim):
    task = tasks["bounce"]
    executor = robot_sim.executor(task)
    action = np.array([0.5, 0.8])
    outcome = executor.trial(task.context(0, 1), action)
    wedge = executor.bodies["wedge"]
    pos, orn = pb.getBasePositionAndOrientation(wedge, physicsClientId=executor.cid)
    commanded = executor._target(next(j for j in executor.jobs if j.name == "wedge"), action)[0]
    assert abs(pos[2] - commanded[2]) < 5e-5  # the hand's sag is not left in the scene
    assert np.hypot(*np.subtract(pos[:2], commanded[:2])) < 5e-4  # servoed onto its target by the hand
    roll, pitch, _ = pb.getEulerFromQuaternion(orn)
    assert abs(roll) < 1e-9 and abs(pitch) < 1e-9
    assert outcome.execution.placed["wedge"].position == pos


def test_an_action_on_a_type_the_arms_cannot_hold_is_a_clear_error(monkeypatch):
    from phyplan.taskfile.schema import ObjectBase

    # a type whose spec declares no grip (as a plugin's own type may) is only an obstacle
    task = load_task("bounce")
    monkeypatch.setattr(type(task.spec.object("wedge")), "grip_width", ObjectBase.grip_width)
    with pytest.raises(TaskFileError) as err:
        Executor(task)
    text = str(err.value)
    for part in (str(task.source), "actions[0].object", "cannot hold 'wedge' (a wedge)", "sphere"):
        assert part in text


@pytest.mark.parametrize(
    "spec",
    [
        RobotSpec(name="turned", position=(0.3, 0.2, 0.1), yaw=2.0),
        RobotSpec(name="hanging", position=(-0.3, -0.3, 1.1), yaw=0.7, mount="ceiling"),
    ],
)
def test_a_warm_solve_reaches_position_and_orientation_by_gauss_newton_steps(spec, monkeypatch):
    """A waypoint solved from the one before needs no call of pybullet's slow solver, on any base (pybullet gives a
    fixed base's Jacobian in the base's frame)."""
    cid, plan_cid = pb.connect(pb.DIRECT), pb.connect(pb.DIRECT)
    try:
        arm = Arm(spec, cid, plan_cid)
        q0 = np.array(HOME)
        p0, o0 = arm.pose(q0)
        target = p0 + np.array([0.01, -0.008, 0.006])
        orn = pb.multiplyTransforms([0, 0, 0], o0, [0, 0, 0], pb.getQuaternionFromEuler([0.02, -0.03, 0.05]))[1]
        calls = []
        slow = pb.calculateInverseKinematics
        monkeypatch.setattr(pb, "calculateInverseKinematics", lambda *a, **k: calls.append(1) or slow(*a, **k))
        q, residual = arm.solve(target, orn, q0)
        assert calls == []
        pos, got = arm.pose(q)
        assert residual < SOLVED and np.linalg.norm(pos - target) < SOLVED
        turned = (
            np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
            @ np.array(pb.getMatrixFromQuaternion(got)).reshape(3, 3).T
        )
        assert np.linalg.norm(turned - turned.T) / (2 * math.sqrt(2)) < 1e-4  # rad: the angle, small (the skew part)
    finally:
        pb.disconnect(cid)
        pb.disconnect(plan_cid)


def test_an_arm_whose_job_comes_later_waits_ready_at_its_approach(tasks, robot_sim):
    executor = robot_sim.executor(tasks["bridge"])  # the bridge is placed first, then the pendulum is swung
    job = next(j for j in executor.jobs if j.kind == "pendulum")
    assert executor.jobs.index(job) > 0 and job.arm is not None
    approach, _ = executor._approached(job, job.grasp_flip)
    np.testing.assert_array_equal(executor.starts[job.arm.name], approach)
    assert not np.array_equal(executor.starts[job.arm.name], np.array(TUCK))


def test_a_motion_blocked_by_a_folding_arm_starts_once_the_fold_has_left_its_way(tasks, robot_sim):
    """Bounce (seed 0, context 4): the wedge arm's fold goes round the wedge, through the ball's way to its release;
    the ball's carry starts as soon as, checked at the times it reaches each waypoint, the fold is clear of it,
    not once the fold has ended (then it started 0.4 s before the wedge arm came to rest)."""
    task = tasks["bounce"]
    rng = np.random.default_rng(0)
    action = [task.action_space.sample(rng) for _ in range(6)][5]
    execution = robot_sim.executor(task).trial(task.context(0, 4), action).execution
    assert execution.replanned and not execution.failure
    times = np.array(execution.times)[1:]
    before = times <= execution.release_time
    moving = {a.name: np.abs(np.diff(a.poses[:, -1, :3], axis=0)).max(axis=1) > 1e-5 for a in execution.arms}
    ball_starts = times[moving["ball_arm"] & before].min()
    wedge_stops = times[moving["wedge_arm"] & before].max()
    assert ball_starts + 0.5 < wedge_stops
    assert execution.max_penetration_m < 5e-3


def test_the_arms_of_two_jobs_work_at_the_same_time(tasks, sim, robot_sim):
    """Bridge: the bob is raised while the bridge is carried (each motion planned against where the other arm's
    motions will have taken it and what it carries), a second sooner than one job after another, no arm in
    anything, and the landing is the directly set action's."""
    task, context, action, executor, outcome = _trial(tasks, robot_sim, "bridge", 1, 5)
    done = outcome.execution
    assert not done.failure and not done.replanned
    times = np.array(done.times)[1:]
    before = times <= done.release_time
    flange = LINKS.index(7)  # the wrist's flange: the fingers open before the release
    moving = {a.name: np.abs(np.diff(a.poses[:, flange, :3], axis=0)).max(axis=1) > 1e-5 for a in done.arms}
    bob_raised = times[moving["arm"] & before].max()  # the pendulum's arm holds still from here to the release
    bridge_moves = times[moving["bridge_arm"] & before]
    assert bob_raised < bridge_moves.max() - 0.5 and times[moving["arm"] & before].min() < bridge_moves.min() + 0.1
    assert done.max_penetration_m < 5e-3
    (direct,) = sim.rollout(task, context, action)
    assert np.hypot(*np.subtract(outcome.landing, direct.landing)[:2]) < 0.01
    one_by_one = executor._carry_out(action, executor._begin(context, action), together=False)
    assert one_by_one.execution.release_time > done.release_time + 1.0


def test_arms_that_find_no_path_together_work_one_job_after_another(tasks, robot_sim, monkeypatch):
    """A trial whose arms find no path working at the same time is carried out again from the start, one job
    after another: the same trial as one carried out so, and its record says why."""
    task = tasks["bridge"]
    context, action = task.context(0, 1), task.action_space.sample(np.random.default_rng(5))
    executor = robot_sim.executor(task)
    one_by_one = executor._carry_out(action, executor._begin(context, action), together=False)
    raise_bob = Executor._raise_bob

    def blocked_together(self, job, action):
        if self._order:  # the arms work together
            raise NoPathError("task.yaml: robot 'arm' finds no collision-free path (in the bridge's way)")
        return (yield from raise_bob(self, job, action))

    monkeypatch.setattr(Executor, "_raise_bob", blocked_together)
    outcome = executor.trial(context, action)
    assert not outcome.execution.failure
    assert outcome.execution.replanned == (
        "one job after another (together: robot 'arm' finds no collision-free path (in the bridge's way))",
    )
    assert outcome.landing == one_by_one.landing
    assert outcome.execution.release_time == one_by_one.execution.release_time


def _trial(tasks, robot_sim, name: str, context: int, seed: int):
    """A robot trial of task ``name`` in ``context`` of seed 0, of the first action drawn from ``seed``: the task,
    the context, the action, the executor and the outcome."""
    task = tasks[name]
    ctx, action = task.context(0, context), task.action_space.sample(np.random.default_rng(seed))
    executor = robot_sim.executor(task)
    return task, ctx, action, executor, executor.trial(ctx, action)


def test_the_release_does_not_wait_for_an_arm_folding_away(tasks, sim, robot_sim):
    """Bridge (seed 0, context 0): the bridge arm is still folding away when the bob is let go and folds on through
    the flight, clear of it: the release comes sooner than when it waits for every arm, and the landing is the
    directly set action's."""
    task, context, action, executor, outcome = _trial(tasks, robot_sim, "bridge", 0, 0)
    done = outcome.execution
    assert not done.failure and not done.replanned
    flange = LINKS.index(7)
    bridge_arm = next(a for a in done.arms if a.name == "bridge_arm")
    moving = np.abs(np.diff(bridge_arm.poses[:, flange, :3], axis=0)).max(axis=1) > 1e-5
    assert np.array(done.times)[1:][moving].max() > done.release_time + 0.2  # it folds on after the release
    (direct,) = sim.rollout(task, context, action)
    assert np.hypot(*np.subtract(outcome.landing, direct.landing)[:2]) < 0.01
    waited = executor._carry_out(action, executor._begin(context, action), together=True, wait=True)
    assert waited.execution.release_time > done.release_time + 0.2


def test_an_arm_that_would_fold_into_the_flight_makes_the_release_wait(tasks, robot_sim):
    """Bounce (seed 0, context 0): the wedge arm, folding on after the release, touches the ball in flight; the
    trial is carried out again with the release waiting for every arm, and its record says why."""
    task = tasks["bounce"]
    context, action = task.context(0, 0), task.action_space.sample(np.random.default_rng(0))
    executor = robot_sim.executor(task)
    with pytest.raises(_Disturbed, match="'wedge_arm' touched 'ball' in the flight"):
        executor._carry_out(action, executor._begin(context, action), together=True)
    waited = executor._carry_out(action, executor._begin(context, action), together=True, wait=True)
    outcome = executor.trial(context, action)
    why = "the release waited for every arm ('wedge_arm' touched 'ball' in the flight)"
    assert outcome.execution.replanned[0] == why
    assert outcome.landing == waited.landing
    assert outcome.execution.release_time == waited.execution.release_time
