"""Adding an object type is one spec class plus one entry per backend: a toy type (an upright capsule, a ``post``)
registered from here, with no framework file edited, is loaded from a task file, simulated, recorded and filmed."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any, Literal

import numpy as np
import pybullet as pb
import pytest
import rerun as rr
import yaml

from phyplan.core import TaskFileError
from phyplan.core.factory import make_simulator
from phyplan.perception import default_camera
from phyplan.perception.detection import Frame, appearances, make_perception
from phyplan.plugins.simulators.mujoco.builders import BUILDERS as MJCF_BUILDERS
from phyplan.plugins.simulators.mujoco.builders import Built
from phyplan.plugins.simulators.pybullet import BUILDERS, Builder, PybulletSimulator, make_body
from phyplan.run.recording import DRAWERS
from phyplan.run.runner import RunConfig, run
from phyplan.taskfile.scene import Placed, extent
from phyplan.taskfile.schema import BodySpec, Size, register_object_type, unregister_object_type, validate_task_dict
from phyplan.taskfile.task import load_task


class PostSpec(BodySpec):
    """An upright capsule: a cylinder of ``length`` capped by half spheres of ``radius``, centred at its position."""

    type: Literal["post"]
    radius: Size
    length: Size

    @property
    def support_height(self) -> float:
        return self.length / 2 + self.radius

    @property
    def reach(self) -> float:
        return self.radius

    @property
    def grasp_point(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.length / 2 + self.radius)

    @property
    def grip_width(self) -> float:
        return self.radius

    @property
    def look_offset(self) -> float:
        # seen from above, its top cap: the cap's mean lies 2r/3 above the cap's centre, length/2 above the post's
        return self.length / 2 + 2 * self.radius / 3


def build_post(client: int, placed: Placed, drawn: bool) -> int:
    spec = placed.spec
    shape = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=spec.radius, height=spec.length, physicsClientId=client)
    return make_body(client, placed, shape, 0.0 if spec.fixed else float(spec.mass))


def mjcf_post(placed: Placed, name: str) -> Built:
    """A fixed post's MJCF body: one capsule geom (MuJoCo's size: radius, half the cylinder's length)."""
    spec, (x, y, z), half_yaw = placed.spec, placed.position, placed.yaw / 2
    body = ET.Element("body", name=name, pos=f"{x} {y} {z}", quat=f"{math.cos(half_yaw)} 0 0 {math.sin(half_yaw)}")
    size = f"{spec.radius} {spec.length / 2}"
    ET.SubElement(body, "geom", name=f"{name}/0", type="capsule", size=size, contype="0", conaffinity="0")
    return Built(body, moves=False)


def draw_post(rec: Any, path: str, placed: Placed, track: Any, start: float, local: bool = False) -> None:
    spec = placed.spec
    bottom = np.array(placed.position) - [0.0, 0.0, spec.length / 2]  # a Capsules3D runs up from its translation
    capsule = rr.Capsules3D(lengths=[spec.length], radii=[spec.radius], translations=[bottom], colors=[spec.color])
    rec.log(path, capsule, static=True)


@pytest.fixture
def post_type():
    register_object_type(PostSpec)
    BUILDERS["post"] = Builder(build_post)
    MJCF_BUILDERS["post"] = mjcf_post
    DRAWERS["post"] = draw_post
    yield
    unregister_object_type("post")
    del BUILDERS["post"], MJCF_BUILDERS["post"], DRAWERS["post"]


POST_TOP = 0.05 + 0.02 + 0.03  # centre + half the cylinder + the cap
TASK = {
    "name": "post_drop",
    "physics": {"max_time": 2.0},
    "objects": [
        {"name": "floor", "type": "plane"},
        {"name": "post", "type": "post", "radius": 0.03, "length": 0.04, "position": [0.0, 0.0, 0.05], "fixed": True,
         "color": [20, 200, 200]},
        {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.03, "position": [0.1, 0.0, 0.6],
         "color": [30, 90, 220]},
        {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.0},
    ],
    "piece": "ball",
    "goal": "goal",
    "actions": [{"name": "x", "object": "ball", "mode": "x", "low": -0.2, "high": 0.2, "unit": "m"}],
    "context": {"goal": {"regions": [{"x": [0.3, 0.4], "y": [0.3, 0.4]}]}},
    "scoring": {"landing_surfaces": ["floor", "goal", "post"]},
}  # fmt: skip


@pytest.fixture
def task_file(tmp_path, post_type):
    path = tmp_path / "post_drop.yaml"
    path.write_text(yaml.safe_dump(TASK))
    return path


def test_the_schema_knows_a_registered_type_and_forgets_it_again(post_type):
    assert validate_task_dict(TASK, "<test>").object("post").support_height == pytest.approx(0.05)
    bad = {**TASK, "objects": [*TASK["objects"][:1], {**TASK["objects"][1], "type": "pillar"}, *TASK["objects"][2:]]}
    with pytest.raises(TaskFileError, match=r"unknown object type 'pillar'; expected one of \[.*'post'\]"):
        validate_task_dict(bad, "<test>")
    unregister_object_type("post")
    try:
        with pytest.raises(TaskFileError, match="unknown object type 'post'"):
            validate_task_dict(TASK, "<test>")
    finally:
        register_object_type(PostSpec)


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_a_ball_dropped_on_the_post_lands_on_its_top(task_file, backend):
    task = load_task(task_file)
    with make_simulator(backend) as sim:
        on, beside = sim.rollout(task, task.context(0, 0), [[0.0], [0.15]])
    assert on.surface == "post" and on.landing[2] == pytest.approx(POST_TOP + 0.02, abs=0.015)
    assert beside.surface == "floor" and beside.landing[2] == pytest.approx(0.02, abs=0.015)


def test_a_trial_with_the_post_is_recorded(task_file, tmp_path):
    run(RunConfig(str(task_file), "random", tmp_path / "out", simulator="pybullet", contexts=1, trials=1, seed=0))
    reader = rr.chunk.RrdReader(tmp_path / "out" / "recordings" / "context-000" / "trial-00.rrd")
    chunks = reader.stream().filter(content="/world/scene/post").to_chunks()
    columns = {name for chunk in chunks for name in chunk.to_record_batch().schema.names}
    assert {"Capsules3D:lengths", "Capsules3D:radii"} <= columns


def test_the_camera_frames_and_finds_the_post(task_file):
    task = load_task(task_file)
    x0, _, y0, _ = extent(task)
    assert x0 < -0.1 and y0 < -0.1  # the post's place, beyond the goal region, is in view
    look = {a.name: a for a in appearances(task)}["post"]
    assert look.offset == pytest.approx(0.02 + 0.02) and look.color == (20, 200, 200)
    camera = default_camera(task)
    studio = PybulletSimulator().studio(task)
    try:
        studio.stage(task.context(0, 0))
        rgb, depth = studio.capture(camera)
    finally:
        studio.close()
    found = make_perception("color").locate(Frame(camera, rgb, depth), appearances(task), ["post", "ball"])
    # from above the camera sees the cap and a little of the side: the reference point comes out near the centre
    assert np.abs(found["post"].position - [0.0, 0.0, 0.05]).max() < 0.02, found["post"].position
