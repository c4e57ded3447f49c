"""Declarative training data for a learned skill: a scene for the fine simulator and what to measure in it.

A skill sets ``source = Rollouts("my_data.yaml", measure={"s": "distance", "v": "speed"})``. Each rollout draws
the skill's inputs uniformly in their ranges: the time input is where the piece's track is read (``samples``
times per rollout), every other input is an action or a latent parameter of the scene with the same name. The
outputs are measured on the track at those times, relative to where the scene placed the piece
(:data:`MEASURES`); past the end of a rollout the piece is at rest where it stopped. ``at="steps"`` reads the
track at ``samples`` of its own steps (or a camera's frames) drawn at random instead, those within the time
input's range kept.

The scene is a mapping (or a YAML file beside the skill's module) with a task file's ``objects``, ``piece``,
``actions``, ``latents`` and optional ``landing`` surfaces, ``ignore_collisions`` and ``physics``.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from phyplan.core.errors import PhyPlanError, TaskFileError
from phyplan.core.types import Track
from phyplan.pinn.data import data_task as scene
from phyplan.pinn.data import observed, rollouts
from phyplan.taskfile.safeyaml import load_yaml
from phyplan.taskfile.scene import place

if TYPE_CHECKING:
    from phyplan.core.task import Task
    from phyplan.pinn.dataset import Dataset
    from phyplan.pinn.skill import NetworkSkill

#: what a measurement reads from the piece's displacement ``d`` (n, 3) and velocity ``v`` (n, 3) since its start
MEASURES: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "distance": lambda d, v: np.linalg.norm(d[:, :2], axis=1),  # horizontal distance travelled
    "speed": lambda d, v: np.linalg.norm(v[:, :2], axis=1),  # horizontal speed
    "x": lambda d, v: d[:, 0],
    "y": lambda d, v: d[:, 1],
    "z": lambda d, v: d[:, 2],
    "vx": lambda d, v: v[:, 0],
    "vy": lambda d, v: v[:, 1],
    "vz": lambda d, v: v[:, 2],
}
SCENE_KEYS = {"objects", "piece", "actions", "latents", "landing", "ignore_collisions", "physics"}


@dataclass(frozen=True)
class Rollouts:
    """Training data from fine-simulator rollouts of ``scene``, measured at ``samples`` random times each.

    ``measure`` maps each output of the skill to a :data:`MEASURES` name, or to a function of (displacement,
    velocity) arrays that returns one value per row. ``at`` is ``"times"`` (uniform random times in the time
    input's range, read at the nearest step or frame) or ``"steps"`` (random steps of the track)."""

    scene: str | Path | Mapping[str, Any]
    measure: Mapping[str, str | Callable[[np.ndarray, np.ndarray], np.ndarray]]
    samples: int = 20
    at: Literal["times", "steps"] = "times"
    _tasks: dict[str, Task] = field(default_factory=dict, init=False, compare=False, repr=False)

    def task(self, skill: type[NetworkSkill]) -> Task:
        """The data scene as a task, checked against the skill's declaration."""
        if skill.id not in self._tasks:
            self._tasks[skill.id] = self._build(skill)
        return self._tasks[skill.id]

    def _build(self, skill: type[NetworkSkill]) -> Task:
        who = f"skill {skill.id!r}"
        spec, where = self.scene, f"{who}'s data scene"
        if not isinstance(spec, Mapping):
            path = Path(spec)
            if not path.is_absolute():  # beside the skill's module
                module = sys.modules.get(skill.__module__)
                path = Path(getattr(module, "__file__", "") or ".").parent / path
            spec, where = load_yaml(path, "data scene"), str(path)
            if not isinstance(spec, Mapping):
                raise TaskFileError(where, [("", f"expected a mapping with {sorted(SCENE_KEYS)}")], "data scene")
        extra = set(spec) - SCENE_KEYS
        if extra:
            problem = f"unknown keys {sorted(extra)}; a data scene has {sorted(SCENE_KEYS)}"
            raise TaskFileError(where, [("", problem)], "data scene")
        if skill.time_input is None:
            raise PhyPlanError(f"{who}: Rollouts measures tracks over time, so the skill needs a time_input")
        if self.at not in ("times", "steps"):
            raise PhyPlanError(f"{who}: Rollouts.at is 'times' or 'steps', not {self.at!r}")
        bad = [o for o in skill.outputs if o not in self.measure]
        bad += [o for o, m in self.measure.items() if isinstance(m, str) and m not in MEASURES]
        if bad or set(self.measure) - set(skill.outputs):
            raise PhyPlanError(
                f"{who}: Rollouts.measure must map each output {list(skill.outputs)} to one of {sorted(MEASURES)} "
                f"or a function; got {dict(self.measure)}"
            )
        t_hi = skill.input_ranges[skill.time_input][1]
        task = scene(
            "data_" + re.sub(r"[^a-z0-9_]", "_", skill.id.lower()),
            list(spec["objects"]),
            spec["piece"],
            list(spec.get("actions", [])),
            latents=list(spec.get("latents", [])),
            landing=list(spec.get("landing", [])),
            ignore=[tuple(p) for p in spec.get("ignore_collisions", [])],
            physics={"max_time": t_hi + 0.01, **spec.get("physics", {})},
        )
        known = set(task.action_space.names) | {lat.name for lat in task.spec.latents}
        missing = [n for n in skill.inputs if n != skill.time_input and n not in known]
        if missing:
            raise PhyPlanError(
                f"{who}: inputs {missing} are neither actions nor latents of its data scene ({where}); each input "
                f"besides {skill.time_input!r} names one of {sorted(known)}"
            )
        return task

    def generate(
        self,
        skill: type[NetworkSkill],
        n: int,
        rng: np.random.Generator,
        ranges: Mapping[str, tuple[float, float]],
        seed: int,
        simulator: Any,
    ) -> Dataset:
        """``n`` rollouts with inputs drawn from ``rng`` within ``ranges``, each read at ``samples`` times."""
        from phyplan.pinn.dataset import Dataset

        task = self.task(skill)
        time = skill.time_input
        assert time is not None
        draws = {k: rng.uniform(*ranges[k], n) for k in skill.inputs if k != time}
        actions = np.stack([draws[a] for a in task.action_space.names], axis=1)
        latent_names = [lat.name for lat in task.spec.latents if lat.name in draws]
        settings = [{k: float(draws[k][i]) for k in latent_names} for i in range(n)] if latent_names else None
        outcomes = rollouts(task, actions, settings, simulator=simulator)
        base = task.context(0, 0)
        xs, ys, ids = [], [], []
        for i, o in enumerate(outcomes):
            if o is None:  # a camera that lost the piece
                continue
            start = np.asarray(place(task, base, actions[i], need_latents=False)[task.spec.piece].position)
            tr = o.piece
            if self.at == "steps":
                k = rng.integers(0, len(tr.times), self.samples)
                k = k[tr.times[k] <= ranges[time][1]]
                t, d, v = tr.times[k], tr.positions[k] - start, tr.velocities[k]
            else:
                t, d, v = _read(tr, start, rng.uniform(*ranges[time], self.samples), observed(simulator))
            x = np.stack([t if k == time else np.full(len(t), draws[k][i]) for k in skill.inputs], axis=1)
            m = {o_: MEASURES[f] if isinstance(f, str) else f for o_, f in self.measure.items()}
            xs.append(x)
            ys.append(np.stack([m[name](d, v) for name in skill.outputs], axis=1))
            ids.append(np.full(len(t), i))
        return Dataset.of(xs, ys, ids, n, seed)


def _read(track: Track, start: np.ndarray, t: np.ndarray, seen: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The times actually read (a simulated step, or a camera's nearest frame), and the piece's displacement from
    ``start`` and velocity there; past the track's end the piece rests where it stopped."""
    if seen:
        k = np.abs(track.times[None, :] - t[:, None]).argmin(axis=1)
        t = np.where(t <= track.times[-1], track.times[k], t)
    else:
        dt = track.times[1] - track.times[0]
        t = np.round(t / dt) * dt
        k = np.minimum(np.round(t / dt).astype(int), len(track.times) - 1)
    after = (t > track.times[-1])[:, None]
    d = track.positions[k] - start
    v = np.where(after, 0.0, track.velocities[k])
    return t, d, v
