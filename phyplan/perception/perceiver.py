"""The perception step: what a planner (or a skill's data generator) learns about the world through a camera.

:class:`Perceiver` stands between the world and its user. It films the scene through a simulator's
:class:`~phyplan.core.simulator.Studio` (the start of a context, or a finished rollout replayed at the camera's frame
rate from the rollout's tracks) and hands only the frames to a perception plugin; the positions, tracks and
velocities it returns are what the user gets. Scoring stays on the ground truth; only what the user sees is
perceived.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from phyplan.core.errors import PerceptionError
from phyplan.core.factory import make_simulator
from phyplan.core.simulator import Simulator, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context, Outcome, Track
from phyplan.perception.calibration import Camera
from phyplan.perception.camera import default_camera, floor_and_top, following_camera
from phyplan.perception.detection import Detection, Frame, Perception, appearances, differentiate, make_perception

_NOISE_STREAM = 0x7E1E


@dataclass(frozen=True, eq=False)
class Seen:
    """One perception step, for logging: the frame shown to the detector and what it found."""

    frame: Frame
    detections: dict[str, Detection]
    track: Track | None = None  # the piece's perceived track, when a rollout was filmed
    frames: int = 1


class Perceiver:
    """Films a task's world with one camera and perceives it with a perception plugin (``"color"`` by default).

    The world is drawn by the :class:`~phyplan.core.simulator.Studio` of the simulator plugin ``renderer``."""

    def __init__(
        self,
        task: Task,
        perception: str | Perception = "color",
        *,
        camera: Camera | None = None,
        seed: int = 0,
        renderer: str = "pybullet",
    ):
        self.task = task
        self.detector = make_perception(perception) if isinstance(perception, str) else perception
        self.camera = camera if camera is not None else default_camera(task)
        self.scene = appearances(task)
        self.seed = int(seed)
        self.renderer = renderer
        self._simulator: Simulator | None = None
        self._studio: Studio | None = None

    def _rng(self, key: Sequence[int]) -> np.random.Generator:
        return np.random.default_rng([_NOISE_STREAM, self.seed, *[int(k) for k in key]])

    def _stage(self, context: Context, action: np.ndarray | None) -> Studio:
        if self._studio is None:
            simulator = make_simulator(self.renderer)
            try:
                self._studio = simulator.studio(self.task)
            except BaseException:
                simulator.close()
                raise
            self._simulator = simulator
        self._studio.stage(context, action)
        return self._studio

    # -- filming ------------------------------------------------------------------------------------------------
    def snapshot(self, context: Context, *, camera: Camera | None = None, key: Sequence[int] = ()) -> Frame:
        """One frame of the scene at the start of ``context``, before anything moves."""
        cam = camera or self.camera
        rgb, depth = self._stage(context, None).capture(cam, self._rng(key))
        return Frame(cam, rgb, depth, 0.0)

    def _frame_indices(self, outcome: Outcome, rate: float, final_only: bool = False) -> np.ndarray:
        """Indices into the rollout's steps of the frames a camera at ``rate`` takes (``math.inf``: every step),
        its last moment always included."""
        times = outcome.piece.times
        if final_only:
            return np.array([len(times) - 1])
        if math.isinf(rate):
            return np.arange(len(times))
        wanted = np.arange(0.0, outcome.time + 1e-9, 1.0 / rate)
        return np.unique(np.append(np.searchsorted(times, wanted - 1e-9).clip(0, len(times) - 1), len(times) - 1))

    def _replay(self, studio: Studio, outcome: Outcome, picks: np.ndarray) -> Iterator[float]:
        """Re-pose the staged world at each picked step of a finished rollout (from its tracks); yields its time."""
        piece, times = self.task.spec.piece, outcome.piece.times
        for k in picks:
            at = {name: tr.positions[min(k, len(tr.positions) - 1)] for name, tr in outcome.tracks.items()}
            studio.pose({piece: outcome.piece.positions[k], **at})
            yield float(times[k])

    def film(
        self,
        context: Context,
        action: np.ndarray,
        outcome: Outcome,
        *,
        camera: Camera | None = None,
        fps: float | None = None,
        key: Sequence[int] = (),
        final_only: bool = False,
    ) -> list[Frame]:
        """Frames of a finished rollout at ``fps`` (default: the camera's; ``math.inf``: every simulated step),
        its last moment always included, re-posed from the rollout's tracks."""
        cam = camera or self.camera
        picks = self._frame_indices(outcome, cam.fps if fps is None else fps, final_only)
        rng = self._rng(key)
        frames = []
        studio = self._stage(context, action)
        for time in self._replay(studio, outcome, picks):
            rgb, depth = studio.capture(cam, rng)
            frames.append(Frame(cam, rgb, depth, time))
        return frames

    def follow(
        self,
        context: Context,
        action: np.ndarray,
        outcome: Outcome,
        name: str,
        *,
        start: np.ndarray,
        fps: float,
        wide: Camera,
        view: float = 0.6,
        size: tuple[int, int] = (160, 120),
        noise: tuple[float, float] = (0.0, 0.0),
        key: Sequence[int] = (),
    ) -> Track:
        """The track of body ``name`` as a tracking camera films it: each frame aimed where the body is expected
        from its last two sightings (the first at ``start``, where the experimenter set it up), ``view`` metres
        across. A frame that loses the body is followed by one from the ``wide`` camera to find it again.

        Only the aim uses the past frames' detections; positions come from this frame's pixels and calibration."""
        floor, _ = floor_and_top(self.task)
        rng = self._rng(key)
        times: list[float] = []
        points: list[np.ndarray] = []
        aim, lost = np.asarray(start, dtype=np.float64), False
        picks = self._frame_indices(outcome, fps)
        studio = self._stage(context, action)
        for time in self._replay(studio, outcome, picks):
            if len(points) >= 2:
                aim = points[-1] + (points[-1] - points[-2]) / (times[-1] - times[-2]) * (time - times[-1])
            elif points:
                aim = points[-1]
            if lost:
                cam = wide
            else:
                cam = following_camera(aim, floor=floor, fps=fps, view=view, width=size[0], height=size[1])
            cam = replace(cam, depth_noise=noise[0], pixel_noise=noise[1])
            rgb, depth = studio.capture(cam, rng)
            found = self.detector.detect(Frame(cam, rgb, depth, time), self.scene, [name])
            lost = name not in found
            if not lost:
                times.append(time)
                points.append(found[name].position)
        if len(points) < 2:
            raise PerceptionError(f"the tracking camera saw {name!r} in {len(points)} of {len(picks)} frames")
        return differentiate(np.array(times), np.array(points))

    # -- perceiving ---------------------------------------------------------------------------------------------
    def perceive_context(self, context: Context, *, key: Sequence[int] = ()) -> tuple[Context, Seen]:
        """The context as the camera sees it: goal and piece from one frame, the initial distance between them.

        The returned :class:`Seen` also holds the tools (the objects actions move) wherever the camera sees them."""
        spec = self.task.spec
        frame = self.snapshot(context, key=key)
        found = self.detector.locate(frame, self.scene, [spec.goal, spec.piece])
        tools = [n for n in dict.fromkeys(a.object for a in spec.actions) if n not in found]
        found.update(self.detector.detect(frame, self.scene, tools))  # tools where seen: logged, not needed
        goal_xy, piece = found[spec.goal].position[:2], found[spec.piece].position
        goal = (float(goal_xy[0]), float(goal_xy[1]), float(spec.object(spec.goal).z))  # its height is in the task
        start = (float(piece[0]), float(piece[1]), float(piece[2]))
        seen = replace(
            context.public(),
            goal=goal,
            piece_start=start,
            init_distance=float(math.hypot(goal[0] - start[0], goal[1] - start[1])),
        )
        return seen, Seen(frame, found)

    def perceive_outcome(
        self,
        context: Context,
        action: np.ndarray,
        outcome: Outcome,
        *,
        track: bool = True,
        camera: Camera | None = None,
        fps: float | None = None,
        key: Sequence[int] = (),
    ) -> tuple[Outcome, Seen]:
        """The rollout as the camera saw it: the piece's track (``track``; else only where it came to land) and the
        tracks of the other moving bodies that it saw, velocities by numerical differentiation."""
        piece = self.task.spec.piece
        frames = self.film(context, action, outcome, camera=camera, fps=fps, key=key, final_only=not track)
        seen_track: Track | None = None
        tracks: dict[str, Track] = {}
        if track:
            seen_track = self.detector.track(frames, self.scene, piece)
            for name in outcome.tracks:
                try:
                    tracks[name] = self.detector.track(frames, self.scene, name)
                except PerceptionError:
                    continue  # out of view or hidden: a camera does not see everything
        last = self.detector.detect(frames[-1], self.scene, [piece])
        if piece in last:
            landing = last[piece].position
        elif seen_track is not None:
            landing = seen_track.positions[-1]
        else:  # not seen where it stopped: film the whole rollout for its last sighting
            return self.perceive_outcome(context, action, outcome, track=True, camera=camera, fps=fps, key=key)
        if seen_track is None:
            seen_track = Track(np.array([frames[-1].time]), landing[None].copy(), np.zeros((1, 3)))
        perceived = replace(
            outcome,
            piece=seen_track,
            landing=(float(landing[0]), float(landing[1]), float(landing[2])),
            tracks=tracks,
        )
        return perceived, Seen(frames[-1], last, seen_track, len(frames))

    def close(self) -> None:
        if self._studio is not None:
            self._studio.close()
            self._studio = None
        if self._simulator is not None:
            self._simulator.close()
            self._simulator = None
        self.detector.close()
