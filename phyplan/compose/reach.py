"""Can the task's actions land the piece in its goal at all? ``phyplan check``'s reachability analysis.

For each of a few contexts drawn from the task's own samplers (goal placement and latents), :func:`reachability`
searches the action space through the coarse simulator (random actions, then rounds of ever shorter local steps from the
closest landings; all batched), then confirms with the fine simulator on a few of the best actions, spread over the
action space, plus one bias-corrected try where they all miss (the coarse action whose landing, shifted by the fine
simulator's offset there, comes nearest the goal). A context is *unreachable* when neither simulator lands the piece
in the goal's footprint: a modelling error of the chain alone cannot make a goal look out of reach.
:func:`findings` turns the result into ``check``'s errors and warnings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from phyplan.core.task import Task
from phyplan.core.types import Context

# unreachable in at least this share of the sampled contexts: check refuses the task (most of its contexts could
# not be solved by any planner), with the `within` band that keeps the goals the sample reached
REFUSE_SHARE = 0.5
AT_BOUND = 0.02  # an action within this fraction of its range from a bound is "at" it
UNIFORM, ELITE = 0.25, 2  # the share of uniform actions; how many of the closest the local search steps from
SIGMAS = (0.15, 0.08, 0.04, 0.02, 0.01, 0.005)  # the local search's step sizes, as fractions of each action's range
FIDELITY_MEDIAN, FIDELITY_P90 = 0.03, 0.08  # m: coarse-vs-fine near the goals above these is warned about


@dataclass(frozen=True)
class ContextReach:
    """One context's search: the closest landings of each simulator and the best action."""

    index: int
    goal: tuple[float, float]
    init_distance: float
    coarse_hit: bool
    coarse_distance: float  # m, closest coarse landing to the goal's centre
    fine_hit: bool
    fine_distance: float  # m, closest fine landing (over the confirmed actions) to the goal's centre
    best: np.ndarray  # the action of the closest coarse landing, normalised to [0, 1]

    @property
    def reached(self) -> bool:
        return self.coarse_hit or self.fine_hit

    def reward(self, distance: float) -> float:
        return 1.0 - distance / self.init_distance


@dataclass
class Reachability:
    contexts: list[ContextReach] = field(default_factory=list)
    actions: int = 0  # coarse actions per context
    confirm: int = 0  # fine rollouts per context
    errors: list[float] = field(default_factory=list)  # coarse-vs-fine landing error (m) of every fine rollout

    @property
    def unreachable(self) -> list[ContextReach]:
        return [c for c in self.contexts if not c.reached]

    @property
    def share(self) -> float:
        return len(self.unreachable) / max(1, len(self.contexts))

    def line(self) -> str:
        n = len(self.contexts)
        coarse = sum(c.coarse_hit for c in self.contexts)
        fine = sum(c.fine_hit for c in self.contexts)
        text = (
            f"  reachability over {n} contexts, {self.actions} coarse actions each (fine simulator on the best "
            f"{self.confirm}): the chain lands in the goal in {coarse} of {n}, the fine simulator in {fine} of {n}"
        )
        if self.errors:
            e = np.array(self.errors)
            text += (
                f"; coarse vs fine there: median {100 * np.median(e):.1f} cm, p90 {100 * np.percentile(e, 90):.1f} cm"
            )
        return text


