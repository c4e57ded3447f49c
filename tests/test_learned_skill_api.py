"""The declarative learned-skill path: declarations checked at class definition, the Rollouts data source,
weights discovery, the compose helper, the guardrails, and rolling friction / the spin cap in the fine simulator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from phyplan.conformance import check_skill
from phyplan.core import PluginSpec, get_registry, hookimpl, make_simulator, make_skill
from phyplan.core.errors import ConformanceError, PhyPlanError, PluginError
from phyplan.core.registry import reset_registry
from phyplan.core.types import LandingEvent
from phyplan.pinn import NetworkSkill, ranges
from phyplan.pinn.data import data_task as scene
from phyplan.pinn.data import rollouts
from phyplan.pinn.source import Rollouts
from phyplan.plugins.skills.slide import Slide
from phyplan.taskfile.task import load_task

BALL_SCENE = {
    "objects": [
        {"name": "floor", "type": "plane"},
        {"name": "table", "type": "box", "size": [40, 4, 0.2], "position": [0, 0, 0.1], "fixed": True},
        {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.01, "position": [-19, 0, 0.22], "friction": 1.0},
    ],
    "piece": "ball",
    "actions": [{"name": "v0", "object": "ball", "mode": "vx", "low": 0, "high": 10, "unit": "m/s"}],
    "latents": [{"name": "mu", "object": "table", "property": "friction", "low": 0, "high": 1}],
    "landing": ["floor"],
}


def test_a_wrong_input_name_is_caught_when_the_class_is_defined_naming_the_skill():
    with pytest.raises(PhyPlanError, match=r"skill 'oops'.*input_ranges names \['v0'\]"):

        class Oops(NetworkSkill):
            id = "oops"
            inputs = ("t", "v")
            outputs = ("s",)
            input_ranges = {"t": (0.0, 1.0), "v0": (0.0, 1.0)}  # noqa: RUF012

    with pytest.raises(PhyPlanError, match=r"skill 'oops2'.*latents names \['mu'\]"):

        class Oops2(NetworkSkill):
            id = "oops2"
            inputs = ranges(t=(0, 1), v=(0, 1))
            outputs = ("s",)
            latents = ("mu",)

    with pytest.raises(PhyPlanError, match=r"skill 'oops3'.*time_input names \['time'\]"):

        class Oops3(NetworkSkill):
            id = "oops3"
            inputs = ranges(t=(0, 1), v=(0, 1))
            outputs = ("s",)
            time_input = "time"


class Glide(NetworkSkill):
    """A data-driven skill declared in a few lines: a ball launched along a table, measured by Rollouts."""

    id = "glide-test"
    inputs = ranges(t=(0.0, 1.0), v0=(0.5, 2.0), mu=(0.2, 0.4))
    outputs = ("s", "v")
    time_input = "t"
    hidden = (8,)
    source = Rollouts(BALL_SCENE, measure={"s": "distance", "v": "speed"}, samples=5)

    def ansatz(self, x: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        t, v0 = x[:, 0], x[:, 1]
        return torch.stack([t * (v0 + t * n[:, 0]), v0 + t * n[:, 1]], dim=1)


def test_inputs_given_with_ranges_become_inputs_and_input_ranges_and_weights_sit_beside_the_module():
    assert Glide.inputs == ("t", "v0", "mu")
    assert Glide.input_ranges == {"t": (0.0, 1.0), "v0": (0.5, 2.0), "mu": (0.2, 0.4)}
    assert Glide.weights_dir == Path(__file__).parent / "weights"


def test_rollouts_measure_the_named_outputs_at_random_times_with_inputs_as_scene_actions_and_latents():
    data = Glide.generate(4, seed=0)
    assert data.x.shape == (20, 3) and data.y.shape == (20, 2)
    t, v0, mu = data.x.double().unbind(dim=1)
    assert ((v0 >= 0.5) & (v0 <= 2.0) & (mu >= 0.2) & (mu <= 0.4)).all()
    # a ball launched without spin first slides at mu·g: early on, speed and distance follow it
    early = t < 0.05
    assert early.any()
    expected = (v0 - mu * 9.8 * t)[early]
    assert torch.allclose(data.y[early, 1].double(), expected, atol=0.05)
    assert (data.y[:, 0] <= v0 * t + 1e-3).all()


def test_a_scene_that_lacks_an_input_is_one_error_naming_the_skill_and_the_scene():
    class Lost(NetworkSkill):
        id = "lost-test"
        inputs = ranges(t=(0, 1), v0=(0.5, 2), rr=(0, 0.01))
        outputs = ("s", "v")
        time_input = "t"
        source = Rollouts(BALL_SCENE, measure={"s": "distance", "v": "speed"})

    with pytest.raises(PhyPlanError, match=r"skill 'lost-test': inputs \['rr'\] are neither actions nor latents"):
        Lost.generate(2, 0)


def test_a_skill_without_a_source_says_how_to_give_one():
    class Bare(NetworkSkill):
        id = "bare-test"
        inputs = ranges(t=(0, 1))
        outputs = ("s",)

    with pytest.raises(NotImplementedError, match="Rollouts"):
        Bare.generate(2, 0)


def test_the_weights_search_path_comes_before_the_skills_own_folder(tmp_path, monkeypatch):
    shipped = Slide.shipped_weights("pinn")
    assert Slide.find_weights("pinn") == shipped
    skill = Slide("pinn")
    skill.training = {**skill.training, "marker": "from the search path"}
    skill.save(tmp_path / "slide-pinn.pt")
    monkeypatch.setenv("PHYPLAN_SKILL_WEIGHTS", f"{tmp_path / 'missing'}:{tmp_path}")
    assert Slide.find_weights("pinn") == tmp_path / "slide-pinn.pt"
    assert Slide("pinn").training["marker"] == "from the search path"
    assert Slide.find_weights("nn") == Slide.shipped_weights("nn")  # not on the path: the skill's own


def test_check_skill_with_a_task_runs_the_chain_with_that_skill():
    check_skill(make_skill("slide"), task=load_task("slide"))

    class Broken(Slide):
        def compose(self, world, batch, rows):
            batch.position[rows] = np.nan
            batch.land(rows, batch.position[rows], LandingEvent.REST)

    with pytest.raises(ConformanceError, match="non-finite"):
        check_skill(Broken("pinn"), task=load_task("slide"))


def test_an_exception_in_a_skills_infer_is_one_error_naming_the_skill():
    class Failing(Slide):
        def infer(self, world, track):
            raise ZeroDivisionError("oops")

    task = load_task("slide")
    sim = make_simulator("skills")
    sim.use(Failing("pinn"))
    ctx = task.context(0, 0)
    action = task.action_space.sample(np.random.default_rng(0), 1)
    outcome = make_simulator("pybullet").rollout(task, ctx, action)[0]
    with pytest.raises(PluginError, match=r"skill 'slide' failed in infer\(\): ZeroDivisionError: oops"):
        sim.infer_latents(task, ctx.public(), action[0], outcome)


def _roll(rolling: float, spin_cap: float | None, seconds: float = 1.5) -> tuple[float, float]:
    objects = [dict(o) for o in BALL_SCENE["objects"]]
    objects[1]["rolling_friction"] = rolling
    physics = {} if spin_cap is None else {"max_angular_speed": spin_cap}
    task = scene("roll_check", objects, "ball", BALL_SCENE["actions"], max_time=seconds, physics=physics)
    track = rollouts(task, np.array([[4.0]]))[0].piece
    return float(track.positions[-1, 0] - track.positions[0, 0]), float(track.velocities[-1, 0])


def test_rolling_friction_slows_a_rolling_ball_and_the_spin_cap_is_the_schemas():
    free, v_free = _roll(0.0, 1000.0)
    slowed, v_slowed = _roll(0.002, 1000.0)
    assert v_free == pytest.approx(4.0 * 5 / 7, rel=0.01)  # slipped, then rolls without loss
    assert slowed < free and v_slowed < v_free - 0.5
    # pybullet's default cap, 100 rad/s, holds a 2 cm ball to 2 m/s: the schema's default keeps it
    _, v_capped = _roll(0.0, None)
    assert v_capped == pytest.approx(2.0, rel=0.01)


def test_a_latent_may_target_rolling_friction():
    from phyplan.taskfile.schema import validate_task_dict

    spec = dict(
        name="t", objects=BALL_SCENE["objects"] + [{"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0}],
        piece="ball", goal="goal", actions=BALL_SCENE["actions"], skills=[],
        latents=[{"name": "c", "object": "table", "property": "rolling_friction", "low": 0, "high": 0.01}],
        context={"goal": {"polar": {"angle": [0, 1], "distance": [1, 2]}}}, scoring={"landing_surfaces": ["floor"]},
    )  # fmt: skip
    assert validate_task_dict(spec, "<t>").latents[0].property == "rolling_friction"


class Unchained(Slide):
    """A skill that cannot be chained: it keeps Skill's compose()."""

    id = "unchained-test"
    compose = NetworkSkill.compose


