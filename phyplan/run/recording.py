"""Rerun recordings of real trials: one ``.rrd`` file per trial, replayable in the Rerun viewer.

Layout: ``DIR/recordings/context-CCC/trial-KK.rrd``. Every file holds the scene, the piece's trajectory on
the ``sim_time`` timeline, the goal, the action, and the reward and regret of the context's trials so far on
the ``trial`` timeline. All trials of a context share one recording id, so the viewer shows a whole context as
one recording when given its files together. What every trial would repeat is written once and shared:
the viewer layout in ``DIR/recordings/blueprint.rbl`` (one per run; Rerun applies a blueprint file to every
recording of its application id), and a robot's meshes in ``context-CCC/assets.rrd`` (static data of the
context's recording id). :func:`recording_files` lists what to open together.

A recording is written under a temporary name, read back (a truncated file, from a kill or a full disk, fails), and
renamed, so a killed run never leaves half a file under the final name; beside it ``trial-KK.rrd.sha256`` holds its
checksum, which a resumed run checks (:func:`recording_ok`) to re-record any trial whose file is missing, truncated
or altered.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from phyplan.core.errors import ResultsError
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome, PerceptionStep, PlanReport, Score
from phyplan.core.weights import atomic_write
from phyplan.taskfile.scene import WEDGE_TRIANGLES, Placed, goal_boxes, place, wedge_vertices, yaw_quaternion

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
BLUEPRINT_FILE = "blueprint.rbl"
FLUSH_SECONDS = 20.0  # far above any trial's write time; reached only when Rerun's file writer has died
ASSETS_FILE = "assets.rrd"

# The viewer's time-series panels: metrics of like scales share one, so that a count of model evaluations (~10²)
# does not flatten rewards (0-1). A metric goes to the first panel whose test accepts its name under /metrics.
METRIC_PANELS: tuple[tuple[str, Any], ...] = (
    ("reward and regret", lambda n: n in ("reward", "regret", "predicted_reward", "gp_mean", "gp_std")),
    ("latent estimates", lambda n: n.startswith("latents/")),
    ("perception error (m)", lambda n: n.startswith("perception_error/")),
    ("seconds", lambda n: n.endswith("_seconds")),
    ("planner", lambda n: True),
)


def recording_path(directory: str | Path, context: int, trial: int) -> Path:
    return Path(directory) / RECORDINGS / f"context-{context:03d}" / f"trial-{trial:02d}.rrd"


def _checksum_path(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _temporary(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def _readable(path: Path) -> bool:
    """Whether Rerun reads ``path`` as a whole recording (its footer and every message present)."""
    import rerun as rr

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # "no footer": a truncated file
            return bool(rr.chunk.RrdReader(path).recordings())
    except Exception:
        return False


def finish_recording(rec: Any, stream: Any, path: Path) -> bytes:
    """The bytes of the recording ``rec`` logged into the in-memory ``stream`` (``rec.binary_stream()``).

    Rerun never writes the file itself: a file writer that fails (a full disk) can leave its flush and disconnect
    waiting for ever, so PhyPlan writes the bytes (:func:`publish_recording`) and handles the error."""
    try:
        rec.flush(timeout_sec=FLUSH_SECONDS)
        rec.disconnect()
        data = stream.read(flush=False)
    except (RuntimeError, TimeoutError) as exc:
        raise ResultsError(f"{path}: Rerun could not finish the recording ({exc})") from None
    return data or b""


def publish_recording(data: bytes, path: Path) -> None:
    """Write the recording ``data`` to ``path``: a temporary file, read back whole, its checksum beside it, renamed.

    A file that cannot be written whole (a full disk) is a ResultsError, and no file is left."""
    temporary = _temporary(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(temporary, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if not _readable(temporary):
            raise OSError(f"the {len(data)} bytes written do not read back as a whole recording")
        digest = f"{hashlib.sha256(data).hexdigest()} {len(data)}\n".encode()
        atomic_write(_checksum_path(path), lambda fh: fh.write(digest))
        os.replace(temporary, path)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        raise ResultsError(
            f"{path}: cannot write the recording ({exc.strerror or exc}); the trial's result is saved, and "
            "--resume writes the recording again"
        ) from None


def recording_ok(path: Path) -> bool:
    """Whether ``path`` is a complete recording: present, and matching the checksum written with it."""
    try:
        want = _checksum_path(path).read_text().split()
        data = path.read_bytes()
    except (OSError, UnicodeDecodeError):
        return False
    return len(want) == 2 and want == [hashlib.sha256(data).hexdigest(), str(len(data))]
def recording_files(directory: str | Path, context: int | None = None, trial: int | None = None) -> list[Path]:
    """The files to open together for a run's recordings (all, one context's, or one trial's): the trials, their
    contexts' shared assets, and the run's blueprint."""
    root = Path(directory) / RECORDINGS
    contexts = f"context-{context:03d}" if context is not None else "context-*"
    trials = sorted(root.glob(f"{contexts}/" + (f"trial-{trial:02d}.rrd" if trial is not None else "trial-*.rrd")))
    assets = [p / ASSETS_FILE for p in dict.fromkeys(t.parent for t in trials) if (p / ASSETS_FILE).exists()]
    layout = [root / BLUEPRINT_FILE] if trials and (root / BLUEPRINT_FILE).exists() else []
    return [*assets, *trials, *layout]


def metric_panel(name: str) -> str:
    """The :data:`METRIC_PANELS` panel of the metric ``/metrics/<name>``."""
    return next(title for title, accepts in METRIC_PANELS if accepts(name))


def _rot(yaw: float, v: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return v @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def blueprint(metrics: Iterable[str] = ("reward", "regret")) -> Any:
    """The viewer layout: the 3D scene; one time-series panel per :data:`METRIC_PANELS` group that ``metrics``
    (names under ``/metrics``) fill; the trial log."""
    import rerun.blueprint as rrb

    names = sorted(set(metrics))
    panels = []
    for title, _ in METRIC_PANELS:
        mine = [n for n in names if metric_panel(n) == title]
        if mine:
            contents = [f"+ /{METRICS}/{n}" for n in mine]
            panels.append(rrb.TimeSeriesView(origin=f"/{METRICS}", contents=contents, name=title))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=f"/{WORLD}", name="scene"),
            rrb.Vertical(*panels, rrb.TextLogView(origin=f"/{LOG}", name="trials")),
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
        self._metrics: set[str] = set()  # every /metrics name logged, for the blueprint's panels
        self._laid_out: set[str] | None = None  # the metrics the blueprint file was written for

    def _scalar(self, rec: Any, name: str, value: float) -> None:
        import rerun as rr

        rec.log(f"{METRICS}/{name}", rr.Scalars(value))
        self._metrics.add(name)

    def _write_blueprint(self) -> None:
        """(Re)write the run's blueprint file when the logged metrics changed (once per run in practice)."""
        if self._laid_out == self._metrics:
            return
        path = self.directory / RECORDINGS / BLUEPRINT_FILE
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        blueprint(self._metrics).save(APPLICATION_ID, tmp)
        os.replace(tmp, path)
        self._laid_out = set(self._metrics)

    def _write_assets(self, path: Path, recording_id: str, execution: Any) -> None:
        """A context's shared static data (a robot's meshes), written once beside its trials."""
        import rerun as rr

        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        stream = rr.binary_stream(rec)
        execution.log_assets(rec)
        publish_recording(finish_recording(rec, stream, path), path)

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
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsError(f"{path.parent}: cannot write the recording ({exc.strerror or exc})") from None
        recording_id = f"{self.run_id}-context{context.index}"
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        stream = rr.binary_stream(rec)  # the layout is the run's blueprint file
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
        if execution is not None and hasattr(execution, "log_assets"):  # static meshes: the context's assets file
            if not (path.parent / ASSETS_FILE).exists():
                self._write_assets(path.parent / ASSETS_FILE, recording_id, execution)
            execution.log_to(rec, meshes=False)
        elif execution is not None:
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
            self._scalar(rec, "reward", reward)
            self._scalar(rec, "regret", regret)
        rec.set_time("trial", sequence=trial)
        if plan_seconds is not None:
            self._scalar(rec, "plan_seconds", plan_seconds)
        if predicted and "landing" in predicted:  # the skill chain's prediction of this action (the trial record's)
            rec.log(
                CHAIN_LANDING,
                rr.Points3D([predicted["landing"]], radii=0.01, colors=[[240, 200, 0]], labels=["skill chain"]),
            )
            self._scalar(rec, "chain_predicted_reward", predicted["reward"])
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
        publish_recording(finish_recording(rec, stream, path), path)
        self._write_blueprint()
        return path

    def _log_perception(
        self, rec: Any, perception: Mapping[str, PerceptionStep], context: Context, outcome: Outcome
    ) -> None:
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
                        self._scalar(rec, f"perception_error/{name}", error)
            elif seen.track is not None:
                rec.log(
                    f"{PERCEIVED}/trajectory",
                    rr.LineStrips3D([seen.track.positions], radii=0.002, colors=[[250, 0, 250]]),
                )
                landing = seen.track.positions[-1]
                error = float(np.hypot(*(landing[:2] - np.array(outcome.landing[:2]))))
                self._scalar(rec, "perception_error/landing", error)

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
            self._scalar(rec, "predicted_reward", report.predicted_reward)
        for name, value in report.scalars.items():
            self._scalar(rec, name, value)
        for name, value in report.latents.items():
            self._scalar(rec, f"latents/{name}/estimate", value)
            if name in context.latents:
                self._scalar(rec, f"latents/{name}/truth", context.latents[name])

    def _log_piece(self, rec: Any, piece: Placed, outcome: Outcome, start: float = 0.0) -> None:
        draw(rec, PIECE, piece, None, start, local=True)
        _animate(rec, PIECE, outcome.piece.times + start, outcome.piece.positions)

    def _log_object(self, rec: Any, name: str, obj: Placed, outcome: Outcome, start: float = 0.0) -> None:
        draw(rec, f"{SCENE}/{name}", obj, outcome.tracks.get(name), start)


