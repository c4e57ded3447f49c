"""``phyplan check``'s analysis of a task's skill chain, beyond the schema.

:func:`analyse` checks the chain against the scene (each skill finds the objects it needs, in an order it can run),
runs sampled actions and contexts (latents drawn from their ranges) through the coarse simulator to find where each
skill will be queried against its training range and where the chain leaves the piece (in flight, on a wedge no bounce
follows, not landed in time), names the latents no skill of the chain can infer, and, with ``fidelity=N``, compares
N random actions in the coarse and the fine simulator. A benchmark calls it as a function; the CLI prints
:meth:`ChainReport.lines`. Errors name the YAML path; the task cannot plan through its chain until they are fixed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from phyplan.core.errors import PhyPlanError
from phyplan.core.skill import Skill
from phyplan.core.task import Task

COVER_HINT = "widen the skill's training range with `phyplan skills train --cover {file}`"


def share(x: float) -> str:
    """A share as a percentage; a small one that rounds to 0% as '<1%'."""
    return "<1%" if 0 < x < 0.005 else f"{x:.0%}"


@dataclass(frozen=True)
class Finding:
    level: str  # "error" or "warning"
    path: str  # the YAML path it concerns
    message: str


@dataclass(frozen=True)
class QueryRange:
    """Where one skill input was queried over the sampled actions, against its training range."""

    skill: str
    input: str
    low: float
    high: float
    trained: tuple[float, float]
    outside: float  # fraction of sampled actions with a query outside the training range


@dataclass
class ChainReport:
    file: str
    findings: list[Finding] = field(default_factory=list)
    ranges: list[QueryRange] = field(default_factory=list)
    samples: int = 0
    fidelity: dict[str, Any] | None = None  # median, p90, worst (action dict, error), n
    reach: Any = None  # phyplan.compose.reach.Reachability, where it ran

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "warning"]

    def add(self, level: str, path: str, message: str) -> None:
        self.findings.append(Finding(level, path, message))

    def lines(self) -> list[str]:
        """The report as text: findings first, then the query ranges and the fidelity."""
        out = [f"  {f.level}: {self.file}: {f.path}: {f.message}" for f in self.findings]
        if self.ranges:
            out.append(f"  skill queries over {self.samples} sampled actions, input queried [trained]:")
            for skill in dict.fromkeys(r.skill for r in self.ranges):
                parts = [
                    f"{r.input} {r.low:.3g}..{r.high:.3g} [{r.trained[0]:.3g}..{r.trained[1]:.3g}]"
                    + (f" {share(r.outside)} OUTSIDE" if r.outside > 0 else "")
                    for r in self.ranges
                    if r.skill == skill
                ]
                out.append(f"    {skill}: " + ", ".join(parts))
        if self.reach is not None:
            out.append(self.reach.line())
        if self.fidelity is not None:
            f = self.fidelity
            worst = ", ".join(f"{k}={v:.4g}" for k, v in f["worst_action"].items())
            out.append(
                f"  fidelity over {f['n']} random actions (coarse vs fine landing): median {100 * f['median']:.1f} cm, "
                f"p90 {100 * f['p90']:.1f} cm, worst {100 * f['worst']:.1f} cm at {worst}"
            )
        return out


def _chain_vs_scene(task: Task, report: ChainReport) -> list[Any]:
    """Static checks: each skill exists, can be chained, finds its objects and follows what it needs."""
    from phyplan.core.registry import get_registry

    reg = get_registry()
    spec = task.spec
    types = {obj.type for obj in spec.objects if obj.name != spec.piece}
    classes = []
    for i, step in enumerate(spec.skills):
        try:
            cls = reg.load("skill", step.skill)
        except PhyPlanError as exc:
            report.add("error", f"skills[{i}]", str(exc))
            continue
        classes.append(cls)
        if cls.compose is Skill.compose:
            report.add("error", f"skills[{i}]", f"skill {step.skill!r} cannot be chained: it has no compose()")
        if cls.needs and not types & set(cls.needs):
            report.add(
                "error",
                f"skills[{i}]",
                f"skill {step.skill!r} needs an object of type {' or '.join(cls.needs)} in the scene; there is none",
            )
        earlier = set(spec.skill_ids[:i])
        if cls.follows and not earlier & set(cls.follows):
            report.add(
                "error",
                f"skills[{i}]",
                f"skill {step.skill!r} must come after {' or '.join(cls.follows)} in the chain (it needs what that "
                f"skill hands on); the chain is {spec.skill_ids}",
            )
    return classes


def _latents(task: Task, classes: list[Any], report: ChainReport) -> None:
    spec = task.spec
    inferred = {pair for cls in classes for pair in cls.infers}
    for i, lat in enumerate(spec.latents):
        kind = spec.object(lat.object).type
        if (kind, lat.property) not in inferred:
            report.add(
                "warning",
                f"latents[{i}]",
                f"no skill of the chain {spec.skill_ids} infers the {lat.property} of {lat.object!r} (a {kind}) from "
                "an observed track: only the GP will adapt to it",
            )


def _pendulum_reach(task: Task, world: Any, batch: Any, report: ChainReport) -> None:
    """The swing skill assumes the bob strikes the piece at the bottom of its swing: say where it cannot."""
    spec = task.spec
    for i, step in enumerate(spec.skills):
        if step.skill != "swing" or not world.of_type("pendulum"):
            continue
        rows = np.arange(world.size)
        names = np.full(world.size, step.object, dtype=object) if step.object else world.nearest_pendulum(rows)
        for name in dict.fromkeys(names):
            on = rows[names == name]
            b = world.bodies[name]
            bottom = b.position[on] - np.array([0.0, 0.0, b.spec.length])
            gap = np.linalg.norm(bottom - world.piece.position[on], axis=1)
            reach = b.spec.bob_size / 2 + world.piece_reach() + 0.01
            if (gap > reach).mean() > 0.5:
                report.add(
                    "warning",
                    f"skills[{i}]",
                    f"the bob of {name!r} at the bottom of its swing passes {np.median(gap):.3f} m from the piece's "
                    f"centre (it touches at {reach - 0.01:.3f}): the swing skill assumes it strikes the piece there",
                )


STRIKE_SPEED = 0.1  # m/s: a released bob slower than this at the bottom of its swing is taken not to strike


def _pendulums_together(task: Task, world: Any, report: ChainReport) -> None:
    """A swing models one pendulum's strike per action: say where sampled actions release several whose bobs reach
    the piece (an error where most do: the chain cannot model that task)."""
    spec = task.spec
    names = world.of_type("pendulum")
    entry = next((i for i, step in enumerate(spec.skills) if step.skill == "swing"), None)
    if entry is None or len(names) < 2:
        return
    rows = np.arange(world.size)
    striking = []
    for name in names:
        b = world.bodies[name]
        length = b.spec.length
        speed = np.sqrt((b.spin * length) ** 2 + 2 * spec.physics.gravity * length * (1 - np.cos(b.angle)))
        bottom = b.position - np.array([0.0, 0.0, length])
        gap = np.linalg.norm(bottom - world.piece.position[rows], axis=1)
        striking.append((speed >= STRIKE_SPEED) & (gap <= b.spec.bob_size / 2 + world.piece_reach() + 0.01))
    many = np.stack(striking).sum(axis=0) >= 2
    if not many.any():
        return
    both = [n for n, hits in zip(names, striking, strict=True) if (hits & many).any()]
    acts = [f"actions[{i}]" for i, a in enumerate(spec.actions) if a.object in both]
    report.add(
        "error" if many.mean() >= 0.5 else "warning",
        f"skills[{entry}]",
        f"in {share(float(many.mean()))} of sampled actions more than one pendulum ({', '.join(map(repr, both))}) is "
        f"released and swings through the piece: the chain models one strike per action, not several; release one "
        f"per action (bound the others' {', '.join(acts)} to leave them hanging)",
    )


def _sampled(task: Task, report: ChainReport, samples: int, contexts: int, seed: int) -> None:
    """Run sampled actions in sampled contexts through the chain: query ranges and where the chain leaves pieces."""
    from phyplan.compose.chain import coarse_simulator

    sim = coarse_simulator()
    spec = task.spec
    rng = np.random.default_rng(seed)
    per = max(1, samples // contexts)
    spans: dict[tuple[str, str], list[np.ndarray]] = {}
    ranges: dict[tuple[str, str], tuple[float, float]] = {}
    acted = np.zeros(len(spec.skills))
    handed_on = left = late = total = 0
    met_wedge: dict[str, int] = {}
    for c in range(contexts):
        context = task.context(seed, c)  # latents drawn from their ranges
        actions = task.action_space.sample(rng, per)
        try:
            world, batch = sim.chain(task, context, actions)
        except PhyPlanError as exc:
            report.add("error", "skills", f"the chain cannot run on the scene: {exc}")
            return
        if c == 0:
            _pendulum_reach(task, world, batch, report)
            _pendulums_together(task, world, report)
        for key, (lo, hi) in batch.span.items():
            spans.setdefault(key, []).append(np.stack([lo, hi], axis=1))
        ranges.update(batch.ranges)
        acted += np.array([a.sum() for a in batch.acted])
        handed_on += int(batch.handed_on.sum())
        wedge = (
            batch.left
            & (batch.surface != "")
            & np.array([s != "" and world.bodies[s].spec.type == "wedge" for s in batch.surface], dtype=bool)
        )
        for name in batch.surface[wedge]:
            met_wedge[name] = met_wedge.get(name, 0) + 1
        left += int((batch.left & ~wedge).sum())
        late += int((batch.event == "timeout").sum())
        total += len(actions)
    report.samples = total
    for i, (step, n) in enumerate(zip(spec.skills, acted, strict=True)):
        if n == 0:
            report.add(
                "error",
                f"skills[{i}]",
                f"skill {step.skill!r} never acts on the piece in {total} sampled actions: the chain "
                f"{spec.skill_ids} does not fit the scene (the piece never reaches what this skill models)",
            )
    if handed_on:
        report.add(
            "warning",
            "skills",
            f"in {handed_on} of {total} sampled actions the chain ends with the piece in flight (e.g. it slides off "
            "an edge): free flight carries it on to a surface; end the chain with `throw` to say so",
        )
    for name, count in met_wedge.items():
        report.add(
            "warning",
            "skills",
            f"in {count} of {total} sampled actions the piece meets the wedge {name!r} and no `bounce` of the chain "
            "handles it: it is taken to land there",
        )
    if left:
        report.add(
            "warning",
            "skills",
            f"in {left} of {total} sampled actions the piece comes down on a surface that is not a landing surface "
            "and no later skill moves it on: it is taken to rest there",
        )
    if late:
        report.add(
            "warning",
            "physics.max_time",
            f"in {late} of {total} sampled actions the piece has not landed by max_time = {spec.physics.max_time} s",
        )
    for key in sorted(spans):
        v = np.concatenate(spans[key])
        v = v[~np.isnan(v).any(axis=1)]
        if not len(v) or key not in ranges:
            continue
        a, b = ranges[key]
        tol = 1e-6 * max(1.0, abs(a), abs(b))
        outside = float(((v[:, 0] < a - tol) | (v[:, 1] > b + tol)).mean()) * len(v) / total
        q = QueryRange(key[0], key[1], float(v[:, 0].min()), float(v[:, 1].max()), (a, b), outside)
        report.ranges.append(q)
        if outside > 0:
            report.add(
                "warning",
                "skills",
                f"skill {q.skill!r} is queried at {q.input} = {q.low:.3g}..{q.high:.3g}, outside its training range "
                f"{a:.3g}..{b:.3g} in {share(outside)} of sampled actions: it extrapolates there; "
                + COVER_HINT.format(file=report.file),
            )


def _reach(
    task: Task, report: ChainReport, contexts: int, actions: int, confirm: int, seed: int, refuse: float | None
) -> None:
    """Is the goal within the actions' reach? Errors where it is not in (nearly) every sampled context."""
    from phyplan.compose.reach import REFUSE_SHARE, findings, reachability

    report.reach = reachability(task, contexts=contexts, actions=actions, confirm=confirm, seed=seed)
    hint = COVER_HINT.format(file=report.file) if any(r.outside > 0 for r in report.ranges) else None
    for level, path, message in findings(task, report.reach, hint, REFUSE_SHARE if refuse is None else refuse):
        report.add(level, path, message)


