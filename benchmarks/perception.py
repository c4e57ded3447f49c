"""Perception: how well the task cameras and the colour detector see, and what perception costs PhyPlan (Table I).

1. Position error of the goal and the piece (median, 95th percentile, m) against the ground truth over many contexts
   of every task, with each task's camera as declared (noiseless) and with sensor noise added.
2. Error along perceived trajectories (camera fps): position and velocity (central differences) against the
   simulator's track at the same instants, over random actions.
3. Frames per second of render + detect at 320×240 (the task cameras' resolution), and each part's time.
4. Skill training data from a tracking camera (``pybullet-perceived``) against the same rollouts' ground truth:
   seconds per rollout, and how far the perceived rows are from the physics: the relative L2 of the skill trained on
   ground truth on the perceived rows against on the ground-truth rows of the same rollouts.
   Then the shipped skills trained on perceived tracks against those trained on ground truth: relative L2 on held-out
   ground-truth rollouts (in range and just outside), pinn and nn (the paper's skill-accuracy figure).
5. Table I: regret after each trial for PhyPlan without perception (``phyplan``), with it (``phyplan-perception``:
   goal, piece and tracks perceived, skills trained on perceived tracks), and the ablation between them (perceived
   states, skills trained on ground truth), on the same seeded contexts.

    python benchmarks/perception.py [--contexts 50] [--error-contexts 100] [--tasks launch ...] [--parts table ...]
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from phyplan.core import Studio, make_simulator
from phyplan.perception import Perceiver, default_camera
from phyplan.perception.calibration import Camera
from phyplan.perception.detection import Frame
from phyplan.run.runner import RunConfig, run
from phyplan.run.stats import mean_ci
from phyplan.taskfile.task import load_task

TASKS = ("launch", "slide", "bounce", "bridge")
PARTS = ("positions", "trajectories", "speed", "skills", "table")
#: Table I's rows: (label, planner, options)
ROWS = (
    ("phyplan (no perception)", "phyplan", {}),
    ("phyplan-perception", "phyplan-perception", {}),
    ("perceived states, truth-trained skills", "phyplan-perception", {"skill_data": "truth"}),
)
NOISE = {"depth_noise": 0.002, "pixel_noise": 3.0}  # 2 mm depth, 3/255 RGB


def positions(tasks: list[str], contexts: int) -> None:
    """Goal and piece position errors over ``contexts`` contexts per task, clean and noisy camera."""
    print("task | camera | goal median m | goal p95 m | piece median m | piece p95 m")
    for name in tasks:
        task = load_task(name)
        for label, noise in (("clean", {}), ("noisy", NOISE)):
            perceiver = Perceiver(task, camera=replace(default_camera(task), **noise))
            goal, piece = [], []
            for c in range(contexts):
                truth = task.context(0, c)
                seen, _ = perceiver.perceive_context(truth, key=(c,))
                goal.append(math.dist(seen.goal[:2], truth.goal[:2]))
                piece.append(math.dist(seen.piece_start, truth.piece_start))
            perceiver.close()
            cells = [f"{np.median(e):.4f} | {np.percentile(e, 95):.4f}" for e in (goal, piece)]
            print(f"{name} | {label} | " + " | ".join(cells), flush=True)


def trajectories(tasks: list[str], rollouts: int) -> None:
    """Perceived tracks against the truth at the same instants, over random actions."""
    print(
        "task | frames | position median m | position p95 m | moving frames | speed median m/s | "
        "velocity error median m/s | p95 m/s | relative median"
    )
    sim = make_simulator("pybullet")
    for name in tasks:
        task = load_task(name)
        perceiver = Perceiver(task)
        rng = np.random.default_rng(7)
        pos_err, vel_err, speeds, frames = [], [], [], 0
        for i in range(rollouts):
            ctx = task.context(1, i)
            action = task.action_space.denormalise(rng.random(task.action_space.dim))
            (truth,) = sim.rollout(task, ctx, action)
            try:
                outcome, seen = perceiver.perceive_outcome(ctx, action, truth, key=(i,))
            except Exception as exc:  # a piece that leaves the view: counted, not hidden
                print(f"{name}: rollout {i}: {exc}")
                continue
            track, frames = outcome.piece, frames + seen.frames
            k = np.searchsorted(truth.piece.times, track.times - 1e-9)
            pos_err += list(np.linalg.norm(track.positions - truth.piece.positions[k], axis=1))
            vel_err += list(np.linalg.norm(track.velocities - truth.piece.velocities[k], axis=1))
            speeds += list(np.linalg.norm(truth.piece.velocities[k], axis=1))
        perceiver.close()
        moving = np.array(speeds) > 0.05  # velocity errors where the piece moves (at rest they are trivially small)
        v_err, v = np.array(vel_err)[moving], np.array(speeds)[moving]
        print(
            f"{name} | {frames} | {np.median(pos_err):.4f} | {np.percentile(pos_err, 95):.4f} | {moving.sum()} | "
            f"{np.median(v):.3f} | {np.median(v_err):.3f} | {np.percentile(v_err, 95):.3f} | "
            f"{np.median(v_err / v):.1%}",
            flush=True,
        )
    sim.close()


def speed(tasks: list[str], frames: int) -> None:
    """Render + detect frames per second at each task camera's resolution (median of per-frame times)."""
    print("task | resolution | render ms | detect ms | render+detect frames/s")
    for name in tasks:
        task = load_task(name)
        perceiver = Perceiver(task)
        spec, cam = task.spec, perceiver.camera
        perceiver.snapshot(task.context(0, 0))  # builds the detector's colour table
        with make_simulator("pybullet") as sim, sim.studio(task) as studio:
            studio.stage(task.context(0, 0))
            render, detect = time_frames(studio, perceiver, cam, [spec.goal, spec.piece], frames)
        perceiver.close()
        r, d = statistics.median(render), statistics.median(detect)
        print(f"{name} | {cam.width}x{cam.height} | {r * 1e3:.1f} | {d * 1e3:.1f} | {1 / (r + d):.0f}", flush=True)


