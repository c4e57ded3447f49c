"""The PhyPlan planner: tree search over fast skill-composed predictions, corrected by a GP after each real trial.

Algorithm 1 of the paper, with these deliberate choices (each an option):

* one tree level per action parameter; each node holds ``samples`` (D) values of its parameter drawn uniformly,
  a fresh tree per trial;
* a node is expanded by scoring all D children in one batched call to the model simulator, each child completed
  with uniform values for the parameters below it (the reference code scored children one at a time);
* selection by UCB, v + ``ucb``·sqrt(log N / n), on rewards clipped to [-1, 1] (the reference used unbounded
  rewards, which let one bad rollout swamp the exploration term); plain mean backup (no softmax backup);
* leaf value = coarse reward + μ_GP(A) + sqrt(``beta``)·σ_GP(A); values of complete actions are cached;
* ``iterations`` (K, 12) descents, no early stop; then (``aim``, not in the paper) local rounds from the best
  candidate: each scores a cloud of ``samples`` points around the best so far, fits the corrected landing point
  as an affine function of the action over the cloud and puts the next round's first point where that fit lands
  on the goal (a least-norm, ridge-damped step within a trust region), the cloud shrinking to the step still to go
  (from ``refine``/5 to 4·``refine``). The tree finds the basin; aiming finds the goal's centre in it, which a
  tree's uniform samples reach only to a few centimetres. With ``correct="reward"`` (no landing to aim) one batch
  around the best with spread ``refine`` is scored instead;
* the executed action is the best by the final value among the search's ``rescore`` best distinct candidates and
  the aimed ones: P(success) + reward, as expectations over the latent settings that stand for the belief. The
  chance of success is the goal footprint's mass under a Gaussian landing error per axis with std
  sqrt(``landing_spread``² + σ_GP²): before any trial ``landing_spread`` (2.5 cm, the order of the coarse model's
  landing error over random actions, ``benchmarks/fidelity.py``), after it the GP's posterior std added; it
  prefers landings well inside the goal to ones at its edge, the reward keeps a gradient where the chance is 0;
* after each real trial, the discrepancy trains a GP over normalised actions (``adapt``), and the latent parameters
  are estimated from the observed trajectory (``infer_latents``); the model is then conditioned on the estimates
  and the discrepancy is recomputed for every past trial under the updated model. With ``correct="reward"`` the GP
  learns η = r_real − r_sim, as in the paper; with ``correct="landing"`` (the default, not in the paper) two GPs
  learn the landing point's error in x and y, and the leaf value is the reward of the corrected landing point plus
  sqrt(β)·σ/d_init: a reward discrepancy cannot tell in which direction a prediction is off, a landing error can;
* hidden parameters (``belief``, not in the paper): with "posterior" (the default over the coarse model), a
  :class:`phyplan.belief.LatentBelief` holds each latent's prior (the task file's range) and, after each real trial,
  its posterior: the inverse models' estimates (``estimate_std``, a fraction of the prior range) and the observed
  landing point under the coarse model's prediction (``landing_std``, metres) are its likelihoods. The tree search
  and the aim rounds run on the posterior mean; the final choice is scored over ``particles`` latent settings
  drawn from the belief. With "point" (the paper's way, and the ablation) the model is conditioned on the mean of
  the estimates so far (the task file's nominal values before any). Without ``infer_latents`` the belief stays at
  the prior;
* the landing GPs' output scale has a prior centred on ``landing_spread``² (a landing error of centimetres): with
  the reward GP's prior (mean 0.5) one observed trial made σ_GP tens of centimetres everywhere else, and the
  exploration bonus and the chance of success then followed the GP's prior, not the data;
* with ``perception`` (the paper's "PhyPlan"; off: "PhyPlan – No Perception"), the planner sees the world only
  through the task's camera: the goal and the piece come from a frame of the scene, and each real trial's landing
  point and the track used for latent inference from frames of the rollout (:class:`phyplan.perception.Perceiver`),
  and the model composes skills trained on tracks a camera perceived, as in the paper (``skill_data``: "truth" or
  "perception"; by default the one that goes with ``perception``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field

from phyplan.belief import LatentBelief
from phyplan.core.errors import PerceptionError
from phyplan.core.factory import make_simulator
from phyplan.core.options import PluginOptions
from phyplan.core.planner import Planner
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, PlanReport
from phyplan.gp import DiscrepancyGP

if TYPE_CHECKING:
    from phyplan.perception.perceiver import Seen


def _in_box(offset: np.ndarray, half: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """P(|offset + ε| ≤ half per axis) for ε ~ N(0, sigma²) per axis: rows of (B, 2) arrays."""
    import torch

    def ndtr(z: np.ndarray) -> np.ndarray:
        return torch.special.ndtr(torch.from_numpy(np.asarray(z, dtype=np.float64))).numpy()

    return np.prod(ndtr((half - offset) / sigma) - ndtr((-half - offset) / sigma), axis=1)


def _aim_step(offsets: np.ndarray, landings: np.ndarray, goal: np.ndarray, trust: float) -> np.ndarray:
    """The action step that puts the landing on ``goal`` by an affine fit landing ≈ l0 + J·offset over the cloud
    (least squares, ridge-damped), shortened to at most ``trust`` (normalised units)."""
    design = np.column_stack([np.ones(len(offsets)), offsets])
    coef, *_ = np.linalg.lstsq(design, landings, rcond=None)
    l0, jac = coef[0], coef[1:].T  # (2,), (2, dim)
    ridge = 1e-6 * np.trace(jac @ jac.T) + 1e-12
    step = jac.T @ np.linalg.solve(jac @ jac.T + ridge * np.eye(len(l0)), goal - l0)  # the least-norm step
    norm = float(np.linalg.norm(step))
    return step * (trust / norm) if norm > trust else step


class _Node:
    __slots__ = ("children", "n", "v", "values")

    def __init__(self, values: np.ndarray):
        self.values = values  # (D,) unit values of this level's parameter
        self.n = np.zeros(len(values))
        self.v = np.zeros(len(values))
        self.children: list[_Node | None] = [None] * len(values)


class PhyPlanPlanner(Planner):
    """MCTS over the coarse (skill-composed) simulator with GP reward correction and latent inference."""

    id = "phyplan"

    class Options(PluginOptions):
        """PhyPlan's search, correction, latent inference and perception (see the module docstring)."""

        samples: int = Field(20, ge=2, description="values drawn per tree level (D), and the refine batch's size")
        iterations: int = Field(12, ge=1, description="tree descents per trial (K)")
        ucb: float = Field(0.5, ge=0, description="UCB exploration weight on rewards clipped to [-1, 1]")
        beta: float = Field(0.25, ge=0, description="exploration bonus: sqrt(beta) times the GP's std")
        refine: float = Field(0.03, ge=0, description="spread of the local batch around the best (normalised; 0: off)")
        adapt: bool = Field(True, description="correct the model with a GP of the real trials' discrepancy")
        correct: Literal["landing", "reward"] = Field(
            "landing", description="what the GP learns: the landing point's error, or the reward's (the paper's)"
        )
        infer_latents: bool = Field(True, description="estimate hidden parameters from each observed trajectory")
        skills: str = Field("pinn", description="variant of the learned skills the coarse model composes")
        skill_data: Literal["truth", "perception"] | None = Field(
            None, description="skills trained on ground truth or on perceived tracks (default: as perception)"
        )
        simulator: str = Field("skills", description="the model simulator the search scores actions with")
        perception: bool | str = Field(
            False, description="see the world through the task's camera (true, or a perception plugin id)"
        )
        belief: Literal["posterior", "point"] | None = Field(
            None, description="hidden parameters as a posterior or a point estimate (default: posterior over skills)"
        )
        particles: int = Field(4, ge=1, description="latent settings drawn from the belief to score a candidate")
        rescore: int = Field(30, ge=1, description="best search candidates rescored over the belief")
        estimate_std: float = Field(0.07, gt=0, description="likelihood std of an estimate (fraction of the range)")
        landing_std: float = Field(0.08, gt=0, description="likelihood std of the observed landing point (m)")
        aim: int = Field(
            6, ge=0, description="local rounds after the search that aim the corrected landing at the goal"
        )
        landing_spread: float = Field(
            0.025, ge=0, description="prior std (m, per axis) of the model's landing error, for P(success)"
        )

    def __init__(self, task: Task, **options: Any):
        super().__init__(task)
        o = self.options = self.Options(**options)
        self.samples, self.iterations, self.ucb, self.beta, self.refine = (
            o.samples, o.iterations, o.ucb, o.beta, o.refine
        )  # fmt: skip
        self.adapt, self.correct, self.infer = o.adapt, o.correct, o.infer_latents
        belief = o.belief or ("posterior" if o.simulator == "skills" else "point")  # a fine model is too slow for it
        self.particles, self.rescore, self.aim, self.landing_spread = o.particles, o.rescore, o.aim, o.landing_spread
        self.estimate_std, self.landing_std = o.estimate_std, o.landing_std
        self.belief = LatentBelief(task.spec.latents if belief == "posterior" else [])
        skill_data = o.skill_data or ("perception" if o.perception else "truth")  # as the paper pairs them
        coarse: dict[str, Any] = {"variant": o.skills, "data": skill_data} if o.simulator == "skills" else {}
        self.model = make_simulator(o.simulator, **coarse)
        dim = task.action_space.dim
        spread = o.landing_spread if o.landing_spread > 0 else None  # the landing error's prior scale (m)
        self.gps = [DiscrepancyGP(dim)] if o.correct == "reward" else [DiscrepancyGP(dim, scale=spread) for _ in "xy"]
        self.latents: dict[str, float] = {}
        self._estimates: dict[str, list[float]] = {}
        self.perceiver = None
        if o.perception:
            from phyplan.perception import Perceiver

            self.perceiver = Perceiver(task, "color" if o.perception is True else str(o.perception))
        self._calls = 0  # model evaluations of the current propose()
        self._world: Context | None = None  # what the camera films (perception); the planner reads only the frames
        self._seen: Seen | None = None

    # -- perception: what the planner is shown, in place of the true context and outcomes ----------------------
    def start(self, context: Context) -> None:
        if self.perceiver is None:
            return super().start(context)
        self._world = context.public()
        perceived, self._seen = self.perceiver.perceive_context(self._world, key=(context.index, 0))
        super().start(perceived)

    def observe(self, observation: Observation) -> None:
        if self.perceiver is None:
            return super().observe(observation)
        assert self._world is not None and self.context is not None
        track = self.infer and bool(self.task.spec.latents)  # the landing point alone, unless a track is needed
        try:
            outcome, seen = self.perceiver.perceive_outcome(
                self._world,
                observation.action,
                observation.outcome,
                track=track,
                key=(self._world.index, len(self.history) + 1),
            )
        except PerceptionError as exc:  # the camera lost the piece: nothing was observed to learn from
            if self.report is not None:
                self.report = replace(self.report, notes=f"{self.report.notes} perception: {exc}".strip())
            return None
        if self.report is not None and self._seen is not None:
            self.report = replace(self.report, perception={"scene": self._seen, "rollout": seen})
        super().observe(Observation(observation.action, outcome, self.task.score(self.context, outcome)))

    # -- the model the search queries -------------------------------------------------------------------
    def _model_context(self) -> Context:
        assert self.context is not None
        return self.context.with_latents({**self.task.nominal_latents(), **self.latents})

    def _rewards(self, unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coarse rewards and landing points of a batch of normalised actions."""
        space, ctx = self.task.action_space, self._model_context()
        landing = self.model.landings(self.task, ctx, space.denormalise(unit))
        d = np.hypot(landing[:, 0] - ctx.goal[0], landing[:, 1] - ctx.goal[1])
        return 1.0 - d / ctx.init_distance, landing

    def _start(self, context: Context) -> None:
        for gp in self.gps:
            gp.reset()
        self.belief.reset()
        self.latents, self._estimates = self.belief.mean(), {}

    def _observe(self, observation: Observation) -> None:
        if self.infer:
            assert self.context is not None
            found = self.model.infer_latents(self.task, self._model_context(), observation.action, observation.outcome)
            for name, value in found.items():
                self._estimates.setdefault(name, []).append(value)
            if self.belief:
                for lat in self.task.spec.latents:
                    if lat.name in found:
                        sigma = self.estimate_std * (lat.high - lat.low)
                        self.belief.observe_estimate(lat.name, found[lat.name], sigma)
                ctx, action = self._model_context(), observation.action
                self.belief.observe_landing(
                    lambda latents: self.model.landings(self.task, ctx.with_latents(latents), action)[0],
                    np.array(observation.outcome.landing),
                    self.landing_std,
                )
                self.latents = self.belief.mean()
            else:
                self.latents = {k: float(np.mean(v)) for k, v in self._estimates.items()}
        self._refit()

    def _final(
        self, unit: np.ndarray, settings: list[dict[str, float]], weights: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, coarse reward, corrected landing) of each candidate for the final choice, as expectations over
        the latent ``settings``: value = P(success) + reward, where the corrected landing's error is Gaussian per
        axis with std sqrt(``landing_spread``² + σ_GP²) (``landing_spread`` alone before any real trial); the
        chance of success prefers landings well inside the goal to ones at its edge."""
        assert self.context is not None
        space, ctx = self.task.action_space, self._model_context()
        actions, d0, goal = space.denormalise(unit), ctx.init_distance, ctx.goal
        half = np.asarray(self.task.goal_size, dtype=np.float64)[:2] / 2
        value, sim, landing = np.zeros(len(unit)), np.zeros(len(unit)), np.zeros((len(unit), 3))
        predictions = [gp.predict(unit) for gp in self.gps] if self.correct == "landing" else []
        self._calls += len(unit) * len(settings)
        for latents, w in zip(settings, weights, strict=True):
            at = self.model.landings(self.task, ctx.with_latents({**ctx.latents, **latents}), actions)
            r = 1.0 - np.hypot(at[:, 0] - goal[0], at[:, 1] - goal[1]) / d0
            if self.correct == "landing":
                (mx, sx), (my, sy) = predictions
                corrected = at[:, :2] + np.stack([mx, my], axis=1)
                v = 1.0 - np.hypot(*(corrected - np.asarray(goal[:2])).T) / d0
                v = np.clip(v, -1.0, 1.0) + math.sqrt(self.beta) * np.hypot(sx, sy) / d0
                sigma = np.sqrt(self.landing_spread**2 + np.stack([sx, sy], axis=1) ** 2)
                p = _in_box(corrected - np.asarray(goal[:2]), half, sigma) if self.landing_spread > 0 else 0.0
            else:  # the paper's value: the corrected reward
                v, _, _ = self._corrected(unit, r, at)
                corrected, p = at[:, :2], 0.0
            value = value + w * (p + v)
            sim, landing = sim + w * r, landing + w * np.column_stack([corrected, at[:, 2]])
        return value, sim, landing

    def _refit(self) -> None:
        if not (self.adapt and self.history):
            return
        unit = self.task.action_space.normalise(np.array([o.action for o in self.history]))
        sim, landing = self._rewards(unit)
        if self.correct == "reward":
            self.gps[0].set_data(unit, np.array([o.score.reward for o in self.history]) - sim)
            return
        real = np.array([o.outcome.landing for o in self.history])
        for axis, gp in enumerate(self.gps):
            gp.set_data(unit, real[:, axis] - landing[:, axis])

    def _corrected(
        self, unit: np.ndarray, sim: np.ndarray, landing: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, mean correction, std) of each candidate: the coarse reward corrected by the GP(s)."""
        if self.correct == "reward":
            mean, std = self.gps[0].predict(unit)
            return np.clip(sim, -1.0, 1.0) + mean + math.sqrt(self.beta) * std, mean, std
        assert self.context is not None
        (mx, sx), (my, sy) = (gp.predict(unit) for gp in self.gps)
        d0, goal = self.context.init_distance, self.context.goal
        corrected = 1.0 - np.hypot(landing[:, 0] + mx - goal[0], landing[:, 1] + my - goal[1]) / d0
        std = np.hypot(sx, sy) / d0
        return np.clip(corrected, -1.0, 1.0) + math.sqrt(self.beta) * std, corrected - sim, std

    def _aim(self, start: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``aim`` local rounds on the posterior-mean model from ``start``: each scores a cloud around the best so
        far (with the point the last round's affine fit of landing on action put on the goal, and the point
        half-way to it) and sizes the cloud to the length of the step still to go (``refine``/5 to 4·``refine``;
        the step is trusted up to three times the cloud's size). Returns the best
        ``samples`` points it scored (by the final value under the posterior mean)."""
        assert self.context is not None
        dim, d, goal = self.task.action_space.dim, self.samples, np.asarray(self.context.goal[:2])
        best_u, best_v, spread, aimed = start, -math.inf, self.refine, start
        seen_u, seen_v = [], []
        for _ in range(self.aim):
            cloud = best_u + rng.normal(0.0, spread, (d, dim))
            cloud[0], cloud[1] = aimed, 0.5 * (best_u + aimed)
            cloud = np.clip(cloud, 0.0, 1.0)
            v, _, landing = self._final(cloud, [{}], np.ones(1))
            seen_u.append(cloud)
            seen_v.append(v)
            step = _aim_step(cloud[2:] - best_u, landing[2:, :2], goal, 3.0 * spread)
            aimed = np.clip(best_u + step, 0.0, 1.0)
            if v.max() > best_v:
                best_u, best_v = cloud[int(np.argmax(v))], float(v.max())
            spread = float(np.clip(np.linalg.norm(step), 0.2 * self.refine, 4.0 * self.refine))
        units, values = np.concatenate(seen_u), np.concatenate(seen_v)
        return units[np.argsort(-values, kind="stable")[:d]]

    # -- the search -------------------------------------------------------------------------------------
    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        dim, d = self.task.action_space.dim, self.samples
        seen_a: list[np.ndarray] = []
        seen_v: list[np.ndarray] = []
        seen_r: list[np.ndarray] = []
        seen_l: list[np.ndarray] = []

        self._calls = 0

        def evaluate(unit: np.ndarray) -> np.ndarray:
            self._calls += len(unit)
            sim, landing = self._rewards(unit)
            value, _, _ = self._corrected(unit, sim, landing)
            seen_a.append(unit)
            seen_v.append(value)
            seen_r.append(sim)
            seen_l.append(landing)
            return value

        def expand(prefix: list[float]) -> _Node:
            node = _Node(rng.random(d))
            level = len(prefix)
            batch = np.empty((d, dim))
            batch[:, :level] = prefix
            batch[:, level] = node.values
            batch[:, level + 1 :] = rng.random((d, dim - level - 1))
            node.v[:] = evaluate(batch)
            node.n[:] = 1
            return node

        root = expand([])
        for _ in range(self.iterations):
            node, prefix, path = root, [], []
            while True:
                score = node.v + self.ucb * np.sqrt(np.log(node.n.sum()) / node.n)
                j = int(np.argmax(score))
                path.append((node, j))
                prefix.append(float(node.values[j]))
                if len(prefix) == dim:
                    value = float(node.v[j])  # a complete action: its (cached) value
                    break
                child = node.children[j]
                if child is None:
                    child = node.children[j] = expand(prefix)
                    value = float(child.v.max())
                    break
                node = child
            for n, j in path:
                n.v[j] = (n.v[j] * n.n[j] + value) / (n.n[j] + 1)
                n.n[j] += 1

        units, values = np.concatenate(seen_a), np.concatenate(seen_v)
        _, first = np.unique(units, axis=0, return_index=True)
        top = units[first[np.argsort(-values[first], kind="stable")][: self.rescore]]
        # aiming needs the corrected landing: a reward correction cannot say where the landing goes
        aims = self.aim > 0 and self.refine > 0 and self.correct == "landing"
        pool = [top]
        if aims:
            pool.append(self._aim(top[0], rng))
        elif self.refine > 0:  # one local batch around the best (the reward correction's refinement)
            pool.append(np.clip(top[0] + rng.normal(0.0, self.refine, (d, dim)), 0.0, 1.0))
        # the final choice, among the search's best distinct candidates and the aimed ones: the best expected
        # value (chance of success and reward) over latent settings that stand for the belief
        settings, weights = self.belief.particles(self.particles) if self.belief else ([], np.zeros(0))
        candidates = np.concatenate(pool)
        v, r, landing = self._final(candidates, settings or [{}], weights if settings else np.ones(1))
        seen_a.append(candidates)
        seen_v.append(v)
        seen_r.append(r)
        seen_l.append(landing)
        units, values = np.concatenate(seen_a), np.concatenate(seen_v)
        best = len(units) - len(v) + int(np.argmax(v))
        evaluations = self._calls
        space = self.task.action_space
        sims = np.concatenate(seen_r)
        _, mean, std = self._corrected(
            units[best : best + 1], sims[best : best + 1], np.concatenate(seen_l)[best : best + 1]
        )
        self.report = PlanReport(
            candidates=space.denormalise(units),
            values=values,
            landings=np.concatenate(seen_l),
            chosen=best,
            predicted_reward=float(sims[best]),
            scalars={
                "gp_mean": float(mean[0]),
                "gp_std": float(std[0]),
                "model_evaluations": float(evaluations),
                "latent_settings": float(max(len(settings), 1)),
                **{f"{k}_std": v for k, v in self.belief.std().items()},
            },
            latents=dict(self.latents),
            predicted=self.model.rollout(self.task, self._model_context(), space.denormalise(units[best]))[0],
        )
        return space.denormalise(units[best])

    def close(self) -> None:
        self.model.close()
        if self.perceiver is not None:
            self.perceiver.close()
