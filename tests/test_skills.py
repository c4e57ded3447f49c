"""The learned skills, with their shipped weights, against closed-form physics; their files; training; inversion."""

from __future__ import annotations

import json
import math
import shutil
import warnings

import numpy as np
import pytest
import torch

from phyplan.core import PhyPlanError, WeightsError, make_skill
from phyplan.pinn import OutOfRangeWarning, fit
from phyplan.pinn.train import sample_inputs
from phyplan.plugins.skills.slide import Slide
from phyplan.plugins.skills.swing import Swing

G = 9.8


def _grid(skill, n, seed=0, **fixed):
    x = sample_inputs(skill, n, torch.Generator().manual_seed(seed))
    for name, value in fixed.items():
        x[:, skill.inputs.index(name)] = value
    return x


@pytest.mark.parametrize("variant", ["pinn", "nn"])
def test_throw_matches_the_closed_form(variant):
    skill = make_skill("throw", variant=variant)
    x = _grid(skill, 4000)
    t, vh0, vz0 = x.unbind(dim=1)
    y = skill.forward(x)
    # within the fine simulator's own integration lag (g·dt·t/2 <= 2 cm at t = 1 s) plus a little
    assert (y[:, 0] - t * vh0).abs().max() < 0.03
    assert (y[:, 1] - (t * vz0 - G * t * t / 2)).abs().max() < 0.04
    assert (y[:, 3] - (vz0 - G * t)).abs().max() < 0.1


@pytest.mark.parametrize("variant", ["pinn", "nn"])
def test_slide_matches_the_frictional_closed_form_and_stays_at_rest(variant):
    skill = make_skill("slide", variant=variant)
    x = _grid(skill, 4000)
    t, v0, mu = x.unbind(dim=1)
    stop = v0 / (mu * G)
    te = torch.minimum(t, stop)
    expected = v0 * te - mu * G * te**2 / 2
    y = skill.forward(x)
    # the fine simulator's first step already decelerates (v·dt early), so short slides get an absolute margin
    assert ((y[:, 0] - expected).abs() - 0.01 - 0.03 * v0**2 / (2 * mu * G)).max() < 0
    rest = t > 1.5 * stop
    assert rest.any() and y[rest, 1].abs().max() == 0.0, "after it stops the puck does not move"
    later = x[rest].clone()
    later[:, 0] = (later[:, 0] + 0.5).clamp(max=4.0)
    assert (skill.forward(later)[:, 0] - y[rest, 0]).abs().max() < 5e-3