def time_frames(studio: Studio, perceiver: Perceiver, cam: Camera, names: list[str], frames: int) -> tuple[list, list]:
    """Seconds to render each of ``frames`` frames of the staged scene, and to detect ``names`` in it."""
    render, detect = [], []
    for _ in range(frames):
        t0 = time.perf_counter()
        rgb, depth = studio.capture(cam)
        t1 = time.perf_counter()
        frame = Frame(cam, rgb, depth)
        t2 = time.perf_counter()
        perceiver.detector.detect(frame, perceiver.scene, names)
        t3 = time.perf_counter()
        render.append(t1 - t0)
        detect.append(t3 - t2)
    return render, detect


def skills(rollouts: int) -> None:
    """Perceived training data against the truth, then the shipped skills trained on each, on held-out truth."""
    from phyplan.cli import _network_skills
    from phyplan.pinn import SHIPPED_VARIANTS, relative_l2, validation_data
    from phyplan.plugins.simulators.pybullet.perceived import PerceivedSimulator

    head = "skill | rollouts | rows truth | rows perceived | s/rollout truth | s/rollout perceived"
    print(f"{head} | truth-trained pinn rel L2 on perceived / on truth rows")
    for cls in _network_skills(None):
        t0 = time.perf_counter()
        truth = cls.generate(rollouts, 0)
        t1 = time.perf_counter()
        with PerceivedSimulator() as sim:
            seen = cls.generate(rollouts, 0, simulator=sim)
        t2 = time.perf_counter()
        model = cls("pinn")  # trained on ground truth: how well it predicts each set of rows
        how = f"{relative_l2(model, seen):.2e} / {relative_l2(model, truth):.2e}"
        cells = [cls.id, str(rollouts), str(len(truth)), str(len(seen))]
        cells += [f"{(t1 - t0) / rollouts:.3f}", f"{(t2 - t1) / rollouts:.3f}", how]
        print(" | ".join(cells), flush=True)
    print()

    print("skill | variant | trained on | rollouts | val rel L2 | extrap rel L2")
    for cls in _network_skills(None):
        validation, extrapolation = validation_data(cls)
        for variant in SHIPPED_VARIANTS:
            for data in ("truth", "perception"):
                skill = cls(variant, data=data)
                cells = [cls.id, variant, data, str(skill.training.get("rollouts", 0))]
                cells += [f"{relative_l2(skill, validation):.2e}", f"{relative_l2(skill, extrapolation):.2e}"]
                print(" | ".join(cells), flush=True)


def table(tasks: list[str], contexts: int, trials: int, seed: int) -> None:
    """Table I: PhyPlan with and without perception, regret after each trial, same contexts."""
    head = [f"regret@{k}" for k in range(1, trials + 1)]
    print(" | ".join(["task", "planner", "C", *head, f"success@{trials}", "plan s", "adapt s", "wall s"]))
    with tempfile.TemporaryDirectory() as tmp:
        for name in tasks:
            final = {}
            for i, (label, planner, options) in enumerate(ROWS):
                t0 = time.perf_counter()
                records = run(RunConfig(name, planner, Path(tmp) / f"{name}-{i}", contexts=contexts, trials=trials,
                                        seed=seed, log=False, planner_options=options,
                                        simulator="pybullet"))  # fmt: skip
                wall = time.perf_counter() - t0
                cells = []
                for k in range(trials):
                    mean, ci = mean_ci([r.regret for r in records if r.trial == k])
                    cells.append(f"{mean:.3f} ± {ci:.3f}")
                final[label] = statistics.mean(r.regret for r in records if r.trial == trials - 1)
                solved = statistics.mean(r.solved for r in records if r.trial == trials - 1)
                plan = statistics.median(r.plan_seconds for r in records)
                adapt = statistics.median(r.adapt_seconds for r in records)
                row = [name, label, str(contexts), *cells, f"{solved:.0%}", f"{plan:.3f}", f"{adapt:.3f}"]
                print(" | ".join([*row, f"{wall:.0f}"]), flush=True)
            base = final[ROWS[0][0]]
            gaps = ", ".join(f"{label} {final[label] - base:+.3f}" for label, _, _ in ROWS[1:])
            print(f"{name}: regret@{trials} minus no perception: {gaps}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--error-contexts", type=int, default=100, help="contexts per task for the position errors")
    ap.add_argument("--rollouts", type=int, default=10, help="random actions per task for the trajectory errors")
    ap.add_argument("--frames", type=int, default=50, help="frames per task for the speed")
    ap.add_argument("--data-rollouts", type=int, default=50, help="rollouts per skill for the training-data errors")
    ap.add_argument("--contexts", type=int, default=50, help="contexts per task for Table I")
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="which measurements (default all)")
    args = ap.parse_args()
    if "positions" in args.parts:
        positions(args.tasks, args.error_contexts)
        print()
    if "trajectories" in args.parts:
        trajectories(args.tasks, args.rollouts)
        print()
    if "speed" in args.parts:
        speed(args.tasks, args.frames)
        print()
    if "skills" in args.parts:
        skills(args.data_rollouts)
        print()
    if "table" in args.parts:
        table(args.tasks, args.contexts, args.trials, args.seed)


if __name__ == "__main__":
    main()
