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
