"""Composition: every action mode the schema accepts moves the coarse simulator's piece as it moves the fine one's;
skills bind to the objects that act; nothing is clamped or cut off; gravity reaches the skills."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from phyplan.core import Task, make_simulator
from phyplan.core.errors import TaskFileError
from phyplan.taskfile.schema import MODES, validate_task_dict

FLOOR = {"name": "floor", "type": "plane", "height": 0.0, "friction": 1.0}
GOAL = {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.0, "collide": False}
CONTEXT = {"goal": {"regions": [{"x": [0.5, 1.0], "y": [-0.2, 0.2]}]}}
PIECES = {
    "sphere": {"type": "sphere", "radius": 0.02},
    "cylinder": {"type": "cylinder", "radius": 0.02, "height": 0.01, "inertia": [1, 1, 1]},
    "box": {"type": "box", "size": [0.04, 0.04, 0.04], "inertia": [1, 1, 1]},
}


def act(name: str, obj: str, mode: str, low: float, high: float, **extra: object) -> dict:
    return {"name": name, "object": obj, "mode": mode, "low": low, "high": high, "unit": "-", **extra}


def task(objects: list, actions: list, skills: list, landing: list, **extra: object) -> Task:
    data = {
        "name": "modes",
        "objects": [FLOOR, GOAL, *objects],
        "piece": "piece",
        "goal": "goal",
        "actions": actions,
        "context": CONTEXT,
        "skills": skills,
        "scoring": {"landing_surfaces": landing},
        **extra,
    }
    return Task(validate_task_dict(data, "<test>"))


def flight(kind: str) -> tuple[Task, dict[str, tuple[float, float]]]:
    """A piece of ``kind`` thrown from mid-air: every mode of the piece is an action."""
    piece = {"name": "piece", **PIECES[kind], "mass": 0.03, "position": [0, 0, 0.6], "friction": 0.0}
    values = {
        "x": (-0.2, 0.2), "y": (-0.2, 0.2), "z": (0.4, 0.9), "yaw": (0.0, 1.0),
        "vx": (0.5, 2.0), "vy": (-1.0, 1.0), "vz": (-1.0, 2.0),
    }  # fmt: skip
    actions = [act(m, "piece", m, -3, 3, **({"pivot": [0.3, 0.0]} if m == "yaw" else {})) for m in values]
    return task([piece], actions, ["throw"], ["floor"]), values


def slide() -> tuple[Task, dict[str, tuple[float, float]]]:
    """A puck pushed across a table (velocity actions on it) and a table moved under it, then off the edge."""
    objects = [
        {"name": "table", "type": "box", "size": [0.8, 0.8, 0.1], "position": [0, 0, 0.25], "fixed": True,
         "friction": 0.3},
        {"name": "piece", **PIECES["cylinder"], "mass": 0.0025, "position": [0, 0, 0.305], "friction": 1.0},
    ]  # fmt: skip
    values = {"vx": (2.0, 2.8), "vy": (-0.8, 0.8), "table.x": (0.15, -0.15), "table.y": (0.25, 0.0)}
    actions = [
        act("vx", "piece", "vx", 0, 3),
        act("vy", "piece", "vy", -1, 1),
        act("table_x", "table", "x", -0.2, 0.2),
        act("table_y", "table", "y", -0.3, 0.3),
    ]
    return task(objects, actions, ["slide", "throw"], ["floor"]), values


def ledge(kind: str) -> tuple[Task, dict[str, tuple[float, float]]]:
    """A ball thrown onto a ledge (a box or cylinder) that the actions move; off it, it lands on the floor."""
    shape = {"type": "box", "size": [0.3, 0.3, 0.2]} if kind == "box" else {"type": "cylinder", "radius": 0.15,
                                                                             "height": 0.2}  # fmt: skip
    objects = [
        {"name": "ledge", **shape, "position": [0.5, 0, 0.1], "fixed": True},
        {"name": "piece", **PIECES["sphere"], "mass": 0.03, "position": [0, 0, 1.0], "velocity": [1.3, 0, 0]},
    ]
    values = {"x": (0.45, 0.75), "y": (-0.1, 0.2), "z": (0.05, 0.3), "yaw": (0.0, 1.2)}
    actions = [act(m, "ledge", m, -2, 2, **({"pivot": [0.0, 0.0]} if m == "yaw" else {})) for m in values]
    return task(objects, actions, ["throw"], ["floor", "ledge"]), values


def bounce() -> tuple[Task, dict[str, tuple[float, float]]]:
    objects = [
        {"name": "wedge", "type": "wedge", "size": [0.3, 0.3], "incline": math.pi / 4, "position": [0, 0, 0],
         "restitution": 1.0, "friction": 0.0},
        {"name": "piece", **PIECES["sphere"], "mass": 0.03, "position": [0, 0, 0.5], "restitution": 1.0,
         "friction": 0.0},
    ]  # fmt: skip
    values = {"x": (0.0, 0.3), "y": (0.0, 0.3), "yaw": (-1.0, 1.0)}  # off the wedge at 0.3
    actions = [act(m, "wedge", m, -2, 2) for m in values]
    return task(objects, actions, ["throw", "bounce", "throw"], ["floor"]), values


PILLAR = [
    {"name": "pillar", "type": "box", "size": [0.05, 0.05, 0.3], "position": [0, 0, 0.15], "fixed": True,
     "friction": 0.0, "restitution": 1.0},
    {"name": "piece", **PIECES["sphere"], "mass": 3.35e-5, "position": [0, 0, 0.32], "friction": 0.0,
     "restitution": 1.0},
]  # fmt: skip


def pendulum(name: str, pivot: list, yaw: float = 0.0) -> dict:
    """A 0.3 m pendulum whose bob at the bottom of its swing touches the ball on the pillar."""
    return {"name": name, "type": "pendulum", "pivot": pivot, "yaw": yaw, "length": 0.3, "bob_size": 0.03,
            "bob_mass": 0.5, "restitution": 1.0}  # fmt: skip


def launch() -> tuple[Task, dict[str, tuple[float, float]]]:
    objects = [*PILLAR, pendulum("pendulum", [0.035, 0, 0.62])]
    values = {"yaw": (0.0, 1.2), "release_angle": (0.5, 1.2), "release_velocity": (-2.0, -4.0)}
    actions = [
        act("yaw", "pendulum", "yaw", -2, 2, pivot=[0, 0]),
        act("release_angle", "pendulum", "release_angle", -2, 2),
        act("release_velocity", "pendulum", "release_velocity", -5, 5),
    ]
    return task(objects, actions, ["swing", "hit", "throw"], ["floor"]), values


def scenes() -> list[tuple[str, str, Task, dict]]:
    """(object type, mode) pairs with a scene in which the mode moves the piece."""
    out = [("piece " + kind, m, *flight(kind)) for kind in PIECES for m in MODES[kind]]
    t, v = slide()
    out += [("cylinder on a table" if "." not in m else "box (table)", m, t, v) for m in v]
    for kind in ("box", "cylinder"):
        t, v = ledge(kind)
        out += [(f"{kind} (ledge)", m, t, v) for m in v]
    t, v = bounce()
    out += [("wedge", m, t, v) for m in v]
    t, v = launch()
    out += [("pendulum", m, t, v) for m in v]
    return out


def _pair_actions(t: Task, values: dict, mode: str) -> np.ndarray:
    """Two actions that differ only in ``mode``'s parameter; the others at their first values."""
    base = {name: v[0] for name, v in values.items()}
    if "release_velocity" in values:  # the pendulum's base: released at an angle, at rest
        base["release_velocity"] = 0.0
        if mode == "release_velocity":
            base["release_angle"] = 0.0  # released at the bottom, spinning: it strikes at once
    rows = []
    for value in values[mode]:
        row = {**base, mode: value}
        rows.append([row[key] for key in values])
    return t.check_actions(np.array(rows))


