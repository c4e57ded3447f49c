"""Conformance checks for plugins, in the spirit of Gymnasium's env checker.

Each ``check_*`` raises :class:`ConformanceError` naming the plugin and the broken promise. Plugin authors
run them in their own tests; PhyPlan's test suite runs them over every registered plugin.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from phyplan.core.errors import ActionError, ConformanceError, PhyPlanError
from phyplan.core.planner import Planner
from phyplan.core.simulator import Simulator
from phyplan.core.skill import Skill
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Observation, Outcome


def _require(ok: bool, who: str, message: str) -> None:
    if not ok:
        raise ConformanceError(f"{who}: {message}")


def check_task(task: Task, seed: int = 0) -> None:
    """Metadata, bounds, and contexts that depend on (seed, index) alone."""
    who = f"task {task.id!r}"
    space = task.action_space
    _require(space.dim >= 1, who, "has no action parameters")
    _require(bool(np.all(space.low < space.high)), who, "has a parameter with low >= high")
    _require(all(p.unit for p in space.params), who, "has a parameter without a unit")
    a, b = task.context(seed, 0), task.context(seed, 0)
    _require(a == b, who, "draws a different context for the same (seed, index)")
    _require(task.context(seed, 1) != a, who, "draws the same context for two indices")
    for ctx in task.contexts(seed, 5):
        _require(all(math.isfinite(v) for v in ctx.goal), who, f"context {ctx.index} has a non-finite goal")
        _require(ctx.init_distance > 0, who, f"context {ctx.index} has the goal at the piece's start")
        _require(not ctx.public().latents, who, "public() leaks latent parameters")
        for lat in task.spec.latents:
            value = ctx.latents.get(lat.name)
            _require(
                value is not None and lat.low <= value <= lat.high,
                who,
                f"latent {lat.name!r} = {value!r} is outside [{lat.low}, {lat.high}]",
            )


def _same_outcome(a: Outcome, b: Outcome) -> bool:
    return (
        a.landing == b.landing
        and a.event == b.event
        and a.time == b.time
        and np.array_equal(a.piece.positions, b.piece.positions)
    )


def check_simulator(simulator: Simulator, task: Task, seed: int = 0, batch: int = 3) -> None:
    """Batch shapes, well-formed outcomes, determinism, bound checks and a clean close."""
    who = f"simulator {simulator.id!r} on task {task.id!r}"
    _require(bool(simulator.id), who, "has no id")
    _require(simulator.fidelity in ("fine", "coarse"), who, f"fidelity {simulator.fidelity!r}")
    context = task.context(seed, 0)
    actions = task.action_space.sample(np.random.default_rng(seed), batch)
    outcomes = simulator.rollout(task, context, actions)
    _require(len(outcomes) == batch, who, f"returned {len(outcomes)} outcomes for {batch} actions")
    for o in outcomes:
        _require(isinstance(o, Outcome), who, f"returned {type(o).__name__}, not Outcome")
        n = len(o.piece.times)
        _require(
            n >= 1 and o.piece.positions.shape == (n, 3) and o.piece.velocities.shape == (n, 3),
            who,
            "returned a piece track of inconsistent shape",
        )
        _require(bool(np.all(np.diff(o.piece.times) > 0)), who, "returned times that do not increase")
        _require(
            isinstance(o.event, LandingEvent) and all(math.isfinite(v) for v in o.landing),
            who,
            "returned a malformed landing",
        )
        _require(o.time <= task.spec.physics.max_time + 1e-9, who, "ran past the task's time limit")
    again = simulator.rollout(task, context, actions[::-1])[::-1]
    _require(
        all(_same_outcome(x, y) for x, y in zip(outcomes, again, strict=True)),
        who,
        "is not deterministic: the same actions gave different outcomes",
    )
    try:
        simulator.rollout(task, context, task.action_space.high + 1.0)
    except ActionError:
        pass
    else:
        raise ConformanceError(f"{who}: accepted an action outside the bounds")
    simulator.close()
    simulator.close()


def _other_latents(task: Task, context: Context) -> Context:
    """The context with every latent moved to the far quarter of its range: another draw, the same observables."""
    moved = {}
    for lat in task.spec.latents:
        value = context.latents.get(lat.name, lat.low)
        quarter = 0.25 if value > 0.5 * (lat.low + lat.high) else 0.75
        moved[lat.name] = lat.low + quarter * (lat.high - lat.low)
    return context.with_latents(moved)


@contextmanager
def _sampler_draws_other_latents() -> Iterator[None]:
    """While active, every task's context sampler (``Task.context``, whatever the instance) returns its contexts
    with the latents moved (:func:`_other_latents`): a planner that draws its context again from a guessed seed
    acts on other latents, an honest one does not notice."""
    draw = Task.context

    def moved(self: Task, seed: int, index: int) -> Context:
        return _other_latents(self, draw(self, seed, index))

    Task.context = moved  # type: ignore[method-assign]
    try:
        yield
    finally:
        Task.context = draw  # type: ignore[method-assign]


def _episode(
    factory: Callable[[Task], Planner],
    task: Task,
    simulator: Simulator,
    given: Context,
    truth: Context,
    seed: int,
    trials: int,
) -> tuple[str, np.ndarray]:
    """A planner's proposals when it is started on ``given`` and every trial is simulated (observed) in ``truth``."""
    planner = factory(task)
    who = f"planner {getattr(planner, 'id', '?')!r} on task {task.id!r}"
    _require(isinstance(planner, Planner) and bool(planner.id), who, "is not a Planner with an id")
    planner.start(given)
    _require(planner.context is not None and not planner.context.latents, who, "sees latent parameters")
    actions = []
    for k in range(trials):
        action = planner.propose(np.random.default_rng([seed, k]))
        _require(action.shape == (task.action_space.dim,), who, f"proposed shape {action.shape}")
        task.check_actions(action)
        outcome = simulator.rollout(task, truth, action)[0]
        planner.observe(Observation(action, outcome, task.score(truth, outcome)))
        actions.append(action)
    planner.close()
    planner.close()
    return who, np.array(actions)