def _distances(task: Task, context: Context, landing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each landing's distance to the goal's centre and whether it lies in the goal's footprint (as Task.score)."""
    dx = landing[:, 0] - context.goal[0]
    dy = landing[:, 1] - context.goal[1]
    hx, hy = task.goal_size[0] / 2, task.goal_size[1] / 2
    return np.hypot(dx, dy), (np.abs(dx) <= hx) & (np.abs(dy) <= hy)


def _search(task: Task, sim: Any, context: Context, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """``n`` coarse actions: a quarter uniform, then rounds of ever shorter Gaussian steps from the closest ones."""
    space = task.action_space
    width = space.high - space.low
    first = max(1, int(n * UNIFORM))
    actions = space.sample(rng, first)
    landing = sim.landings(task, context, actions)
    for sigma in SIGMAS:
        dist, _ = _distances(task, context, landing)
        top = actions[np.argsort(dist, kind="stable")[:ELITE]]
        per = max(1, (n - first) // len(SIGMAS) // len(top))
        steps = rng.normal(0.0, sigma, (len(top) * per, space.dim)) * width
        new = np.clip(np.repeat(top, per, axis=0) + steps, space.low, space.high)
        actions = np.concatenate([actions, new])
        landing = np.concatenate([landing, sim.landings(task, context, new)])
    return actions, landing


def _spread(unit: np.ndarray, order: np.ndarray, k: int, apart: float = 0.05) -> list[int]:
    """The first ``k`` of ``order`` at least ``apart`` from each other in the normalised action space (so that a
    local modelling error does not decide for all of them), filled up in order if too few are."""
    chosen: list[int] = []
    for i in order:
        if len(chosen) == k:
            break
        if all(np.linalg.norm(unit[i] - unit[j]) >= apart for j in chosen):
            chosen.append(int(i))
    chosen += [int(i) for i in order if int(i) not in chosen][: k - len(chosen)]
    return chosen


def reachability(
    task: Task,
    *,
    contexts: int = 12,
    actions: int = 192,
    confirm: int = 3,
    seed: int = 0,
    fine: Any = None,
    coarse: Any = None,
) -> Reachability:
    """Search ``contexts`` sampled contexts (true latents) for actions that land the piece in the goal: ``actions``
    coarse actions each, then ``confirm`` fine rollouts (plus one bias-corrected one where those all miss).
    ``fine`` is a fine simulator instance (default: a pybullet simulator, closed after use); ``coarse`` the model
    searched (default: the skill chain)."""
    from phyplan.compose.chain import coarse_simulator
    from phyplan.core.factory import make_simulator

    coarse = coarse_simulator() if coarse is None else coarse
    own = fine is None
    fine = make_simulator("pybullet") if own else fine
    rng = np.random.default_rng([seed, 0x12EAC])
    space = task.action_space
    width = np.where(space.high > space.low, space.high - space.low, 1.0)
    out = Reachability(actions=actions, confirm=confirm)
    try:
        for c in range(contexts):
            context = task.context(seed, c)
            acts, landing = _search(task, coarse, context, rng, actions)
            dist, hit = _distances(task, context, landing)
            order = np.argsort(dist, kind="stable")
            unit = (acts - space.low) / width
            tried = _spread(unit, order, confirm) if confirm > 0 else []
            fdist, fhit = np.empty(0), np.empty(0, dtype=bool)
            if tried:
                flanding = fine.landings(task, context, acts[tried])
                fdist, fhit = _distances(task, context, flanding)
                offset = flanding[:, :2] - landing[tried, :2]
                out.errors += [float(e) for e in np.hypot(offset[:, 0], offset[:, 1])]
                if not fhit.any():  # aim the coarse landings by the fine simulator's offset at its closest try
                    shifted = landing.copy()
                    shifted[:, :2] += offset[int(fdist.argmin())]
                    sdist, _ = _distances(task, context, shifted)
                    sdist[tried] = np.inf
                    k = int(sdist.argmin())
                    d2, h2 = _distances(task, context, fine.landings(task, context, acts[k : k + 1]))
                    fdist, fhit = np.append(fdist, d2), np.append(fhit, h2)
            out.contexts.append(
                ContextReach(
                    index=c,
                    goal=(context.goal[0], context.goal[1]),
                    init_distance=context.init_distance,
                    coarse_hit=bool(hit.any()),
                    coarse_distance=float(dist[order[0]]),
                    fine_hit=bool(fhit.any()),
                    fine_distance=float(fdist.min()) if len(fdist) else float("nan"),
                    best=unit[order[0]],
                )
            )
    finally:
        if own:
            fine.close()
    return out


def _limiting_bound(task: Task, lost: list[ContextReach]) -> tuple[str, str] | None:
    """(YAML path, text) of the action bound the closest landings press against in most unreachable contexts."""
    best = np.array([c.best for c in lost])
    counts = []
    for i, p in enumerate(task.action_space.params):
        if p.high <= p.low:
            continue
        counts.append((int((best[:, i] <= AT_BOUND).sum()), i, "low"))
        counts.append((int((best[:, i] >= 1 - AT_BOUND).sum()), i, "high"))
    if not counts:
        return None
    n, i, side = max(counts)
    if 2 * n < len(lost):
        return None
    p = task.action_space.params[i]
    value = p.low if side == "low" else p.high
    text = (
        f"the closest landings come with {p.name!r} at its {'lower' if side == 'low' else 'upper'} bound "
        f"{value:.4g}{'' if p.unit in ('', '-') else ' ' + p.unit} in {n} of them"
    )
    return f"actions[{i}].{side}", text


def _goal_place(task: Task, reach: Reachability) -> tuple[str, str]:
    """(YAML path, text) of where in the goal sampler the unreachable goals lie."""
    sampler = task.spec.context.goal
    lost = reach.unreachable
    if sampler.regions is not None:

        def region(c: ContextReach) -> int:
            x, y = c.goal
            return next(
                (j for j, r in enumerate(sampler.regions) if r.x.low <= x <= r.x.high and r.y.low <= y <= r.y.high), 0
            )

        per = {j: [0, 0] for j in range(len(sampler.regions))}
        for c in reach.contexts:
            per[region(c)][c.reached] += 1
        out = [j for j, (miss, _) in per.items() if miss]
        path = "context.goal.regions" if len(out) == len(per) else f"context.goal.regions[{out[0]}]"
        parts = [f"regions[{j}] {miss} of {miss + ok}" for j, (miss, ok) in per.items() if miss + ok]
        return path, "unreachable by region: " + ", ".join(parts)
    origin = np.array(sampler.polar.origin)
    d = [float(np.hypot(*(np.array(c.goal) - origin))) for c in lost]
    ok = [float(np.hypot(*(np.array(c.goal) - origin))) for c in reach.contexts if c.reached]
    text = f"the unreachable goals lie {min(d):.2f}..{max(d):.2f} m from the sampler's origin"
    if ok:
        text += f" (the reachable ones {min(ok):.2f}..{max(ok):.2f} m)"
    return "context.goal.polar.distance", text


def suggested_within(task: Task, reach: Reachability) -> tuple[dict[str, Any], int] | None:
    """A ``context.goal.within`` (as the task file writes it) that keeps the goals the sample reached, round the
    origin of the task's own ``within`` (else the goal sampler's polar origin, else the piece's start) and inside
    its band, and how many of the unreachable ones it drops; None where it would drop none."""
    sampler = task.spec.context.goal
    if sampler.within is not None:
        origin = sampler.within.origin
    else:
        origin = sampler.polar.origin if sampler.polar is not None else task.piece_start[:2]
    centre = np.array(origin, dtype=np.float64)

    def distance(c: ContextReach) -> float:
        return float(np.hypot(*(np.array(c.goal) - centre)))

    ok = [distance(c) for c in reach.contexts if c.reached]
    if not ok:
        return None
    low, high = math.floor(min(ok) * 100) / 100, math.ceil(max(ok) * 100) / 100
    if sampler.within is not None:
        low, high = max(low, sampler.within.distance.low), min(high, sampler.within.distance.high)
    dropped = sum(not low <= distance(c) <= high for c in reach.unreachable)
    if not dropped:
        return None
    return {"origin": [round(float(v), 3) for v in centre], "distance": [low, high]}, dropped


def _within_hint(task: Task, reach: Reachability) -> str:
    found = suggested_within(task, reach)
    if found is None:
        return ""
    within, dropped = found
    (x, y), (low, high) = within["origin"], within["distance"]
    return (
        f"; to draw goals within reach, set context.goal.within: {{origin: [{x:.3g}, {y:.3g}], distance: [{low:.2f}, "
        f"{high:.2f}]}} (where the {len(reach.contexts) - len(reach.unreachable)} reached goals lie; it drops "
        f"{dropped} of the {len(reach.unreachable)} out of reach)"
    )


def findings(
    task: Task, reach: Reachability, cover_hint: str | None = None, refuse_share: float = REFUSE_SHARE
) -> list[tuple[str, str, str]]:
    """``check``'s (level, YAML path, message) for a reachability result: an error where the goal is out of reach in
    at least ``refuse_share`` of the contexts, a warning naming the share where it is in some, and a warning where
    the chain's landings near the goals are far from the fine simulator's (``cover_hint`` appended if given)."""
    out: list[tuple[str, str, str]] = []
    lost, n = reach.unreachable, len(reach.contexts)
    if lost:
        coarse = float(np.median([c.coarse_distance for c in lost]))
        fine = float(np.median([c.fine_distance for c in lost]))
        reward = float(np.median([c.reward(min(c.coarse_distance, c.fine_distance)) for c in lost]))
        half = max(task.goal_size) / 2
        in_fine = "the fine simulator was not run" if np.isnan(fine) else f"{fine:.3f} m in the fine simulator"
        what = (
            f"the closest landing is {coarse:.3f} m from the goal's centre in the chain, {in_fine} (median over "
            f"those contexts; the goal's footprint reaches {half:.3f} m), best reward "
            f"{reward:.2f}"
        )
        path, where = _goal_place(task, reach)
        bound = _limiting_bound(task, lost)
        if bound is not None:
            path, where = bound[0], f"{bound[1]}; {where}"
        share = f"the goal is out of reach in {len(lost)} of {n} sampled contexts ({reach.share:.0%})"
        hint = _within_hint(task, reach)
        if reach.share >= refuse_share:
            out.append(("error", path, f"{share}, refused from {refuse_share:.0%}: {what}; {where}{hint}"))
        else:
            out.append(("warning", path, f"{share}: {what}; {where}{hint}"))
    wrong = [c for c in reach.contexts if c.coarse_hit and not c.fine_hit] if reach.confirm > 0 else []
    if wrong:
        out.append((
            "warning",
            "skills",
            f"the chain lands the piece in the goal in {len(wrong)} of {n} contexts where the fine simulator's "
            f"{reach.confirm + 1} tries near its best actions do not: the chain's model is off near those goals",
        ))  # fmt: skip
    if reach.errors:
        e = np.array(reach.errors)
        med, p90 = float(np.median(e)), float(np.percentile(e, 90))
        if med > FIDELITY_MEDIAN or p90 > FIDELITY_P90:
            out.append((
                "warning",
                "skills",
                f"the chain's landings near the goals are {100 * med:.1f} cm (median) / {100 * p90:.1f} cm (p90) "
                f"from the fine simulator's over {len(e)} actions (above {100 * FIDELITY_MEDIAN:.0f} / "
                f"{100 * FIDELITY_P90:.0f} cm): planning leans on the GP's correction"
                + (f"; {cover_hint}" if cover_hint else ""),
            ))  # fmt: skip
    return out