def test_the_schema_refuses_velocity_modes_on_objects_other_than_the_piece():
    objects = [{"name": "table", "type": "box", "size": [1, 1, 0.1], "position": [0, 0, 0.05], "fixed": True},
               {"name": "piece", **PIECES["sphere"], "mass": 0.03, "position": [0, 0, 0.5]}]  # fmt: skip
    with pytest.raises(TaskFileError, match=r"actions\[0\]\.mode.*only the piece"):
        task(objects, [act("v", "table", "vx", 0, 1)], ["throw"], ["floor"])


def test_the_schema_refuses_actions_on_a_sphere_that_is_not_the_piece():
    objects = [{"name": "ball_b", **PIECES["sphere"], "mass": 0.03, "position": [1, 0, 0.5]},
               {"name": "piece", **PIECES["sphere"], "mass": 0.03, "position": [0, 0, 0.5]}]  # fmt: skip
    with pytest.raises(TaskFileError, match=r"actions\[0\]\.object.*a sphere that is not the piece"):
        task(objects, [act("x", "ball_b", "x", 0, 1)], ["throw"], ["floor"])


def test_every_schema_mode_has_a_scene_here():
    covered = {(kind.split()[-1].strip("()") if kind.startswith("piece") else kind, m) for kind, m, _, _ in scenes()}
    covered |= {(kind.split()[0], m.removeprefix("table.")) for kind, m, _, _ in scenes() if "(" in kind}
    piece_modes = {(k, m) for k in PIECES for m in MODES[k]}
    assert piece_modes <= covered
    # an object other than the piece: a box or cylinder takes positions and yaw (velocities are the piece's alone)
    assert {(k, m) for k in ("box", "cylinder") for m in ("x", "y", "z", "yaw")} <= covered
    assert {("wedge", m) for m in MODES["wedge"]} <= covered
    assert {("pendulum", m) for m in MODES["pendulum"]} <= covered