# -- how each object type is drawn ----------------------------------------------------------------------------------
def _animate(rec: Any, entity: str, times: np.ndarray, positions: np.ndarray) -> None:
    import rerun as rr

    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn("sim_time", duration=times)],
        columns=rr.Transform3D.columns(translation=positions),
    )


def _at(placed: Placed, local: bool, turned: bool = False) -> dict[str, Any]:
    """Where a shape is drawn: nowhere (``local``: in its entity's own frame, moved by a transform), or at the
    placed position (and ``turned`` by its yaw)."""
    if local:
        return {}
    at: dict[str, Any] = {"centers": [list(placed.position)]}
    if turned:
        at["quaternions"] = [yaw_quaternion(placed.yaw)]
    return at


def _static(shape: Any) -> Any:
    """A drawer for an object that is drawn once: ``shape(rr, placed, local)`` is its archetype."""

    def draw(rec: Any, path: str, placed: Placed, track: Any, start: float, local: bool = False) -> None:
        import rerun as rr

        rec.log(path, shape(rr, placed, local), static=True)

    return draw


def _plane(rr: Any, placed: Placed, local: bool) -> Any:
    z = placed.position[2]
    return rr.Boxes3D(centers=[[0, 0, z - 0.005]], half_sizes=[[3, 3, 0.005]], colors=[list(placed.spec.color)])


