"""Latents beyond friction: bounce infers a wedge's restitution and hit the piece's mass from one fine-simulator track,
through Skill.infer (the inverse problems)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from phyplan.core import Task, make_simulator
from phyplan.taskfile.schema import validate_task_dict
from phyplan.taskfile.task import load_task


@pytest.fixture(scope="module")
def coarse():
    return make_simulator("skills")


def with_latent(name: str, latent: dict, **changes: object) -> Task:
    data = load_task(name).spec.model_dump(mode="json")
    for path, value in changes.items():
        index, key = path.split(".")
        data["objects"][int(index)][key] = value
    data["latents"] = [latent]
    return Task(validate_task_dict(data, "<test>"))


def estimates(task: Task, coarse, sim, truths, actions) -> np.ndarray:
    name = task.spec.latents[0].name
    out = []
    for truth in truths:
        context = task.context(0, 0).with_latents({name: truth})
        for a in actions:
            outcome = sim.rollout(task, context, np.array(a))[0]
            out.append(coarse.infer_latents(task, context.public(), np.array(a), outcome)[name] / truth - 1)
    return np.array(out)


# the 5%: met since the fine simulator's impacts stopped depending on the step phase and bounce was retrained
# on that data (the bounds were 0.06 / 0.11 before; worst now 0.015 / 0.017)
@pytest.mark.parametrize("incline,tol", [(math.pi / 3, 0.05), (math.pi / 4, 0.05)])
@pytest.mark.slow
def test_bounce_recovers_the_wedge_restitution(coarse, sim, incline, tol):
    lat = {"name": "wedge_e", "object": "wedge", "property": "restitution", "low": 0.5, "high": 1.0}
    task = with_latent("bounce", lat, **{"1.incline": incline})
    err = estimates(task, coarse, sim, (0.6, 0.8, 0.95), ([0.5, 0.7], [2.0, 1.3], [-1.0, 1.0]))
    assert np.abs(err).max() < tol, err


def test_hit_estimates_the_piece_mass(coarse, sim):
    lat = {"name": "ball_mass", "object": "ball", "property": "mass", "low": 0.001, "high": 0.05}
    task = with_latent("launch", lat, **{"3.bob_mass": 0.1})
    err = estimates(task, coarse, sim, (0.02, 0.045), ([0.5, 0.7], [1.0, 1.3]))
    # one speed measures the mass ratio weakly (v ∝ 1/(1 + m/M)): 0.1% of speed is ~1% of mass here; with impacts
    # that do not depend on the step phase the estimate is within 5% (the bound was a 15% median before; worst now 1.2%)
    assert np.abs(err).max() < 0.05, err
    assert ("sphere", "mass") in coarse.skill("hit").infers