@pytest.fixture(scope="module")
def coarse():
    return make_simulator("skills")


@pytest.mark.parametrize("kind,mode,t,values", scenes(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_mode_moves_the_piece_alike_in_both_simulators(kind, mode, t, values, coarse, sim):
    actions = _pair_actions(t, {k.replace(".", "_"): v for k, v in values.items()}, mode.replace(".", "_"))
    context = t.context(0, 0)
    c = coarse.landings(t, context, actions)[:, :2]
    f = sim.landings(t, context, actions)[:, :2]
    moved_fine, moved_coarse = f[1] - f[0], c[1] - c[0]
    assert np.linalg.norm(moved_fine) > 0.03, "each scene is built so that the mode moves the piece"
    # the fine simulator resolves a fast impact to a time step (about 1.5 cm of travel): hence the 4 cm
    assert np.linalg.norm(moved_coarse - moved_fine) <= 0.04 + 0.1 * np.linalg.norm(moved_fine), (c, f)
    assert np.abs(c - f).max() <= 0.05 + 0.05 * np.linalg.norm(f - t.piece_start[:2], axis=1).max(), (c, f)


def two_pendulums(chain: list) -> Task:
    """A ball on a pillar between two pendulums: pend_x swings in the x-z plane, pend_y in the y-z plane."""
    objects = [*PILLAR, pendulum("pend_x", [0.035, 0, 0.62]), pendulum("pend_y", [0, 0.035, 0.62], math.pi / 2)]
    actions = [act("theta_y", "pend_y", "release_angle", 0.3, 1.3)]
    return task(objects, actions, chain, ["floor"])


@pytest.mark.parametrize("chain", [["swing", "hit", "throw"], [{"skill": "swing", "object": "pend_y"}, "hit", "throw"]])
def test_the_pendulum_that_meets_the_piece_is_the_one_modelled(chain, coarse, sim):
    t = two_pendulums(chain)
    actions = t.check_actions([[0.5], [1.2]])
    c = coarse.landings(t, t.context(0, 0), actions)[:, :2]
    f = sim.landings(t, t.context(0, 0), actions)[:, :2]
    assert f[1, 1] < f[0, 1] < -0.1  # pend_y sends the ball toward -y, farther for a larger angle
    assert np.abs(c - f).max() < 0.03, (c, f)


def test_a_chain_entry_must_name_an_object_of_the_right_type():
    with pytest.raises(TaskFileError, match=r"skills\[0\]\.object.*'pillar' is a box; expected one of \['pendulum'\]"):
        two_pendulums([{"skill": "swing", "object": "pillar"}, "hit", "throw"])


def drop(height: float, gravity: float = 9.8, vx: float = 1.0) -> Task:
    piece = {"name": "piece", **PIECES["sphere"], "mass": 0.03, "position": [0, 0, height], "velocity": [vx, 0, 0]}
    return task([piece], [act("vy", "piece", "vy", -1, 1)], ["throw"], ["floor"], physics={"gravity": gravity})


def test_a_long_flight_is_chained_piecewise_and_its_extrapolation_is_reported(coarse, sim):
    t = drop(7.0)  # a 1.2 s fall: past the throw skill's 1 s, at speeds past its 6 m/s
    actions = t.check_actions([[-0.5], [0.5]])
    _, batch = coarse.chain(t, t.context(0, 0), actions)
    f = sim.landings(t, t.context(0, 0), actions)
    assert np.abs(batch.position[:, :2] - f[:, :2]).max() < 0.03
    assert batch.time[0] == pytest.approx(math.sqrt(2 * (7.0 - 0.02) / 9.8), abs=0.02)
    (query,) = [q for q in batch.out_of_range(0) if q["input"] == "vz0"]
    assert query["skill"] == "throw" and query["value"] < -6.0 and query["range"] == [-6.0, 6.0]


def test_gravity_reaches_the_skills(coarse, sim):
    moon = drop(1.0, gravity=1.62)
    actions = moon.check_actions([[0.0], [0.5]])
    c = coarse.landings(moon, moon.context(0, 0), actions)
    f = sim.landings(moon, moon.context(0, 0), actions)
    assert f[0, 0] > 1.0  # a 1.1 s fall at 1 m/s: three times as far as on Earth
    assert np.abs(c[:, :2] - f[:, :2]).max() < 0.02, (c, f)


def test_a_moon_launch_lands_where_the_fine_simulator_says(coarse, sim):
    t, _ = launch()
    data = t.spec.model_dump()
    data["physics"]["gravity"] = 1.62
    moon = Task(validate_task_dict(data, "<test>"))
    actions = moon.check_actions([[0.3, 0.6, 0.0], [0.3, 1.1, 0.0]])
    c = coarse.landings(moon, moon.context(0, 0), actions)[:, :2]
    f = sim.landings(moon, moon.context(0, 0), actions)[:, :2]
    assert np.abs(c - f).max() < 0.05, (c, f)


def test_a_chain_ending_in_slide_hands_a_piece_that_leaves_the_table_on_to_free_flight(coarse, sim):
    t, _ = slide()
    data = t.spec.model_dump()
    data["skills"] = ["slide"]
    t = Task(validate_task_dict(data, "<test>"))
    actions = t.check_actions([[2.8, 0.0, 0.0, 0.0], [0.8, 0.0, 0.0, 0.0]])  # off the edge; stops on the table
    _, batch = coarse.chain(t, t.context(0, 0), actions)
    f = sim.landings(t, t.context(0, 0), actions)
    assert batch.handed_on.tolist() == [True, False]
    assert batch.position[0, 2] < 0.05  # on the floor, not frozen at the table's edge (x = 0.4)
    assert np.abs(batch.position[:, :2] - f[:, :2]).max() < 0.03, (batch.position, f)


def test_each_trial_record_holds_the_chains_prediction_and_its_out_of_range_queries(tmp_path, capsys):
    import yaml

    from phyplan.cli import main

    t = drop(7.0)
    path = tmp_path / "drop.yaml"
    path.write_text(yaml.safe_dump(t.spec.model_dump(mode="json")))
    assert main(["run", str(path), "--planner", "random", "--out", str(tmp_path / "out"), "--contexts", "1",
                 "--trials", "2"]) == 0  # fmt: skip
    lines = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    for rec in lines:
        p = rec["predicted"]
        assert np.hypot(*np.subtract(p["landing"][:2], rec["landing"][:2])) < 0.03
        assert p["event"] == "contact" and p["reward"] == pytest.approx(rec["reward"], abs=0.1)
        assert {q["input"] for q in p["out_of_range"]} == {"vz0"}
    assert "outside their training range in 2 of 2 trials (extrapolated): throw.vz0" in capsys.readouterr().out
    import rerun as rr

    store = rr.chunk.RrdReader(tmp_path / "out" / "recordings" / "context-000" / "trial-01.rrd").store()
    assert "/world/plan/chain_landing" in set(store.schema().entity_paths())


def test_a_moon_slide_stops_where_the_fine_simulator_says(coarse, sim):
    t, _ = slide()
    data = t.spec.model_dump()
    data["physics"]["gravity"] = 1.62
    moon = Task(validate_task_dict(data, "<test>"))
    actions = moon.check_actions([[0.6, 0.0, 0.0, 0.0], [1.2, 0.3, 0.0, 0.0]])  # 0.37 m and off the edge
    _, batch = coarse.chain(moon, moon.context(0, 0), actions)
    f = sim.landings(moon, moon.context(0, 0), actions)
    assert batch.event.tolist() == ["rest", "contact"]
    assert np.abs(batch.position[:, :2] - f[:, :2]).max() < 0.03, (batch.position, f)
    assert not any(q["input"] in ("t", "mu") for q in batch.out_of_range(0))  # rescaled time, not a rescaled μ
