"""The learned parts do something: each shipped learned skill is accurate on held-out fine-simulator data and beats
the formula of its own ansatz there, each shipped baseline beats itself with zeroed weights, and the checks fail when
the learning is taken out (the weights zeroed, or never trained).

A skill's check compares it with rollouts of the fine simulator at inputs no training run used (the validation seed
of :func:`phyplan.pinn.validation_data`), never with the formula inside its own ansatz: a check against the formula
would pass with the network switched off.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from phyplan.core import get_registry, make_planner
from phyplan.pinn import SHIPPED_VARIANTS, NetworkSkill, relative_l2, validation_data
from phyplan.pinn.ablation import has_ansatz, zeroed

LIMIT = 0.05  # rel. L2 on held-out fine-simulator rollouts, every output, every shipped skill
GAIN = 0.8  # the network must remove at least a fifth of its formula's error on the same data

REG = get_registry()
SKILLS = [i for i in REG.ids("skill") if isinstance(c := REG.load("skill", i), type) and issubclass(c, NetworkSkill)]


@pytest.fixture(scope="module")
def held_out():
    cache: dict[str, object] = {}

    def get(skill_id: str):
        if skill_id not in cache:
            cache[skill_id] = validation_data(REG.load("skill", skill_id))[0]
        return cache[skill_id]

    return get


def accuracy_problems(skill: NetworkSkill, data) -> list[str]:
    """What is wrong with ``skill`` on held-out ``data``: too large an error, or no better than its formula."""
    error = relative_l2(skill, data)
    problems = []
    if not error < LIMIT:
        problems.append(f"{skill.id} {skill.variant}: rel. L2 {error:.3g} on held-out rollouts, limit {LIMIT}")
    if has_ansatz(type(skill)):
        formula = relative_l2(zeroed(skill), data)
        if not error <= GAIN * formula:
            problems.append(
                f"{skill.id} {skill.variant}: rel. L2 {error:.3g} against {formula:.3g} for its formula alone; "
                f"the network must bring it to {GAIN} of that or below"
            )
    return problems


@pytest.mark.parametrize("variant", SHIPPED_VARIANTS)
@pytest.mark.parametrize("skill_id", SKILLS)
@pytest.mark.slow
def test_each_shipped_skill_is_accurate_and_beats_its_formula(skill_id, variant, held_out):
    skill = REG.load("skill", skill_id)(variant)
    assert accuracy_problems(skill, held_out(skill_id)) == []


@pytest.mark.slow
@pytest.mark.parametrize("skill_id", SKILLS)
def test_the_accuracy_check_fails_without_the_learning(skill_id, held_out):
    cls = REG.load("skill", skill_id)
    for variant in SHIPPED_VARIANTS:
        assert accuracy_problems(zeroed(cls(variant)), held_out(skill_id)), f"{skill_id} {variant} zeroed"
        assert accuracy_problems(cls(variant, weights=None), held_out(skill_id)), f"{skill_id} {variant} untrained"


def test_zeroing_leaves_the_formula():
    hit = REG.load("skill", "hit")()
    x = torch.tensor([[2.0, 0.5, 0.1, 0.8, 1.0]])  # u, m_bob, m_piece, e, flat
    u, mb, mp, e, _ = x[0].tolist()
    ideal = [(1 + e) * mb / (mb + mp) * u, (mb - e * mp) / (mb + mp) * u]
    assert zeroed(hit)._forward(x)[0].tolist() == pytest.approx(ideal, rel=1e-6)
    assert hit._forward(x)[0].tolist() != pytest.approx(ideal, rel=1e-6)  # the shipped network does correct it


def _first_rewards(planner, task, sim, contexts: int = 6) -> float:
    """Mean reward of the first proposal over held-out contexts (seed 0; the baselines trained on another seed)."""
    rewards = []
    for c in range(contexts):
        context = task.context(0, c)
        planner.start(context)
        action = planner.propose(np.random.default_rng(c))
        rewards.append(task.score(context, sim.rollout(task, context, action)[0]).reward)
    planner.close()
    return float(np.mean(rewards))


@pytest.mark.parametrize("task_id", ["launch", "slide", "bounce", "bridge"])
@pytest.mark.parametrize("planner_id", ["dqn-noadapt", "ppo-noadapt"])
@pytest.mark.slow
def test_each_shipped_baseline_beats_itself_with_zeroed_weights(planner_id, task_id, tasks, sim):
    task = tasks[task_id]
    trained = _first_rewards(make_planner(planner_id, task), task, sim)
    blank = make_planner(planner_id, task)
    with torch.no_grad():
        for p in (blank.net if planner_id.startswith("dqn") else blank.policy).parameters():
            p.zero_()
    assert trained > _first_rewards(blank, task, sim) + 0.2


@pytest.mark.slow
def test_skills_eval_has_a_formula_row_and_says_where_the_network_does_not_beat_it(capsys, held_out):
    from phyplan.cli import main

    assert main(["skills", "eval", "--skill", "hit", "--skill", "bounce"]) == 0
    lines = capsys.readouterr().out.splitlines()
    table = [line.split() for line in lines[1:] if not line.startswith("note: ")]
    rows = {(cells[0], cells[1]): [float(v) for v in cells[3:5]] for cells in table}
    notes = {line for line in lines if line.startswith("note: ")}
    for skill_id in ("hit", "bounce"):
        formula = rows[(skill_id, "formula")]
        assert formula[0] == pytest.approx(
            relative_l2(zeroed(REG.load("skill", skill_id)()), held_out(skill_id)), rel=6e-3
        )
        for variant in SHIPPED_VARIANTS:
            for where, mine, theirs in zip(("inside", "outside"), rows[(skill_id, variant)], formula, strict=True):
                said = any(n.startswith(f"note: {skill_id} {variant} does not beat its formula {where}") for n in notes)
                if mine != theirs:  # equal as printed (3 digits): the note follows digits the table does not show
                    assert said == (mine > theirs), (skill_id, variant, where)