class _Plugin:
    @hookimpl
    def phyplan_skills(self):
        return [PluginSpec("unchained-test", f"{__name__}:Unchained")]


@pytest.fixture
def unchained():
    get_registry().register(_Plugin(), name="test-unchained")
    yield
    reset_registry()


def test_phyplan_check_resolves_every_skill_of_the_chain_and_needs_compose(tmp_path, capsys, unchained):
    import yaml

    from phyplan.cli import main

    data = load_task("slide").spec.model_dump(mode="json")
    data["skills"] = ["swing", "hit", "no-such-skill", "unchained-test", "throw"]
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 1
    err = capsys.readouterr().err
    assert "skills[2]" in err and "no-such-skill" in err
    assert "skills[3]: skill 'unchained-test' cannot be chained: it has no compose()" in err


def test_skills_train_runs_on_one_thread_and_takes_the_skills_own_step_counts(tmp_path, monkeypatch):
    import phyplan.pinn
    from phyplan.cli import main

    seen = {}

    def spy(cls, variant, **kw):
        seen.update(threads=torch.get_num_threads(), steps=kw["steps"], lbfgs=kw["lbfgs_steps"])
        return real(cls, variant, **{**kw, "steps": 2, "lbfgs_steps": 0})

    real = phyplan.pinn.train_skill
    monkeypatch.setattr(phyplan.pinn, "train_skill", spy)
    monkeypatch.setattr(Slide, "steps", 123)
    before = torch.get_num_threads()
    args = ["skills", "train", "--skill", "slide", "--variant", "nn", "--rollouts", "3", "--out", str(tmp_path)]
    assert main(args) == 0
    assert seen == {"threads": 1, "steps": 123, "lbfgs": 500}
    assert torch.get_num_threads() == before and (tmp_path / "slide-nn.pt").is_file()
