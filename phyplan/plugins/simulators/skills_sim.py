"""The coarse simulator: a task's skill chain, composed from the skill plugins, for a whole batch of actions.

Each skill in the task's ``skills`` list moves the batch on in one vectorised pass (see
:meth:`phyplan.core.Skill.compose`); the geometry comes from the task spec. Latent parameters come from the
context: pass ``context.with_latents(estimates)`` to condition the prediction on estimates; a context without
them uses the task file's nominal values.
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field

from phyplan.compose.world import PieceBatch, World
from phyplan.core.errors import SimulationError
from phyplan.core.factory import make_skill
from phyplan.core.options import PluginOptions
from phyplan.core.registry import get_registry
from phyplan.core.simulator import Simulator
from phyplan.core.skill import Skill
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track
from phyplan.guard import plugin_call
from phyplan.taskfile.task import task_weights, weights_folder


class SkillsSimulator(Simulator):
    """Composes the skill networks of a task's chain. ``variant`` picks the learned skills' weights (pinn or nn),
    ``data`` what they were trained on (``truth``, or ``perception``: tracks a camera perceived)."""

    id = "skills"
    fidelity = "coarse"

    class Options(PluginOptions):
        variant: str = Field("pinn", description="which weights of the learned skills: pinn, nn or physics")
        data: Literal["truth", "perception"] = Field(
            "truth", description="what the skills were trained on: ground truth, or tracks a camera perceived"
        )

    def __init__(self, **options: Any):
        o = self.Options(**options)
        self.variant, self.data = o.variant, o.data
        self._skills: dict[tuple[str, str], Skill] = {}
        self._chosen: dict[str, Skill] = {}
        self._folders: dict[tuple[str, str | None], Path | None] = {}
        self._found: dict[tuple[Path, frozenset[str] | None, str], Path | None] = {}

    def use(self, skill: Skill) -> None:
        """Chain this skill instance wherever a task names its id (a skill under test, or one trained in memory)."""
        self._chosen[skill.id] = skill

    def skill(self, skill_id: str, task: Task | None = None) -> Skill:
        """The skill ``skill_id``, with the weights the task's weights folder holds for it (see
        :func:`task_weights`), else the shipped ones (or the instance given to :meth:`use`)."""
        if skill_id in self._chosen:
            return self._chosen[skill_id]
        found = self._task_weights(task, skill_id) if task is not None else None
        key = (skill_id, str(found) if found else "")
        if key not in self._skills:
            cls = get_registry().load("skill", skill_id)
            takes = inspect.signature(cls.__init__).parameters  # learned skills take both
            options: dict[str, Any] = {"variant": self.variant, "data": self.data}
            if found is not None:
                options["weights"] = found
            self._skills[key] = make_skill(skill_id, **{k: v for k, v in options.items() if k in takes})
        return self._skills[key]

    def _task_weights(self, task: Task, skill_id: str) -> Path | None:
        """:func:`task_weights`, looked up again only once the files in the task's weights folder have changed: a
        chain asks for its skills at every call, and the look-up's file-system calls were a tenth of a small call's
        cost. (The folder's listing, not its time stamp, which the file system keeps to a few milliseconds.)"""
        where = (task.source, task.spec.skill_weights)
        if where not in self._folders:
            self._folders[where] = weights_folder(task)
        folder = self._folders[where]
        if folder is None:
            return None
        try:
            listing: frozenset[str] | None = frozenset(os.listdir(folder))
        except OSError:
            listing = None
        key = (folder, listing, skill_id)
        if key not in self._found:
            self._found[key] = task_weights(task, skill_id, self.variant)
        return self._found[key]

    def chain(
        self, task: Task, context: Context, actions: np.ndarray, record: bool = False
    ) -> tuple[World, PieceBatch]:
        """Run the skill chain on checked ``actions``: the scene and the final state of every piece, with the log of
        the skills' queries (:attr:`PieceBatch.span`, :meth:`PieceBatch.out_of_range`) and which pieces the chain
        left in flight (:attr:`PieceBatch.handed_on`: free flight carried them on to a surface)."""
        if not task.spec.skills:
            raise SimulationError(
                f"task {task.id!r} declares no skill chain (`skills:`); the coarse simulator needs one"
            )
        world = World(task, context, actions)
        batch = PieceBatch.start(world, record=record)
        for step in task.spec.skills:
            rows = np.nonzero(~batch.done)[0]
            before = batch.state()
            if len(rows):
                batch.target = step.object
                skill = self.skill(step.skill, task)
                plugin_call(f"skill {skill.id!r}", "compose", skill.compose, world, batch, rows)
            batch.acted.append(batch.changed(before))
        batch.target = None
        flying = np.nonzero(~batch.done & (batch.support == "") & (batch.contact == ""))[0]
        if len(flying) and "throw" in get_registry().ids("skill"):
            # the chain ended in mid-air (e.g. a slide off the table's edge): free flight carries the piece on
            batch.handed_on[flying] = True
            throw = self.skill("throw", task)
            plugin_call(f"skill {throw.id!r}", "compose", throw.compose, world, batch, flying)
        rest = np.nonzero(~batch.done)[0]
        batch.left[rest] = True
        if len(rest):  # on a surface no skill of the chain moved it on, or on a wedge it had no bounce for
            event = np.where(batch.support[rest] != "", LandingEvent.REST.value, LandingEvent.CONTACT.value)
            surface = np.where(batch.contact[rest] != "", batch.contact[rest], batch.support[rest])
            batch.land(rest, batch.position[rest], LandingEvent.CONTACT, surface)
            batch.event[rest] = event
        late = batch.time > task.spec.physics.max_time  # the fine simulator would have stopped it there
        batch.time[late] = task.spec.physics.max_time
        batch.event[late] = LandingEvent.TIMEOUT.value
        return world, batch

    def landings(self, task: Task, context: Context, actions: Any) -> np.ndarray:
        return self.chain(task, context, task.check_actions(actions))[1].position.copy()

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        world, batch = self.chain(task, context, actions, record=True)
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
            x, y, z = (float(c) for c in batch.position[i])
            track = Track(t_all[unique], np.concatenate(pos)[order][unique], np.concatenate(vel)[order][unique])
            outcomes.append(
                Outcome(track, (x, y, z), LandingEvent(batch.event[i]), float(batch.time[i]), batch.surface[i] or None)
            )
        return outcomes

    def infer_latents(self, task: Task, context: Context, action: np.ndarray, outcome: Outcome) -> dict[str, float]:
        """Estimates of the task's latent parameters: each skill of the chain reads the part of the observed track it
        models (see :meth:`phyplan.core.Skill.infer`), and the estimates of latent (object, property) pairs are kept."""
        world = World(task, context, task.check_actions(action))
        found: dict[tuple[str, str], float] = {}
        wanted = {(task.spec.object(lat.object).type, lat.property) for lat in task.spec.latents}
        for skill_id in dict.fromkeys(task.spec.skill_ids):
            skill = self.skill(skill_id, task)
            if skill.infers and not wanted & set(skill.infers):
                continue  # it declares what it infers, and the task hides none of that
            found.update(plugin_call(f"skill {skill.id!r}", "infer", skill.infer, world, outcome.piece))
        return {
            lat.name: float(np.clip(found[(lat.object, lat.property)], lat.low, lat.high))
            for lat in task.spec.latents
            if (lat.object, lat.property) in found
        }
