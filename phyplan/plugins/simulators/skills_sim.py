"""The coarse simulator: a task's skill chain, composed from the skill plugins, for a whole batch of actions.

Each skill in the task's ``skills`` list moves the batch on in one vectorised pass (see
:meth:`phyplan.core.Skill.compose`); the geometry comes from the task spec. Latent parameters come from the
context: pass ``context.with_latents(estimates)`` to condition the prediction on estimates; a context without
them uses the task file's nominal values.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import torch

from phyplan.core.compose import PieceBatch, World
from phyplan.core.errors import SimulationError
from phyplan.core.factory import make_skill
from phyplan.core.registry import get_registry
from phyplan.core.simulator import Simulator
from phyplan.core.skill import Skill
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track


class SkillsSimulator(Simulator):
    """Composes the skill networks of a task's chain. ``variant`` picks the skills' weights (pinn or nn)."""

    id = "skills"
    fidelity = "coarse"

    def __init__(self, variant: str = "pinn"):
        self.variant = variant
        self._skills: dict[str, Skill] = {}

    def skill(self, skill_id: str) -> Skill:
        if skill_id not in self._skills:
            cls = get_registry().load("skill", skill_id)
            takes_variant = "variant" in inspect.signature(cls.__init__).parameters  # learned skills do
            self._skills[skill_id] = make_skill(skill_id, **({"variant": self.variant} if takes_variant else {}))
        return self._skills[skill_id]

    def _run(self, task: Task, context: Context, actions: np.ndarray, record: bool) -> tuple[World, PieceBatch]:
        if not task.spec.skills:
            raise SimulationError(
                f"task {task.id!r} declares no skill chain (`skills:`); the coarse simulator needs one"
            )
        world = World(task, context, actions)
        batch = PieceBatch.start(world, record=record)
        for skill in [self.skill(s) for s in task.spec.skills]:
            rows = np.nonzero(~batch.done)[0]
            if len(rows) == 0:
                break
            skill.compose(world, batch, rows)
        rest = np.nonzero(~batch.done)[0]
        if len(rest):  # the chain ended in mid-air or on a surface it had no skill for
            event = np.where(batch.contact[rest] != "", LandingEvent.CONTACT.value, LandingEvent.TIMEOUT.value)
            batch.land(rest, batch.position[rest], LandingEvent.CONTACT, batch.contact[rest])
            batch.event[rest] = event
        late = batch.time > task.spec.physics.max_time  # the fine simulator would have stopped it there
        batch.time[late] = task.spec.physics.max_time
        batch.event[late] = LandingEvent.TIMEOUT.value
        return world, batch

    def landings(self, task: Task, context: Context, actions: Any) -> np.ndarray:
        return self._run(task, context, task.check_actions(actions), record=False)[1].position.copy()

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        world, batch = self._run(task, context, actions, record=True)
        outcomes = []
        for i in range(len(actions)):
            start = world.piece.position[i]
            times, pos, vel = [np.array([0.0])], [start[None]], [np.zeros((1, 3))]
            for t, p, v in batch.segments:
                keep = ~np.isnan(t[i])
                times.append(t[i][keep])
                pos.append(p[i][keep])
                vel.append(v[i][keep])
            t_all = np.concatenate(times)
            order = np.argsort(t_all, kind="stable")
            t_all = t_all[order]
            unique = np.concatenate([[True], np.diff(t_all) > 1e-9])
            landing = tuple(float(c) for c in batch.position[i])
            track = Track(t_all[unique], np.concatenate(pos)[order][unique], np.concatenate(vel)[order][unique])
            outcomes.append(
                Outcome(track, landing, LandingEvent(batch.event[i]), float(batch.time[i]), batch.surface[i] or None)
            )
        return outcomes

    def infer_latents(self, task: Task, context: Context, action: np.ndarray, outcome: Outcome) -> dict[str, float]:
        """Friction latents from the observed slide on each surface (through the slide skill's inverse problem)."""
        if "slide" not in task.spec.skills:
            return {}
        slide = self.skill("slide")
        world = World(task, context, task.check_actions(action))
        radius, piece = world.piece_radius(), world.piece.spec
        track = outcome.piece
        speed = np.linalg.norm(track.velocities[:, :2], axis=1)
        out: dict[str, float] = {}
        for lat in task.spec.latents:
            if lat.property != "friction" or lat.object not in world.surfaces:
                continue
            h = world.contact_height(lat.object, track.positions[None, :, :2], np.array([0]), radius)[0]
            on = (np.abs(track.positions[:, 2] - h) < 5e-3) & (speed > 0.05)
            idx = np.nonzero(on)[0]
            if len(idx) == 0:
                continue
            first = idx[0]
            idx = idx[: np.argmax(np.diff(idx, append=idx[-1] + 2) > 1) + 1]  # the first contiguous stretch
            if len(idx) < 8:
                continue
            t = track.times[idx] - track.times[first]
            s = np.linalg.norm(track.positions[idx, :2] - track.positions[first, :2], axis=1)
            x = torch.zeros(len(t), len(slide.inputs))  # v0 and mu are estimated; their values here are ignored
            x[:, slide.inputs.index("t")] = torch.tensor(t, dtype=torch.float32)
            lo, hi = slide.input_ranges["mu"]
            est = slide.estimate_latents(
                x, {"s": torch.tensor(s, dtype=torch.float32)}, {"v0": slide.input_ranges["v0"], "mu": (lo, hi)}
            )
            out[lat.name] = float(np.clip(est["mu"] / max(piece.friction, 1e-9), lat.low, lat.high))
        return out
