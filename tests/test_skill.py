"""The Skill interface, through the analytic projectile: batched forward, residual, save/load and its errors."""

from __future__ import annotations

import json

import pytest
import torch

from phyplan.core import PhyPlanError, WeightsError, make_skill
from phyplan.plugins.skills.projectile import Projectile


def test_batched_forward_and_zero_residual():
    skill = make_skill("projectile", gravity=9.8)
    x = torch.tensor([[0.5, 0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 0.5, -1.0, 0.0]])
    y = skill.forward(x)
    assert y[0].tolist() == pytest.approx([1.0, 1.0 + 1.5 - 0.5 * 9.8 * 0.25, 2.0, 3.0 - 4.9])
    assert y[1].tolist() == pytest.approx([1.0, 0.5, -1.0, 0.0])
    big = torch.rand(10_000, 5)
    assert skill.forward(big).shape == (10_000, 4)
    assert skill.residual(big).abs().max() < 1e-4


def test_shape_and_nan_errors():
    skill = Projectile()
    with pytest.raises(PhyPlanError, match=r"expected inputs of shape \(B, 5\)"):
        skill.forward(torch.zeros(3, 4))
    with pytest.raises(PhyPlanError, match="non-finite value for input row 1"):
        skill.forward(torch.tensor([[0.1, 0, 0, 0, 0], [float("nan"), 0, 0, 0, 0]]))


def test_save_load_round_trip_and_errors(tmp_path):
    path = tmp_path / "w" / "projectile.pt"
    Projectile(gravity=3.7).save(path)
    assert Projectile.load(path).gravity == 3.7
    assert not list(path.parent.glob(".*.tmp")), "no temporary files left behind"
    with pytest.raises(WeightsError, match="weights file not found"):
        Projectile.load(tmp_path / "missing.pt")
    meta = path.with_suffix(".pt.json")
    config = json.loads(meta.read_text())
    meta.write_text(json.dumps({**config, "inputs": ["t"]}))
    with pytest.raises(WeightsError, match="inputs is \\['t'\\], but this code expects"):
        Projectile.load(path)
    meta.write_text(json.dumps(config))
    path.write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="corrupt weights file"):
        Projectile.load(path)
    meta.write_text("{")
    with pytest.raises(WeightsError, match="corrupt weights config"):
        Projectile.load(path)


@pytest.mark.parametrize("skill_id", ["throw", "slide", "swing", "hit", "bounce"])
def test_the_inference_pass_is_the_forward_pass(skill_id):
    """A chain's queries go through a lighter pass (layer by layer, tanh as 2·sigmoid(2x) - 1): the outputs of the
    modules' forward pass, to float32 rounding, over the whole training range; and a row's answer does not depend on
    where in the batch it is (torch's sigmoid kernel, tried for the activation, broke that)."""
    skill = make_skill(skill_id)
    lo, hi = (torch.tensor([skill.input_ranges[k][i] for k in skill.inputs]) for i in (0, 1))
    x = lo + (hi - lo) * torch.rand(2001, len(skill.inputs), generator=torch.Generator().manual_seed(0))
    with torch.inference_mode():
        y = skill._infer(x.clone())
        torch.testing.assert_close(y, skill._forward(x), rtol=0.0, atol=2e-5)
        assert torch.equal(skill._infer(x.flip(0)), y.flip(0))
