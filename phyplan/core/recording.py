"""Rerun recordings of real trials: one ``.rrd`` file per trial, replayable in the Rerun viewer.

Layout: ``DIR/recordings/context-CCC/trial-KK.rrd``. Every file holds the scene, the piece's trajectory on
the ``sim_time`` timeline, the goal, the action, and the reward and regret of the context's trials so far on
the ``trial`` timeline, under the blueprint below. All trials of a context share one recording id, so the
viewer shows a whole context as one recording when given its files together.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from phyplan.core.scene import WEDGE_TRIANGLES, Placed, goal_boxes, place, wedge_vertices, yaw_quaternion
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome, PlanReport, Score

APPLICATION_ID = "phyplan"
RECORDINGS = "recordings"

# entity paths
WORLD = "world"
SCENE = "world/scene"
PIECE = "world/piece"
TRAJECTORY = "world/trajectory"
LANDING = "world/landing"
GOAL = "world/goal"
CANDIDATES = "world/plan/candidates"
PREDICTED = "world/plan/predicted"
CHAIN_LANDING = "world/plan/chain_landing"  # the skill chain's predicted landing of the executed action
PERCEIVED = "world/perceived"  # what the planner's camera made of the world, beside the truth
CAMERA = "camera"  # the planner's camera frames: rgb, depth, detected boxes
PLANNER = "planner"  # what a planner considered that has no place in the 3D world
METRICS = "metrics"
LOG = "log"


def recording_path(directory: str | Path, context: int, trial: int) -> Path:
    return Path(directory) / RECORDINGS / f"context-{context:03d}" / f"trial-{trial:02d}.rrd"


def _rot(yaw: float, v: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def blueprint() -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=f"/{WORLD}", name="scene"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"/{METRICS}", name="reward and regret"),
                rrb.TextLogView(origin=f"/{LOG}", name="trials"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class TrialRecorder:
    """Writes the recording of each real trial of a run."""

    def __init__(self, directory: str | Path, run_id: str, task: Task):
        self.directory = Path(directory)
        self.run_id = run_id
        self.task = task

    def record(
        self,
        context: Context,
        trial: int,
        action: np.ndarray,
        outcome: Outcome,
        score: Score,
        history: Sequence[tuple[float, float]],
        report: PlanReport | None = None,
        plan_seconds: float | None = None,
        predicted: dict[str, Any] | None = None,
    ) -> Path:
        """Write ``trial``'s recording; ``history`` is (reward, regret) for trials 0..trial of the context."""
        import rerun as rr

        path = recording_path(self.directory, context.index, trial)
        path.parent.mkdir(parents=True, exist_ok=True)
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{self.run_id}-context{context.index}")
        rec.save(path, default_blueprint=blueprint())
        rec.send_recording_name(f"{self.task.id} · context {context.index} · trial {trial}")
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # with robot execution, the scene is where the arms left it and its rollout starts at their release
        execution = outcome.execution
        start = float(execution.release_time) if execution is not None else 0.0
        placed = execution.placed if execution is not None else place(self.task, context, action, need_latents=False)
        for name, obj in placed.items():
            if name != self.task.spec.piece:
                self._log_object(rec, name, obj, outcome, start)
        self._log_piece(rec, placed[self.task.spec.piece], outcome, start)
        if execution is not None:
            execution.log_to(rec)
        gx, gy, gz = context.goal
        rec.log(GOAL, rr.Points3D([[gx, gy, gz]], radii=0.01, colors=[[220, 40, 40]], labels=["goal"]), static=True)

        rec.set_time("trial", sequence=trial)
        rec.log(TRAJECTORY, rr.LineStrips3D([outcome.piece.positions], radii=0.003, colors=[[30, 90, 220]]))
        rec.log(
            LANDING,
            rr.Points3D([outcome.landing], radii=0.012, colors=[[40, 180, 40] if score.success else [240, 140, 0]]),
        )
        for k, (reward, regret) in enumerate(history):
            rec.set_time("trial", sequence=k)
            rec.log(f"{METRICS}/reward", rr.Scalars(reward))
            rec.log(f"{METRICS}/regret", rr.Scalars(regret))
        rec.set_time("trial", sequence=trial)
        if plan_seconds is not None:
            rec.log(f"{METRICS}/plan_seconds", rr.Scalars(plan_seconds))
        if predicted and "landing" in predicted:  # the skill chain's prediction of this action (the trial record's)
            rec.log(
                CHAIN_LANDING,
                rr.Points3D([predicted["landing"]], radii=0.01, colors=[[240, 200, 0]], labels=["skill chain"]),
            )
            rec.log(f"{METRICS}/chain_predicted_reward", rr.Scalars(predicted["reward"]))
            for q in predicted["out_of_range"]:
                rec.log(
                    LOG,
                    rr.TextLog(
                        f"skill {q['skill']}: {q['input']} = {q['value']:.4g} outside its training range "
                        f"{q['range']} (extrapolated)",
                        level=rr.TextLogLevel.WARN,
                    ),
                )
        if report is not None:
            self._log_report(rec, report, context)
            if report.perception:
                self._log_perception(rec, report.perception, context, outcome)
        act = ", ".join(
            f"{p.name}={v:.4g} {p.unit}" for p, v in zip(self.task.action_space.params, action, strict=True)
        )
        if outcome.realised is not None:
            done = zip(self.task.action_space.params, outcome.realised, strict=True)
            act += " (realised by the robots: " + ", ".join(f"{p.name}={v:.4g}" for p, v in done) + ")"
        x, y = outcome.landing[:2]
        hidden = ", ".join(f"{k}={v:.3g}" for k, v in context.latents.items())
        rec.log(
            LOG,
            rr.TextLog(
                f"trial {trial}: {act} -> {outcome.event.value} at ({x:.3f}, {y:.3f}),"
                f" reward {score.reward:.3f}, {'in the goal' if score.success else 'missed'}"
                + (f" [hidden: {hidden}]" if hidden else ""),
                level=rr.TextLogLevel.INFO,
            ),
        )
        rec.flush()
        rec.disconnect()
        return path

    def _log_perception(self, rec: Any, perception: Any, context: Context, outcome: Outcome) -> None:
        """The camera's frames (the scene, and the rollout's last frame), the detected boxes, and the perceived goal,
        piece and track beside the true ones, with their errors (m)."""
        import rerun as rr

        spec = self.task.spec
        truth = {spec.goal: np.array(context.goal), spec.piece: np.array(context.piece_start)}
        for label, seen in perception.items():
            frame = seen.frame
            rec.log(f"{CAMERA}/{label}/rgb", rr.Image(frame.rgb))
            rec.log(f"{CAMERA}/{label}/depth", rr.DepthImage(frame.depth, meter=1.0))
            names = sorted(seen.detections)
            if names:
                boxes = [seen.detections[n].box for n in names]
                rec.log(
                    f"{CAMERA}/{label}/rgb/detections",
                    rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYXY, labels=names),
                )
            if label == "scene":
                for name in names:
                    found = seen.detections[name].position
                    rec.log(f"{PERCEIVED}/{name}", rr.Points3D([found], radii=0.008, colors=[[250, 0, 250]]))
                    if name in truth:
                        error = float(np.hypot(*(found[:2] - truth[name][:2])))
                        rec.log(f"{METRICS}/perception_error/{name}", rr.Scalars(error))
            elif seen.track is not None:
                rec.log(
                    f"{PERCEIVED}/trajectory",
                    rr.LineStrips3D([seen.track.positions], radii=0.002, colors=[[250, 0, 250]]),
                )
                landing = seen.track.positions[-1]
                error = float(np.hypot(*(landing[:2] - np.array(outcome.landing[:2]))))
                rec.log(f"{METRICS}/perception_error/landing", rr.Scalars(error))

    def _log_report(self, rec: Any, report: PlanReport, context: Context) -> None:
        """What the planner considered: its candidates' predicted landings by value, its prediction, its GP."""
        import rerun as rr

        known = np.isfinite(report.values)
        if report.landings is not None:
            known &= np.isfinite(report.landings).all(axis=1)
        if report.landings is not None and known.any():
            v = np.clip(report.values[known], -1.0, 1.0)
            shade = ((v - v.min()) / max(float(v.max() - v.min()), 1e-9))[:, None]
            colors = (shade * np.array([40, 200, 40]) + (1 - shade) * np.array([90, 90, 90])).astype(np.uint8)
            rec.log(CANDIDATES, rr.Points3D(report.landings[known], radii=0.004, colors=colors))
        elif known.any():  # no landings to show: the value distribution over the candidates
            rec.log(f"{PLANNER}/candidate_values", rr.BarChart(np.sort(report.values[known])[::-1]))
        for name, image in report.images.items():
            rec.log(f"{PLANNER}/view/{name}", rr.Image(image))
        if report.notes:
            rec.log(LOG, rr.TextLog(f"planner: {report.notes}", level=rr.TextLogLevel.WARN))
        if report.predicted is not None:
            rec.log(PREDICTED, rr.LineStrips3D([report.predicted.piece.positions], radii=0.003, colors=[[240, 140, 0]]))
        if math.isfinite(report.predicted_reward):
            rec.log(f"{METRICS}/predicted_reward", rr.Scalars(report.predicted_reward))
        for name, value in report.scalars.items():
            rec.log(f"{METRICS}/{name}", rr.Scalars(value))
        for name, value in report.latents.items():
            rec.log(f"{METRICS}/latents/{name}/estimate", rr.Scalars(value))
            if name in context.latents:
                rec.log(f"{METRICS}/latents/{name}/truth", rr.Scalars(context.latents[name]))

    def _log_piece(self, rec: Any, piece: Placed, outcome: Outcome, start: float = 0.0) -> None:
        import rerun as rr

        spec = piece.spec
        color = [list(spec.color)]
        if spec.type == "sphere":
            shape = rr.Ellipsoids3D(half_sizes=[[spec.radius] * 3], colors=color, fill_mode="solid")
        elif spec.type == "cylinder":
            shape = rr.Cylinders3D(lengths=[spec.height], radii=[spec.radius], colors=color, fill_mode="solid")
        else:
            shape = rr.Boxes3D(half_sizes=[[s / 2 for s in spec.size]], colors=color, fill_mode="solid")
        rec.log(PIECE, shape, static=True)
        self._animate(rec, PIECE, outcome.piece.times + start, outcome.piece.positions)

    @staticmethod
    def _animate(rec: Any, entity: str, times: np.ndarray, positions: np.ndarray) -> None:
        import rerun as rr

        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn("sim_time", duration=times)],
            columns=rr.Transform3D.columns(translation=positions),
        )

    def _log_object(self, rec: Any, name: str, obj: Placed, outcome: Outcome, start: float = 0.0) -> None:
        import rerun as rr

        spec, path = obj.spec, f"{SCENE}/{name}"
        color = [list(spec.color)]
        pos, q = list(obj.position), [yaw_quaternion(obj.yaw)]
        if spec.type == "plane":
            rec.log(
                path,
                rr.Boxes3D(centers=[[0, 0, pos[2] - 0.005]], half_sizes=[[3, 3, 0.005]], colors=color),
                static=True,
            )
        elif spec.type == "box":
            rec.log(
                path,
                rr.Boxes3D(
                    centers=[pos],
                    half_sizes=[[s / 2 for s in spec.size]],
                    quaternions=q,
                    colors=color,
                    fill_mode="solid",
                ),
                static=True,
            )
        elif spec.type == "sphere":
            rec.log(
                path,
                rr.Ellipsoids3D(centers=[pos], half_sizes=[[spec.radius] * 3], colors=color, fill_mode="solid"),
                static=True,
            )
        elif spec.type == "cylinder":
            rec.log(
                path,
                rr.Cylinders3D(
                    centers=[pos], lengths=[spec.height], radii=[spec.radius], colors=color, fill_mode="solid"
                ),
                static=True,
            )
        elif spec.type == "wedge":
            verts = _rot(obj.yaw, wedge_vertices(spec.size, spec.incline)) + np.array(pos)
            rec.log(
                path,
                rr.Mesh3D(vertex_positions=verts, triangle_indices=WEDGE_TRIANGLES, albedo_factor=list(spec.color)),
                static=True,
            )
        elif spec.type == "goal":
            boxes = goal_boxes(spec.size, spec.thickness, spec.wall_height)
            rec.log(
                path,
                rr.Boxes3D(
                    centers=[np.add(pos, c) for c, _ in boxes],
                    half_sizes=[h for _, h in boxes],
                    colors=color,
                    fill_mode="solid",
                ),
                static=True,
            )
        elif spec.type == "pendulum":
            rec.log(f"{path}/pivot", rr.Points3D([pos], radii=0.006, colors=color), static=True)
            rec.log(
                f"{path}/bob",
                rr.Boxes3D(half_sizes=[[spec.bob_size / 2] * 3], colors=color, fill_mode="solid"),
                static=True,
            )
            track = outcome.tracks.get(name)
            if track is not None:
                self._animate(rec, f"{path}/bob", track.times + start, track.positions)
                rod = np.stack([np.broadcast_to(pos, track.positions.shape), track.positions], axis=1)
                rec.send_columns(
                    f"{path}/rod",
                    indexes=[rr.TimeColumn("sim_time", duration=track.times + start)],
                    columns=rr.LineStrips3D.columns(strips=list(rod)),
                )