def fidelity(task: Task, n: int, seed: int = 0, fine: str = "pybullet") -> dict[str, Any]:
    """Coarse-vs-fine landing error (xy, m) of ``n`` random actions, each in its own context (true latents)."""
    from phyplan.compose.chain import coarse_simulator
    from phyplan.core.factory import make_simulator

    coarse, sim = coarse_simulator(), make_simulator(fine)
    rng = np.random.default_rng([seed, 0xF1DE])
    errors, actions = [], []
    try:
        for i in range(n):
            context = task.context(seed, i)
            a = task.action_space.sample(rng, 1)
            c = coarse.landings(task, context, a)[0]
            f = sim.landings(task, context, a)[0]
            errors.append(float(np.hypot(*(c[:2] - f[:2]))))
            actions.append(a[0])
    finally:
        sim.close()
    e = np.array(errors)
    k = int(e.argmax())
    return {
        "n": n,
        "median": float(np.median(e)),
        "p90": float(np.percentile(e, 90)),
        "worst": float(e[k]),
        "worst_action": task.action_space.to_dict(actions[k]),
        "errors": errors,
    }


def analyse(
    task: Task,
    file: str | None = None,
    *,
    samples: int = 512,
    contexts: int = 8,
    seed: int = 0,
    fidelity_n: int = 0,
    reach_contexts: int = 12,
    reach_actions: int = 192,
    confirm: int = 3,
    refuse_share: float | None = None,
) -> ChainReport:
    """Everything ``phyplan check`` says about ``task``'s skill chain (see the module's docstring); the reachability
    search (:mod:`phyplan.compose.reach`) runs on ``reach_contexts`` contexts (0: not at all)."""
    report = ChainReport(file or task.source)
    if not task.spec.skills:
        report.add(
            "warning", "skills", "no skill chain: the coarse simulator (and the phyplan planner) cannot model it"
        )
        return report
    classes = _chain_vs_scene(task, report)
    if report.errors:
        return report
    _latents(task, classes, report)
    _sampled(task, report, samples, contexts, seed)
    if reach_contexts > 0 and not report.errors:
        _reach(task, report, reach_contexts, reach_actions, confirm, seed, refuse_share)
    if fidelity_n > 0 and not report.errors:
        report.fidelity = fidelity(task, fidelity_n, seed)
    return report


def cover_ranges(task: Task, margin: float = 0.1, samples: int = 512) -> dict[str, dict[str, tuple[float, float]]]:
    """Per learned skill of the chain, the input ranges that cover where the task queries it: each input's training
    range widened to the sampled queries plus ``margin`` of their spread. Time inputs are left alone (long
    flights, slides and swings are chained piecewise); skills queried inside their ranges are left out."""
    from phyplan.core.registry import get_registry

    report = ChainReport(task.source)
    _sampled(task, report, samples, 8, 0)
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for r in report.ranges:
        cls = get_registry().load("skill", r.skill)
        if r.outside == 0 or r.input == getattr(cls, "time_input", None) or not hasattr(cls, "generate"):
            continue
        pad = margin * max(r.high - r.low, 1e-3)
        a, b = r.trained
        out.setdefault(r.skill, {})[r.input] = (min(a, r.low - pad), max(b, r.high + pad))
    return out
