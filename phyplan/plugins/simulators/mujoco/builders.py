"""Task objects as MJCF, one builder per object type (:data:`BUILDERS`): a new object type is one entry.

A builder turns one placed object into a ``<body>`` (its frame at the object's position, turned by its yaw) holding
the object's collision geoms, named ``<object>/<i>``; ``None`` for an object without collision. Bodies that move get
a joint: a free joint for a loose body, a hinge for a pendulum. Geoms collide only through the explicit ``<pair>``
elements that :func:`scene` declares, so each pair carries its own friction and restitution (see :mod:`.contact`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from phyplan.core.task import Task
from phyplan.taskfile.scene import Placed, goal_boxes, wedge_vertices

from .contact import LOOKAHEAD, elastic, pair_attributes, substeps


def _num(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


@dataclass
class Built:
    """One object's body in MJCF, and whether it moves (has a joint)."""

    body: ET.Element
    moves: bool
    assets: list[ET.Element] = field(default_factory=list)


def _frame(placed: Placed) -> tuple[tuple[float, ...], float]:
    """A body's frame: its object's position and yaw, or what :data:`FRAMES` says for its type."""
    frame = FRAMES.get(placed.spec.type)
    return frame(placed) if frame is not None else (placed.position, placed.yaw)


def _pose(placed: Placed) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The body's pose (position, quaternion w x y z) as its MJCF states it."""
    position, yaw = _frame(placed)
    return tuple(float(v) for v in position), (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _body(name: str, placed: Placed) -> ET.Element:
    position, quat = _pose(placed)
    return ET.Element("body", name=name, pos=_num(*position), quat=_num(*quat))


def _geom(body: ET.Element, kind: str, **attributes: str) -> ET.Element:
    index = sum(1 for _ in body.iter("geom"))
    names = {"name": f"{body.get('name')}/{index}", "type": kind, "contype": "0", "conaffinity": "0"}
    return ET.SubElement(body, "geom", {**names, **attributes})


def _loose(body: ET.Element, spec: Any) -> bool:
    """A free joint and the mass (and given inertia) for a body that is not fixed; whether it moves."""
    if getattr(spec, "fixed", True):
        return False
    ET.SubElement(body, "freejoint", name=f"{body.get('name')}/free")
    if spec.inertia is not None:
        ET.SubElement(body, "inertial", pos="0 0 0", mass=_num(spec.mass), diaginertia=_num(*spec.inertia))
    return True


def _mass(spec: Any) -> dict[str, str]:
    return {} if getattr(spec, "fixed", True) or spec.inertia is not None else {"mass": _num(spec.mass)}


def _shape(kind: str, size: Callable[[Any], tuple[float, ...]]) -> Callable[[Placed, str], Built]:
    """A builder for a primitive geom centred on the body frame (a sphere, cylinder or box)."""

    def build(placed: Placed, name: str) -> Built:
        body = _body(name, placed)
        moves = _loose(body, placed.spec)
        _geom(body, kind, size=_num(*size(placed.spec)), **_mass(placed.spec))
        return Built(body, moves)

    return build


def _plane(placed: Placed, name: str) -> Built:
    body = _body(name, placed)
    _geom(body, "plane", size="0 0 1")
    return Built(body, False)


def _wedge(placed: Placed, name: str) -> Built:
    spec = placed.spec
    mesh = ET.Element("mesh", name=f"{name}/mesh", vertex=_num(*wedge_vertices(spec.size, spec.incline).ravel()))
    body = _body(name, placed)
    moves = _loose(body, spec)
    _geom(body, "mesh", mesh=f"{name}/mesh", **_mass(spec))
    return Built(body, moves, [mesh])


def _goal(placed: Placed, name: str) -> Built | None:
    spec = placed.spec
    if not spec.collide:
        return None
    body = _body(name, placed)
    for centre, half in goal_boxes(spec.size, spec.thickness, spec.wall_height):
        _geom(body, "box", pos=_num(*centre), size=_num(*half))
    return Built(body, False)


def _pendulum(placed: Placed, name: str) -> Built:
    """The bob's body, its frame at the bob's centre, hinged at the pivot a rod's length above it.

    The hinge turns about the swing plane's -y axis, so a positive angle puts the bob on the +x side of its plane."""
    spec = placed.spec
    body = _body(name, placed)
    ET.SubElement(body, "joint", name=f"{name}/hinge", type="hinge", pos=_num(0, 0, spec.length), axis="0 -1 0")
    half = spec.bob_size / 2
    _geom(body, "box", size=_num(half, half, half), mass=_num(spec.bob_mass))
    return Built(body, True)


def _bob(placed: Placed) -> tuple[tuple[float, ...], float]:
    px, py, pz = placed.position
    return (px, py, pz - placed.spec.length), placed.yaw


#: object type -> its body's frame (position, yaw) where it is not the object's own position and yaw
FRAMES: dict[str, Callable[[Placed], tuple[tuple[float, ...], float]]] = {
    "plane": lambda p: (p.position, 0.0),
    "goal": lambda p: (p.position, 0.0),
    "pendulum": _bob,
}
#: object type -> its MJCF builder
BUILDERS: dict[str, Callable[[Placed, str], Built | None]] = {
    "plane": _plane,
    "sphere": _shape("sphere", lambda s: (s.radius,)),
    "cylinder": _shape("cylinder", lambda s: (s.radius, s.height / 2)),
    "box": _shape("box", lambda s: tuple(v / 2 for v in s.size)),
    "wedge": _wedge,
    "pendulum": _pendulum,
    "goal": _goal,
}


@dataclass(frozen=True)
class Scene:
    """A task's scene for one placement: its MJCF without the bodies' poses (what a compiled model can be reused
    for), each body's pose, and what a rollout reads back by name."""

    template: str
    poses: dict[str, tuple[tuple[float, ...], tuple[float, ...]]]  # body -> (position, quaternion w x y z)
    movers: tuple[str, ...]  # bodies with a joint, the piece first
    surfaces: tuple[str, ...]  # landing surfaces that collide, in the order of their contact sensors
    watched: tuple[bool, ...] = ()  # per watched pair (see .simulator), whether it is elastic; each has a distance
    # and a relative-velocity sensor, after the landing contact sensors

    def xml(self) -> str:
        """The whole MJCF, poses included."""
        root = ET.fromstring(self.template)
        for body in root.find("worldbody") or ():
            pos, quat = self.poses[body.attrib["name"]]
            body.set("pos", _num(*pos))
            body.set("quat", _num(*quat))
        return ET.tostring(root, encoding="unicode")


def _lands(piece: str, surfaces: tuple[str, ...], a: str, b: str) -> bool:
    """Whether ``a`` and ``b`` are the piece and one of its landing surfaces."""
    return (a == piece and b in surfaces) or (b == piece and a in surfaces)


def scene(task: Task, placed: dict[str, Placed], known: dict | None = None) -> Scene:
    """The MJCF of ``task``'s scene as ``placed`` puts it.

    ``known`` keeps the templates already made (by task and object specs): a placement that only moves bodies reuses
    its template, with only the poses new."""
    spec = task.spec
    key = (id(task), tuple(p.spec for p in placed.values()))
    if known is not None and key in known and known[key][0] is task:  # the template is made: only the poses are new
        _, names, template, *found = known[key]
        return Scene(template, {name: _pose(placed[name]) for name in names}, *found)
    built: dict[str, Built] = {}
    for name, p in placed.items():
        builder = BUILDERS.get(p.spec.type)
        if builder is None:
            raise ValueError(f"no MuJoCo builder for object type {p.spec.type!r}; known: {sorted(BUILDERS)}")
        made = builder(p, name)
        if made is not None:
            built[name] = made
    poses = {name: _pose(placed[name]) for name in built}
    for made in built.values():  # the poses come out of the template, which then serves every placement
        del made.body.attrib["pos"], made.body.attrib["quat"]

    step = spec.physics.timestep
    substep = step / substeps(step)
    root = ET.Element("mujoco", model=spec.name)
    ET.SubElement(root, "compiler", angle="radian")
    # elliptic friction cones: the pyramidal default turns the friction of a fast slide into a normal push when a
    # sliding piece lands back on a table (a puck hopping after the strike left Bridge's table at 1.4 m/s upward)
    ET.SubElement(root, "option", timestep=repr(substep), gravity=_num(0, 0, -spec.physics.gravity), cone="elliptic")
    assets, world = ET.SubElement(root, "asset"), ET.SubElement(root, "worldbody")
    for made in built.values():
        world.append(made.body)
        assets.extend(made.assets)

    ignored = {frozenset(pair) for pair in spec.ignore_collisions}
    contact = ET.SubElement(root, "contact")
    names = list(built)
    surfaces = tuple(s for s in spec.scoring.landing_surfaces if s in built and s != spec.piece)
    watched = []  # elastic pairs, and the piece's pairs with its landing surfaces (a landing is timed to the substep)
    for i, a in enumerate(names):
        for other in names[i + 1 :]:
            if not (built[a].moves or built[other].moves) or frozenset((a, other)) in ignored:
                continue
            if elastic(placed[a].spec, placed[other].spec) or _lands(spec.piece, surfaces, a, other):
                watched.append((a, other))
            attributes = pair_attributes(placed[a].spec, placed[other].spec, substep, step, spec.physics.gravity)
            for ga in built[a].body.iter("geom"):
                for gb in built[other].body.iter("geom"):
                    pair = {"geom1": ga.attrib["name"], "geom2": gb.attrib["name"]}
                    ET.SubElement(contact, "pair", {**pair, **attributes})

    sensors = ET.SubElement(root, "sensor")
    for s in surfaces:
        ET.SubElement(sensors, "contact", name=f"landing/{s}", body1=spec.piece, body2=s, data="found", num="1")
    for a, b in watched:
        ET.SubElement(sensors, "distance", name=f"near/{a}/{b}", body1=a, body2=b, cutoff=repr(LOOKAHEAD))
    for a, b in watched:
        ET.SubElement(sensors, "framelinvel", name=f"speed/{a}/{b}", objtype="body", objname=a, reftype="body",
                      refname=b)  # fmt: skip
    movers = (spec.piece, *(n for n in names if built[n].moves and n != spec.piece))
    bouncy = tuple(elastic(placed[a].spec, placed[b].spec) for a, b in watched)
    template = ET.tostring(root, encoding="unicode")
    if known is not None:
        if len(known) >= 64:
            known.pop(next(iter(known)))
        known[key] = (task, tuple(built), template, movers, surfaces, bouncy)
    return Scene(template, poses, movers, surfaces, bouncy)