def _pendulum(theta0: float, omega0: float, length: float, t_end: float, n: int = 4000) -> np.ndarray:
    """RK4 reference solution of θ'' = -(g/L) sin θ."""
    h = t_end / n
    state = np.array([theta0, omega0])
    out = [state]

    def f(s):
        return np.array([s[1], -G / length * math.sin(s[0])])

    for _ in range(n):
        k1 = f(state)
        k2 = f(state + h / 2 * k1)
        k3 = f(state + h / 2 * k2)
        k4 = f(state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(state)
    return np.array(out)


@pytest.mark.parametrize("variant", ["pinn", "nn"])
@pytest.mark.parametrize(
    ("theta0", "omega0", "length"), [(0.1, 0.0, 0.3), (math.pi / 2, 0.0, 0.3), (1.0, 1.5, 0.8), (-0.7, -1.0, 0.25)]
)
def test_swing_matches_the_pendulum_equation(variant, theta0, omega0, length):
    skill = make_skill("swing", variant=variant)
    ts = np.linspace(0, 0.6, 4001)
    ref = _pendulum(theta0, omega0, length, 0.6)
    pick = np.arange(0, 4001, 100)
    x = torch.tensor([[ts[i], theta0, omega0, length] for i in pick], dtype=torch.float32)
    y = skill.forward(x).numpy()
    assert np.abs(y[:, 0] - ref[pick, 0]).max() < 0.03  # rad
    assert np.abs(y[:, 1] - ref[pick, 1]).max() < 0.15 * math.sqrt(G / length)  # rad/s, scaled by the swing rate


def test_the_task_pendulum_reaches_the_bottom_at_the_energy_speed():
    skill = make_skill("swing")
    for theta0 in (math.pi / 12, math.pi / 4, math.pi / 2):
        t = torch.linspace(0, 0.6, 601)
        x = torch.stack([t, torch.full_like(t, theta0), torch.zeros_like(t), torch.full_like(t, 0.3)], dim=1)
        theta, omega = skill.forward(x).unbind(dim=1)
        k = int(torch.nonzero(theta <= 0)[0])
        speed = abs(float(omega[k])) * 0.3
        assert speed == pytest.approx(math.sqrt(2 * G * 0.3 * (1 - math.cos(theta0))), rel=0.02)


@pytest.mark.parametrize("variant", ["pinn", "nn"])
def test_hit_is_close_to_an_elastic_impact(variant):
    skill = make_skill("hit", variant=variant)
    x = _grid(skill, 2000)
    x[:, 4] = torch.arange(len(x)) % 2  # a ball on a pillar, a puck on a table
    u, mb, mp, e, _ = x.unbind(dim=1)
    ideal = (1 + e) * mb / (mb + mp) * u
    off = (skill.forward(x)[:, 0] - ideal) / ideal
    assert off.abs().median() < 0.01
    # the ball's is a point impact; the puck's side meets the bob's face along a line, a little faster (pybullet)
    assert off[::2].abs().median() < 0.003 < off[1::2].median()


@pytest.mark.parametrize(("variant", "data"), [("pinn", "truth"), ("nn", "truth"), ("pinn", "perception")])
def test_bounce_reflects_off_a_frictionless_incline(variant, data):
    """Exactly, for the shipped weights of every variant: the learned correction is friction's (the ansatz scales it
    by μ); the network had left Bounce's e = 1 bounce 1-2% fast."""
    skill = make_skill("bounce", variant=variant, data=data)
    x = _grid(skill, 2000, mu=0.0, vh_in=0.0)
    v_in, _, alpha, e, _ = x.unbind(dim=1)
    # a vertical drop onto a frictionless incline: v_t = v_in·sin α is kept, v_n = e·v_in·cos α reversed
    vh = v_in * torch.sin(alpha) * torch.cos(alpha) + e * v_in * torch.cos(alpha) * torch.sin(alpha)
    vz = -v_in * torch.sin(alpha) ** 2 + e * v_in * torch.cos(alpha) ** 2
    y = skill.forward(x)
    err = torch.sqrt((y[:, 0] - vh) ** 2 + (y[:, 1] - vz) ** 2) / v_in
    assert err.max() < 1e-5


def test_out_of_range_queries_are_reported_and_nan_raises():
    skill = make_skill("slide")
    with pytest.warns(OutOfRangeWarning, match=r"1 of 2 queries lie outside the training range in \['v0'\]"):
        skill.forward(torch.tensor([[0.5, 2.0, 0.3], [0.5, 9.0, 0.3]]))
    mask = skill.in_range(torch.tensor([[0.5, 2.0, 0.3], [0.5, 9.0, 0.3]]))
    assert mask.tolist() == [True, False]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        skill.forward(torch.tensor([[0.5, 2.0, 0.3]]))
    with pytest.raises(PhyPlanError, match="non-finite"):
        skill.forward(torch.tensor([[float("nan"), 2.0, 0.3]]))


def test_weights_files_give_clear_errors(tmp_path):
    src = Swing.shipped_weights("pinn")
    path = tmp_path / "swing-pinn.pt"
    shutil.copy(src, path)
    shutil.copy(src.with_suffix(".pt.json"), tmp_path / "swing-pinn.pt.json")
    assert torch.equal(Swing("pinn", weights=path).net[0].weight, Swing("pinn").net[0].weight)
    with pytest.raises(WeightsError, match="holds variant 'pinn', not 'nn'"):
        Swing("nn", weights=path)
    meta = json.loads((tmp_path / "swing-pinn.pt.json").read_text())
    meta["config"]["hidden"] = [10, 10]
    (tmp_path / "swing-pinn.pt.json").write_text(json.dumps(meta))
    with pytest.raises(WeightsError, match=r"swing-pinn.pt: hidden layers \[10, 10\] do not match"):
        Swing("pinn", weights=path)
    shutil.copy(src.with_suffix(".pt.json"), tmp_path / "swing-pinn.pt.json")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(WeightsError, match=r"swing-pinn\.pt: corrupt weights file"):
        Swing("pinn", weights=path)
    with pytest.raises(WeightsError, match="weights file not found"):
        Swing("pinn", weights=tmp_path / "other.pt")
    (tmp_path / "swing-pinn.pt.json").write_text("[1, 2]")
    with pytest.raises(WeightsError, match="expected a JSON object"):
        Swing("pinn", weights=path)
    shutil.copy(src.with_suffix(".pt.json"), tmp_path / "swing-pinn.pt.json")
    torch.save(torch.zeros(3), path)
    with pytest.raises(WeightsError, match="expected a state_dict"):
        Swing("pinn", weights=path)
    with pytest.raises(PhyPlanError, match=r"skill 'bounce' has variants \['pinn', 'nn'\], not 'physics'"):
        make_skill("bounce", variant="physics")


@pytest.mark.slow
def test_a_short_training_run_lowers_the_loss_and_the_residual():
    data = Swing.generate(8, seed=3)
    skill = Swing("pinn", weights=None, seed=1)
    x = sample_inputs(skill, 2000, torch.Generator().manual_seed(9))

    def losses():
        with torch.no_grad():
            data_loss = float((((skill._forward(data.x) - data.y) / data.y.std(dim=0)) ** 2).mean())
        return data_loss, float((skill.residual(x) ** 2).mean())

    before = losses()
    report = fit(skill, data, steps=300, lbfgs_steps=0)
    after = losses()
    assert after[0] < 0.2 * before[0] and after[1] < 0.2 * before[1]
    assert report["collocation_points"] >= 4 * report["data_rows"]


@pytest.mark.slow
def test_friction_is_recovered_from_one_observed_slide(tasks, sim):
    """What a planner does after a real Slide trial: fit (v0, mu) to the puck's observed track."""
    skill = Slide()
    task = tasks["slide"]
    rng = np.random.default_rng(0)
    for c in range(6):
        ctx = task.context(0, c)
        track = sim.rollout(task, ctx, task.action_space.sample(rng))[0].piece
        speed = np.linalg.norm(track.velocities[:, :2], axis=1)
        start = int(np.nonzero(speed > 0.01)[0][0])
        on_table = np.nonzero(track.positions[start:, 2] > 0.41)[0] + start
        idx = on_table[::3]
        t = track.times[idx] - track.times[start]
        s = np.linalg.norm(track.positions[idx, :2] - track.positions[start, :2], axis=1)
        x = torch.tensor(np.stack([t, np.ones_like(t), np.full_like(t, 0.3)], axis=1), dtype=torch.float32)
        est = skill.estimate_latents(
            x, {"s": torch.tensor(s, dtype=torch.float32)}, {"v0": (0.2, 5.5), "mu": (0.1, 0.5)}
        )
        assert est["mu"] == pytest.approx(ctx.latents["table_friction"], rel=0.05)
        assert est["v0"] == pytest.approx(speed.max(), rel=0.05)