def _box(rr: Any, placed: Placed, local: bool) -> Any:
    spec = placed.spec
    half = [[s / 2 for s in spec.size]]
    return rr.Boxes3D(half_sizes=half, colors=[list(spec.color)], fill_mode="solid", **_at(placed, local, True))


def _sphere(rr: Any, placed: Placed, local: bool) -> Any:
    spec = placed.spec
    half = [[spec.radius] * 3]
    return rr.Ellipsoids3D(half_sizes=half, colors=[list(spec.color)], fill_mode="solid", **_at(placed, local))


def _cylinder(rr: Any, placed: Placed, local: bool) -> Any:
    spec = placed.spec
    return rr.Cylinders3D(
        lengths=[spec.height], radii=[spec.radius], colors=[list(spec.color)], fill_mode="solid", **_at(placed, local)
    )


def _wedge(rr: Any, placed: Placed, local: bool) -> Any:
    spec = placed.spec
    verts = wedge_vertices(spec.size, spec.incline)
    if not local:
        verts = _rot(placed.yaw, verts) + np.array(list(placed.position))
    return rr.Mesh3D(vertex_positions=verts, triangle_indices=WEDGE_TRIANGLES, albedo_factor=list(spec.color))


def _goal(rr: Any, placed: Placed, local: bool) -> Any:
    spec = placed.spec
    boxes = goal_boxes(spec.size, spec.thickness, spec.wall_height)
    origin = (0.0, 0.0, 0.0) if local else list(placed.position)
    return rr.Boxes3D(
        centers=[np.add(origin, c) for c, _ in boxes],
        half_sizes=[h for _, h in boxes],
        colors=[list(spec.color)],
        fill_mode="solid",
    )


def _pendulum(rec: Any, path: str, placed: Placed, track: Any, start: float, local: bool = False) -> None:
    """The pivot, the bob (animated from its track) and the rod between them."""
    import rerun as rr

    spec, pos, color = placed.spec, list(placed.position), [list(placed.spec.color)]
    rec.log(f"{path}/pivot", rr.Points3D([pos], radii=0.006, colors=color), static=True)
    bob = rr.Boxes3D(half_sizes=[[spec.bob_size / 2] * 3], colors=color, fill_mode="solid")
    rec.log(f"{path}/bob", bob, static=True)
    if track is not None:
        _animate(rec, f"{path}/bob", track.times + start, track.positions)
        rod = np.stack([np.broadcast_to(pos, track.positions.shape), track.positions], axis=1)
        rec.send_columns(
            f"{path}/rod",
            indexes=[rr.TimeColumn("sim_time", duration=track.times + start)],
            columns=rr.LineStrips3D.columns(strips=list(rod)),
        )


#: object type -> how a recording draws it: ``draw(rec, path, placed, track, start, local=False)`` logs the object
#: at entity ``path`` (``track``: its motion, or None; ``start``: when its rollout starts on ``sim_time``; ``local``:
#: in the entity's own frame, for the piece, which is moved by a transform). A new object type is one entry.
DRAWERS: dict[str, Any] = {
    "plane": _static(_plane),
    "box": _static(_box),
    "sphere": _static(_sphere),
    "cylinder": _static(_cylinder),
    "wedge": _static(_wedge),
    "goal": _static(_goal),
    "pendulum": _pendulum,
}


def draw(rec: Any, path: str, placed: Placed, track: Any, start: float, local: bool = False) -> None:
    """Log one object with its type's entry of :data:`DRAWERS`; an object type without one is left out, with a
    warning (a recording shows what it can)."""
    drawer = DRAWERS.get(placed.spec.type)
    if drawer is None:
        warnings.warn(f"the recording has no drawing for object type {placed.spec.type!r}", stacklevel=2)
        return
    drawer(rec, path, placed, track, start, local)