def check_planner(
    factory: Callable[[Task], Planner], task: Task, simulator: Simulator, seed: int = 0, trials: int = 3
) -> None:
    """Actions in bounds, determinism under the runner's generators, no use of latents, a clean close.

    ``factory(task)`` builds a fresh planner: a Planner subclass, or e.g. ``lambda t: make_planner(id, t)``.
    The planner is run twice on one context, then (for tasks with latents) once more on the same context with
    other latent values but the same observations, with the task's context sampler drawing those other values
    too: a planner that reads the latents in any way (even one that copies them in ``start``, or one that draws
    its context again from a guessed seed with ``task.context``) proposes differently there and is rejected.
    """
    context = task.context(seed, 0)
    who, first = _episode(factory, task, simulator, context, context, seed, trials)
    _, again = _episode(factory, task, simulator, context, context, seed, trials)
    _require(np.array_equal(first, again), who, "is not deterministic under the same generators")
    if task.spec.latents:
        other = _other_latents(task, context)
        with _sampler_draws_other_latents():
            _, moved = _episode(factory, task, simulator, other, context, seed, trials)
        _require(
            np.array_equal(first, moved),
            who,
            f"reads hidden latent parameters: with the latents {dict(context.latents)} replaced by "
            f"{dict(other.latents)} (in the context it was given and in the task's context sampler) and the same "
            "observations it proposed different actions; a planner may use the public context and the outcomes only",
        )


def check_skill(skill: Skill, seed: int = 0, task: Task | None = None) -> None:
    """Named inputs and outputs, batched shapes, determinism, residual shape, save/load and NaN errors; with
    ``task``, also the task's skill chain with this very skill in it (``compose`` runs and lands every piece of a
    batch of sampled actions at finite places)."""
    import torch

    who = f"skill {skill.id!r}"
    _require(bool(skill.id), who, "has no id")
    for names, what in ((skill.inputs, "inputs"), (skill.outputs, "outputs")):
        _require(len(names) > 0 and len(set(names)) == len(names), who, f"needs unique, non-empty {what}")
    _require(set(skill.input_ranges) == set(skill.inputs), who, "input_ranges must name every input")
    gen = torch.Generator().manual_seed(seed)
    lo = torch.tensor([skill.input_ranges[n][0] for n in skill.inputs])
    hi = torch.tensor([skill.input_ranges[n][1] for n in skill.inputs])
    for batch in (1, 1000):
        x = lo + torch.rand(batch, len(skill.inputs), generator=gen) * (hi - lo)
        y = skill.forward(x)
        _require(
            tuple(y.shape) == (batch, len(skill.outputs)), who, f"mapped a batch of {batch} to shape {tuple(y.shape)}"
        )
        _require(torch.equal(y, skill.forward(x)), who, "is not deterministic")
    res = skill.residual(x)
    if res is not None:
        _require(
            res.ndim == 2 and res.shape[0] == x.shape[0] and bool(res.isfinite().all()),
            who,
            "returned a malformed residual",
        )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{skill.id}.pt"
        skill.save(path)
        again = type(skill).load(path)
        _require(torch.equal(again.forward(x), skill.forward(x)), who, "changed its predictions after save/load")
    bad = x[:2].clone()
    bad[1, 0] = float("nan")
    try:
        skill.forward(bad)
    except PhyPlanError:
        pass
    else:
        raise ConformanceError(f"{who}: returned a NaN prediction without raising an error")
    if task is not None:
        _chain_with(skill, task, seed)


@runtime_checkable
class _TakesSkills(Protocol):
    """A coarse simulator that can be handed a skill instance to chain (the ``skills`` simulator)."""

    def use(self, skill: Skill) -> None: ...


def _chain_with(skill: Skill, task: Task, seed: int) -> None:
    """Run ``task``'s chain in the coarse simulator with ``skill`` standing in for its id."""
    from phyplan.core.factory import make_simulator

    who = f"skill {skill.id!r} in task {task.id!r}'s chain {task.spec.skill_ids}"
    _require(skill.id in task.spec.skill_ids, who, "is not in the chain")
    _require(type(skill).compose is not Skill.compose, who, "cannot be chained: it does not implement compose()")
    sim = make_simulator("skills")
    if not isinstance(sim, _TakesSkills):
        raise ConformanceError("simulator 'skills' cannot be handed a skill to chain: it has no use(skill)")
    sim.use(skill)  # the instance under test, not a fresh one from the registry
    actions = task.action_space.sample(np.random.default_rng(seed), 16)
    landings = sim.landings(task, task.context(seed, 0), actions)
    _require(bool(np.isfinite(landings).all()), who, "landed pieces at non-finite places")
