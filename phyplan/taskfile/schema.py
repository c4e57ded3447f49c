"""The task-file schema and its loader.

A task file is YAML read with ``yaml.safe_load`` and validated here. Unknown keys are rejected and every
problem is reported with the file, the YAML path (``objects[2].mass``), what was expected and what was found.
Numbers may be written as arithmetic on ``pi`` (``pi/2``, ``-3*pi/4``, ``0.835*pi/2``). Files are read under the
limits of :mod:`phyplan.taskfile.safeyaml`, and physical quantities must lie in sane ranges (:data:`LIMITS`).
"""

from __future__ import annotations

import ast
import math
import operator
import reprlib
import typing
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, TypedDict, TypeVar

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator
from pydantic.fields import FieldInfo
from pydantic_core import ErrorDetails

from phyplan.core.errors import TaskFileError
from phyplan.taskfile.safeyaml import load_yaml


class _Limits(TypedDict):
    magnitude: float
    expression: int
    mass: tuple[float, float]
    size: tuple[float, float]
    timestep: tuple[float, float]
    max_time: tuple[float, float]
    steps: tuple[int, int]
    gravity: tuple[float, float]


_Ranged = Literal["mass", "size", "timestep", "max_time", "gravity"]
#: Sanity limits on physical quantities (SI units): a value outside is a typo, not an experiment.
LIMITS: _Limits = {
    "magnitude": 1e6,  # any number
    "expression": 200,  # characters of an expression like 'pi/2'
    "mass": (1e-6, 1e6),  # kg
    "size": (1e-4, 1e3),  # m: radii, lengths, box and goal sizes
    "timestep": (1e-5, 0.05),  # s
    "max_time": (1e-3, 120.0),  # s
    "steps": (10, 200_000),  # max_time / timestep: the steps of one rollout
    "gravity": (1e-3, 100.0),  # m/s²
}

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _eval_expr(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        v = _eval_expr(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval_expr(node.left), _eval_expr(node.right))
    raise ValueError("unsupported expression")


def _bounded(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"expected a finite number, found {value!r}")
    if abs(value) > LIMITS["magnitude"]:
        raise ValueError(f"expected a number of magnitude at most {LIMITS['magnitude']:g}, found {value:.6g}")
    return value


def parse_number(value: Any) -> float:
    """A YAML number, or a string of + - * / over numbers and ``pi``, finite and of magnitude at most 1e6."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number, found {value!r}")
    if isinstance(value, int | float):
        try:
            return _bounded(float(value))
        except OverflowError:  # an int too big for a float
            raise ValueError(f"expected a number of magnitude at most {LIMITS['magnitude']:g}") from None
    if isinstance(value, str):
        if len(value) > LIMITS["expression"]:
            raise ValueError(f"expected a number or a short expression (at most {LIMITS['expression']} characters)")
        try:
            result = _eval_expr(ast.parse(value.strip(), mode="eval").body)
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, RecursionError, MemoryError):
            raise ValueError(f"expected a number or an expression like 'pi/2', found {_shown(value)}") from None
        return _bounded(result)
    raise ValueError(f"expected a finite number, found {_shown(value)}")


_UNITS = {"mass": "kg", "size": "m", "timestep": "s", "max_time": "s", "gravity": "m/s²"}


def _within(name: _Ranged) -> Any:
    """A check that a quantity lies in its sanity range, with a message saying which range and unit."""
    low, high = LIMITS[name]

    def check(value: float) -> float:
        if not low <= value <= high:
            raise ValueError(f"expected a {name} in [{low:g}, {high:g}] {_UNITS[name]}, found {value:g}")
        return value

    return AfterValidator(check)


Num = Annotated[float, BeforeValidator(parse_number)]
Positive = Annotated[Num, Field(gt=0)]
NonNegative = Annotated[Num, Field(ge=0)]
Mass = Annotated[Num, _within("mass")]
Size = Annotated[Num, _within("size")]
Vec2 = tuple[Num, Num]
Vec3 = tuple[Num, Num, Num]
Color = tuple[
    Annotated[int, Field(ge=0, le=255)], Annotated[int, Field(ge=0, le=255)], Annotated[int, Field(ge=0, le=255)]
]
Name = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
PluginId = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_.-]*$")]


class Range(BaseModel):
    """A closed interval [low, high] with low < high."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    low: Num
    high: Num

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, value: Any) -> Any:
        if isinstance(value, list | tuple):
            if len(value) != 2:
                raise ValueError(f"expected [low, high], found {value!r}")
            return {"low": value[0], "high": value[1]}
        return value

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if not self.low < self.high:
            raise ValueError(f"expected low < high, found [{self.low}, {self.high}]")
        return self


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PhysicsSpec(_Strict):
    """World settings shared by all simulators."""

    gravity: Annotated[Num, _within("gravity")] = 9.8
    timestep: Annotated[Num, _within("timestep")] = 1 / 240
    max_time: Annotated[Num, _within("max_time")] = 4.0
    #: rad/s: the fine simulator caps every body's angular speed here (pybullet's default, 100, limits a ball of
    #: radius r to rolling at 100·r m/s); raise it for small, fast-rolling pieces
    max_angular_speed: Positive = 100.0

    @model_validator(mode="after")
    def _steps(self) -> PhysicsSpec:
        low, high = LIMITS["steps"]
        steps = self.max_time / self.timestep
        if not low <= steps <= high:
            raise ValueError(f"max_time / timestep = {steps:.6g} steps per rollout; expected between {low} and {high}")
        return self


class ObjectBase(_Strict):
    """What every object type states about itself: the geometry facts that simulators, recorders, cameras and robots
    read from the spec instead of switching on its ``type`` (see docs/reference/objects.md).

    Lengths are metres in the object's own frame (its anchor at the origin, unturned)."""

    #: the action modes an action parameter may set on an object of this type (none: it cannot be acted on)
    modes: ClassVar[tuple[str, ...]] = ()
    #: whether it may be the task's piece
    can_be_piece: ClassVar[bool] = False
    #: whether it stands somewhere: it bounds the region a camera frames (:func:`phyplan.taskfile.scene.extent`); the
    #: floor and the goal (placed by the context) do not
    framed: ClassVar[bool] = True
    #: whether it is the floor, the lowest surface a camera looks down on
    ground: ClassVar[bool] = False

    @property
    def anchor(self) -> tuple[float, float, float]:
        """Where the task file places it: its position (a pendulum's pivot, a plane's height)."""
        raise NotImplementedError

    @property
    def moves(self) -> bool:
        """Whether a rollout moves it (its track is recorded)."""
        return False

    @property
    def support_height(self) -> float:
        """Height of its centre above a surface it rests on (a piece on a table)."""
        raise NotImplementedError(f"a {self.type} does not rest on a surface")  # type: ignore[attr-defined]

    @property
    def reach(self) -> float:
        """Horizontal distance from its centre to its edge (the least, for a box)."""
        raise NotImplementedError(f"a {self.type} has no horizontal reach")  # type: ignore[attr-defined]

    @property
    def grasp_point(self) -> tuple[float, float, float]:
        """Where a hand takes hold of it from above: the top centre (a sphere's centre)."""
        return (0.0, 0.0, 0.0)

    @property
    def grip_width(self) -> float:
        """Half the width a parallel gripper closes on."""
        raise NotImplementedError(f"a {self.type} cannot be gripped")  # type: ignore[attr-defined]

    @property
    def look_offset(self) -> float:
        """How far its reference point lies behind the mean of its visible surface along a camera's ray
        (:class:`phyplan.perception.detection.Appearance`)."""
        return 0.0


class _Body(ObjectBase):
    name: Name
    position: Vec3 = (0.0, 0.0, 0.0)
    yaw: Num = 0.0
    fixed: bool = False
    mass: Mass | None = None
    friction: NonNegative = 0.5
    #: resistance to rolling and to spinning about the contact normal (pybullet's rollingFriction and
    #: spinningFriction, in metres: torque per unit normal force; a contact combines the two bodies' values)
    rolling_friction: NonNegative = 0.0
    spinning_friction: NonNegative = 0.0
    restitution: Annotated[Num, Field(ge=0, le=1.5)] = 0.0
    velocity: Vec3 = (0.0, 0.0, 0.0)
    inertia: tuple[Positive, Positive, Positive] | None = None  # principal moments; None: from the shape
    color: Color = (160, 160, 160)

    modes: ClassVar[tuple[str, ...]] = ("x", "y", "z", "yaw", "vx", "vy", "vz")
    can_be_piece: ClassVar[bool] = True

    @model_validator(mode="after")
    def _mass_if_moving(self) -> _Body:
        if not self.fixed and self.mass is None:
            raise ValueError("a body that is not fixed needs a mass (kg); set `mass:` or `fixed: true`")
        return self

    @property
    def anchor(self) -> tuple[float, float, float]:
        return self.position

    @property
    def moves(self) -> bool:
        return not self.fixed


#: the base of a rigid body's spec (position, yaw, mass, friction, restitution, colour, ...): a new object type that is
#: a rigid body subclasses it (docs/reference/objects.md)
BodySpec = _Body


class SphereSpec(_Body):
    type: Literal["sphere"]
    radius: Size

    @property
    def support_height(self) -> float:
        return self.radius

    @property
    def reach(self) -> float:
        return self.radius

    @property
    def grip_width(self) -> float:
        return self.radius

    @property
    def look_offset(self) -> float:
        return 2 * self.radius / 3  # the mean of a sphere's visible cap lies 2r/3 in front of its centre


class CylinderSpec(_Body):
    """A cylinder with its axis along z (a puck, a round table)."""

    type: Literal["cylinder"]
    radius: Size
    height: Size

    @property
    def support_height(self) -> float:
        return self.height / 2

    @property
    def reach(self) -> float:
        return self.radius

    @property
    def grasp_point(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.height / 2)

    @property
    def grip_width(self) -> float:
        return self.radius

    @property
    def look_offset(self) -> float:
        return self.height / 2


class BoxSpec(_Body):
    type: Literal["box"]
    size: tuple[Size, Size, Size]

    @property
    def support_height(self) -> float:
        return self.size[2] / 2

    @property
    def reach(self) -> float:
        return min(self.size[:2]) / 2

    @property
    def grasp_point(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.size[2] / 2)

    @property
    def grip_width(self) -> float:
        return self.size[1] / 2

    @property
    def look_offset(self) -> float:
        return self.size[2] / 2


class WedgeSpec(_Body):
    """A triangular prism: footprint ``size`` (x, y), rising at ``incline`` toward +y, base at position z."""

    type: Literal["wedge"]
    size: tuple[Size, Size]
    incline: Annotated[Num, Field(gt=0, lt=math.pi / 2)]
    fixed: bool = True

    modes: ClassVar[tuple[str, ...]] = ("x", "y", "yaw")
    can_be_piece: ClassVar[bool] = False

    @property
    def grasp_point(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.size[1] / 2 * math.tan(self.incline))  # the incline above the centre

    @property
    def grip_width(self) -> float:
        return self.size[0] / 2


class PendulumSpec(ObjectBase):
    """A bob on a massless rod, hinged at ``pivot``; it swings in the plane of yaw ``yaw`` (0: the x-z plane).

    Released at angle theta from the vertical on the +x side of its plane, it swings toward -x.
    """

    type: Literal["pendulum"]
    name: Name
    pivot: Vec3
    yaw: Num = 0.0
    length: Size
    bob_size: Size
    bob_mass: Mass
    friction: NonNegative = 0.0
    restitution: Annotated[Num, Field(ge=0, le=1.5)] = 1.0
    color: Color = (90, 90, 200)

    modes: ClassVar[tuple[str, ...]] = ("yaw", "release_angle", "release_velocity")

    @property
    def anchor(self) -> tuple[float, float, float]:
        return self.pivot

    @property
    def moves(self) -> bool:
        return True

    @property
    def grip_width(self) -> float:
        return self.bob_size / 2

    @property
    def look_offset(self) -> float:
        return self.bob_size / 2

    @staticmethod
    def swing_angle(pivot: Any, yaw: float, bob: Any) -> float:
        """The angle from the vertical, in the swing plane of ``yaw``, at which the bob is at ``bob`` (xyz)."""
        dx = float((np.asarray(bob[:2]) - np.asarray(pivot)[:2]) @ [math.cos(yaw), math.sin(yaw)])
        return math.atan2(dx, -(float(bob[2]) - float(pivot[2])))


class PlaneSpec(ObjectBase):
    """An infinite horizontal plane at ``height``: the floor."""

    type: Literal["plane"]
    name: Name
    height: Num = 0.0
    friction: NonNegative = 1.0
    rolling_friction: NonNegative = 0.0
    spinning_friction: NonNegative = 0.0
    restitution: Annotated[Num, Field(ge=0, le=1.5)] = 0.0
    color: Color = (200, 200, 200)

    framed: ClassVar[bool] = False
    ground: ClassVar[bool] = True

    @property
    def anchor(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.height)


class GoalSpec(ObjectBase):
    """The goal region: a ``size`` (x, y) footprint whose xy comes from the context, base at ``z``.

    With ``wall_height`` > 0 it is a box the piece falls into; ``collide: false`` makes it a marked patch.
    """

    type: Literal["goal"]
    name: Name
    size: tuple[Size, Size]
    z: Num
    thickness: Size = 0.01
    wall_height: NonNegative = 0.0
    collide: bool = True
    friction: NonNegative = 1.0
    restitution: Annotated[Num, Field(ge=0, le=1.5)] = 0.0
    color: Color = (220, 40, 40)

    framed: ClassVar[bool] = False

    @property
    def anchor(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.z)  # the task's goal stands where the context draws it

    @property
    def look_offset(self) -> float:
        return self.thickness


#: object type -> its spec class: the task-file schema's object types (:func:`register_object_type` adds one)
OBJECT_SPECS: dict[str, type[ObjectBase]] = {
    cls.model_fields["type"].annotation.__args__[0]: cls  # type: ignore[union-attr]
    for cls in (SphereSpec, CylinderSpec, BoxSpec, WedgeSpec, PendulumSpec, PlaneSpec, GoalSpec)
}
ObjectSpec = Annotated[
    SphereSpec | CylinderSpec | BoxSpec | WedgeSpec | PendulumSpec | PlaneSpec | GoalSpec,
    Field(discriminator="type"),
]
OBJECT_TYPES = tuple(OBJECT_SPECS)

#: The modes an action parameter may set, by object type.
MODES: dict[str, tuple[str, ...]] = {kind: cls.modes for kind, cls in OBJECT_SPECS.items() if cls.modes}


class _Bounded(_Strict):
    low: Num
    high: Num

    @model_validator(mode="after")
    def _ordered(self) -> _Bounded:
        if not self.low < self.high:
            raise ValueError(f"expected low < high, found low={self.low}, high={self.high}")
        return self


class ActionSpec(_Bounded):
    """One action parameter: it sets ``mode`` of ``object`` to a value in [low, high].

    ``yaw`` rotates the object about the vertical axis through ``pivot`` (xy; default: the object itself).
    """

    name: Name
    object: Name
    mode: str
    unit: str
    pivot: Vec2 | None = None
    description: str = ""


class PolarGoal(_Strict):
    """goal = origin + d·(cos a, sin a), a ~ U(angle), d ~ U(distance)."""

    origin: Vec2 = (0.0, 0.0)
    angle: Range
    distance: Range


class Region(_Strict):
    x: Range
    y: Range


class Within(_Strict):
    """Keep only goals whose distance from ``origin`` (xy) lies in ``distance`` = [min, max]."""

    origin: Vec2 = (0.0, 0.0)
    distance: Range

    def holds(self, goal: np.ndarray) -> bool:
        """Whether ``goal`` (x, y) lies within the distance range of the origin."""
        d = math.hypot(goal[0] - self.origin[0], goal[1] - self.origin[1])
        return self.distance.low <= d <= self.distance.high


#: draws of the goal sampler ``within`` may reject in a row before the sampler is declared empty
WITHIN_TRIES = 10_000


class GoalSampler(_Strict):
    """Exactly one of ``polar`` or ``regions`` (uniform over a union of rectangles, area-weighted); optionally
    ``within``, which keeps only the goals at a distance in [min, max] from a point (redrawing the others)."""

    polar: PolarGoal | None = None
    regions: list[Region] | None = None
    within: Within | None = None

    @model_validator(mode="after")
    def _one(self) -> GoalSampler:
        if (self.polar is None) == (self.regions is None):
            raise ValueError("expected exactly one of `polar` or `regions`")
        if self.regions is not None and not self.regions:
            raise ValueError("expected at least one region")
        if self.within is not None:
            rng = np.random.default_rng(0)
            if not any(self.within.holds(self._draw(rng)) for _ in range(WITHIN_TRIES)):
                w = self.within
                raise ValueError(
                    f"`within`: none of {WITHIN_TRIES} goals drawn lies {w.distance.low:g}..{w.distance.high:g} m "
                    f"from {list(w.origin)}; expected a distance range that meets the goal sampler's area"
                )
        return self

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A goal position (x, y) drawn from ``rng`` (redrawn until ``within`` holds, if it is given)."""
        goal = self._draw(rng)
        if self.within is None:
            return goal
        for _ in range(WITHIN_TRIES):
            if self.within.holds(goal):
                return goal
            goal = self._draw(rng)
        raise ValueError(f"context.goal.within: no goal within {WITHIN_TRIES} draws")

    def _draw(self, rng: np.random.Generator) -> np.ndarray:
        """One draw of ``polar`` or ``regions``."""
        if self.polar is not None:
            p = self.polar
            a = rng.uniform(p.angle.low, p.angle.high)
            d = rng.uniform(p.distance.low, p.distance.high)
            return np.array(p.origin) + d * np.array([math.cos(a), math.sin(a)])
        regions = self.regions or []
        areas = np.array([(r.x.high - r.x.low) * (r.y.high - r.y.low) for r in regions])
        r = regions[int(rng.choice(len(regions), p=areas / areas.sum()))]
        return np.array([rng.uniform(r.x.low, r.x.high), rng.uniform(r.y.low, r.y.high)])


class ContextSpec(_Strict):
    goal: GoalSampler


class LatentSpec(_Bounded):
    """A hidden physical parameter drawn per context, uniform in [low, high]."""

    name: Name
    object: Name
    property: Literal["friction", "restitution", "mass", "rolling_friction", "spinning_friction"]
    low: NonNegative
    high: NonNegative
    description: str = ""


class ScoringSpec(_Strict):
    """The landing event, defined once for every simulator.

    The piece lands at the first of: touching one of ``landing_surfaces``; coming to rest (speed below
    ``rest_speed`` for ``rest_time`` after it had moved); the time limit. Its xy then is the landing point.
    """

    landing_surfaces: list[Name]
    rest_speed: Positive = 0.01
    rest_time: Positive = 0.05


class RobotSpec(_Strict):
    """A Franka Panda arm (pybullet_data's ``franka_panda``) on a fixed base that executes actions.

    ``position`` is its base (on a stand where z is above the floor), ``yaw`` the direction its base faces,
    ``mount: ceiling`` hangs it upside down. Each action parameter's object is delegated to a robot that
    reaches it; which one is worked out when the robot simulator is built.
    """

    name: Name
    position: Vec3
    yaw: Num = 0.0
    mount: Literal["floor", "ceiling"] = "floor"


class CameraNoise(_Strict):
    """Sensor noise, drawn from a seeded generator: ``depth`` std (m) added to each depth pixel, ``pixel`` std added
    to each RGB channel (0-255 units)."""

    depth: NonNegative = 0.0
    pixel: NonNegative = 0.0


class CameraSpec(_Strict):
    """A pinhole RGB-D camera at ``position`` looking at ``target`` (``up`` fixes the roll).

    Intrinsics: either ``fov`` (vertical field of view, degrees; square pixels) or ``fx`` and ``fy`` (focal lengths,
    pixels); the principal point is the image centre. Depth is valid between ``near`` and ``far`` (m); ``fps`` is the
    rate at which it films a rollout.
    """

    name: Name
    position: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    width: Annotated[int, Field(ge=8, le=4096)] = 320
    height: Annotated[int, Field(ge=8, le=4096)] = 240
    fov: Annotated[Num, Field(gt=0, lt=180)] | None = None
    fx: Positive | None = None
    fy: Positive | None = None
    near: Positive = 0.05
    far: Positive = 20.0
    fps: Positive = 30.0
    noise: CameraNoise = CameraNoise()

    @model_validator(mode="after")
    def _consistent(self) -> CameraSpec:
        if (self.fov is None) == (self.fx is None and self.fy is None):
            raise ValueError("expected either `fov` (degrees) or both `fx` and `fy` (pixels)")
        if (self.fx is None) != (self.fy is None):
            raise ValueError("expected both `fx` and `fy` (pixels), or `fov` instead")
        if not self.near < self.far:
            raise ValueError(f"expected near < far, found near={self.near}, far={self.far}")
        forward = [t - p for t, p in zip(self.target, self.position, strict=True)]
        norm = math.sqrt(sum(f * f for f in forward))
        if norm < 1e-9:
            raise ValueError("expected `target` to differ from `position`")
        up_norm = math.sqrt(sum(u * u for u in self.up))
        cross = (
            forward[1] * self.up[2] - forward[2] * self.up[1],
            forward[2] * self.up[0] - forward[0] * self.up[2],
            forward[0] * self.up[1] - forward[1] * self.up[0],
        )
        if up_norm < 1e-9 or math.sqrt(sum(c * c for c in cross)) < 1e-6 * norm * up_norm:
            raise ValueError(f"expected `up` not parallel to the viewing direction, found up={list(self.up)}")
        return self


class SkillStep(_Strict):
    """One entry of the skill chain: a skill id, and optionally the object it models (``{skill: swing, object:
    pend_y}``). Without ``object`` the skill acts on the object the piece meets (see docs/composition.md)."""

    skill: PluginId
    object: Name | None = None

    @model_validator(mode="before")
    @classmethod
    def _from_id(cls, value: Any) -> Any:
        return {"skill": value} if isinstance(value, str) else value

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: Any) -> dict[str, Any]:
        # an entry may also be the skill id alone (``_from_id``): editors validating against the schema accept both
        return {"anyOf": [{"type": "string", "description": "a skill id"}, handler(core_schema)]}


#: the object types a chain entry's ``object`` may name, by skill
STEP_OBJECTS: dict[str, tuple[str, ...]] = {
    "swing": ("pendulum",),
    "bounce": ("wedge",),
    "slide": ("box", "cylinder", "plane"),
}


class TaskSpec(_Strict):
    """A whole task: scene, piece, goal, actions, context and latent distributions, skill chain, scoring.

    ``ignore_collisions`` lists pairs of objects that pass through each other (e.g. a pendulum bob that
    grazes the table so that it can strike a thin puck at its centre). ``robots`` are the arms that carry
    out actions when trials run with ``--robot``. ``cameras`` film the scene for perception (the first one is used;
    without any, :func:`phyplan.perception.default_camera` frames every goal and the piece from above).
    """

    name: Name
    description: str = ""
    version: Annotated[int, Field(ge=1)] = 1
    physics: PhysicsSpec = PhysicsSpec()
    objects: list[ObjectSpec]
    piece: Name
    goal: Name
    actions: list[ActionSpec]
    context: ContextSpec
    latents: list[LatentSpec] = []
    ignore_collisions: list[tuple[Name, Name]] = []
    skills: list[SkillStep] = []
    #: a folder of skill weights (relative to the task file) used instead of the shipped ones where it holds a skill's
    #: file; default ``<task file stem>.skills`` beside the task file, where `phyplan skills train --cover` writes
    skill_weights: str | None = None
    scoring: ScoringSpec
    robots: list[RobotSpec] = []
    cameras: list[CameraSpec] = []

    @property
    def skill_ids(self) -> list[str]:
        """The chain's skill ids, in order."""
        return [step.skill for step in self.skills]

    def object(self, name: str) -> Any:
        """The object spec called ``name``."""
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(name)


def _cross_check(spec: TaskSpec) -> list[tuple[str, str]]:
    """Checks that span several fields: names that must exist, modes that must fit their object."""
    problems: list[tuple[str, str]] = []

    def unique(section: str, items: list[Any], what: str) -> None:
        seen: set[str] = set()
        for i, item in enumerate(items):
            if item.name in seen:
                problems.append((f"{section}[{i}].name", f"duplicate {what} name {item.name!r}"))
            seen.add(item.name)

    unique("objects", spec.objects, "object")
    unique("actions", spec.actions, "action")
    unique("robots", spec.robots, "robot")
    unique("cameras", spec.cameras, "camera")
    names = {obj.name: obj for obj in spec.objects}
    known = sorted(names)

    def ref(path: str, name: str, types: tuple[str, ...]) -> Any:
        obj = names.get(name)
        if obj is None:
            problems.append((path, f"no object named {name!r}; objects are {known}"))
        elif obj.type not in types:
            problems.append((path, f"{name!r} is a {obj.type}; expected one of {list(types)}"))
        else:
            return obj
        return None

    piece = ref("piece", spec.piece, tuple(t for t, cls in OBJECT_SPECS.items() if cls.can_be_piece))
    if piece is not None and piece.fixed:
        problems.append(("piece", f"the piece {spec.piece!r} must not be fixed"))
    ref("goal", spec.goal, ("goal",))
    for i, act in enumerate(spec.actions):
        obj = ref(f"actions[{i}].object", act.object, tuple(MODES))
        if obj is not None and act.mode not in MODES[obj.type]:
            problems.append(
                (
                    f"actions[{i}].mode",
                    f"{act.mode!r} is not a mode of a {obj.type}; expected one of {list(MODES[obj.type])}",
                )
            )
        elif obj is not None and obj.type == "sphere" and act.object != spec.piece:
            problems.append(
                (
                    f"actions[{i}].object",
                    f"{act.object!r} is a sphere that is not the piece: no skill models a ball the piece meets, so "
                    "an action on it would move nothing in the coarse simulator; act on the piece, a box, cylinder, "
                    "wedge or pendulum",
                )
            )
        elif obj is not None and act.mode.startswith("v") and act.object != spec.piece:
            problems.append(
                (
                    f"actions[{i}].mode",
                    f"{act.mode!r} sets an initial velocity, which only the piece ({spec.piece!r}) may have: no skill "
                    f"models a moving {obj.type}; set a position or yaw of {act.object!r} instead",
                )
            )
    if not spec.actions:
        problems.append(("actions", "expected at least one action parameter"))
    for i, step in enumerate(spec.skills):
        if step.object is not None:
            allowed = STEP_OBJECTS.get(step.skill, OBJECT_TYPES)
            ref(f"skills[{i}].object", step.object, allowed)
    for i, lat in enumerate(spec.latents):
        obj = ref(f"latents[{i}].object", lat.object, tuple(t for t in OBJECT_TYPES if t != "plane"))
        if obj is not None and getattr(obj, lat.property, None) is None:
            problems.append((f"latents[{i}].property", f"{lat.object!r} (a {obj.type}) has no {lat.property} to vary"))
    for i, pair in enumerate(spec.ignore_collisions):
        for j, name in enumerate(pair):
            ref(f"ignore_collisions[{i}][{j}]", name, OBJECT_TYPES)
    for i, surface in enumerate(spec.scoring.landing_surfaces):
        ref(f"scoring.landing_surfaces[{i}]", surface, OBJECT_TYPES)
    return problems


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _tag(model: type[BaseModel]) -> str | None:
    field = model.model_fields.get("type")
    return typing.get_args(field.annotation)[0] if field is not None else None


def _describe(loc: tuple[Any, ...], root: type[BaseModel]) -> tuple[str, type[BaseModel] | None]:
    """Turn a pydantic location into a YAML path, and find the model that holds its last key."""
    path, holders = "", [root]
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
            continue
        tags = {_tag(m): m for m in holders}
        if len(holders) > 1 and part in tags:  # a discriminated union's tag, not a YAML key
            holders = [tags[part]]
            continue
        owners = [m for m in holders if part in m.model_fields]
        path = f"{path}.{part}" if path else str(part)
        if not owners:
            break
        holders = _models_in(owners[0].model_fields[part].annotation)
    return path, holders[0] if len(holders) == 1 else None


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlong = 2, 60, 60, 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4


def _shown(value: Any) -> str:
    """A bounded repr: the input may be huge (a long string, a wide list, shared references nested deep)."""
    return _REPR.repr(value)


def _message(err: ErrorDetails, holder: type[BaseModel] | None) -> str:
    kind, found = err["type"], err.get("input")
    if kind == "extra_forbidden":
        allowed = f"; allowed keys: {sorted(holder.model_fields)}" if holder is not None else ""
        return f"unknown key{allowed}"
    if kind == "missing":
        return "required key is missing"
    if kind == "union_tag_invalid":
        tag = found.get("type") if isinstance(found, dict) else None
        return f"unknown object type {_shown(tag)}; expected one of {list(OBJECT_TYPES)}"
    if kind == "union_tag_not_found":
        return f"missing `type`; expected one of {list(OBJECT_TYPES)}"
    msg = err["msg"].removeprefix("Value error, ")
    if len(msg) > 300:
        msg = msg[:297] + "..."
    if "found" not in msg:
        msg += f", found {_shown(found)}"
    return msg


M = TypeVar("M", bound=BaseModel)


def validate_model(root: type[M], data: Any, file: str, kind: str = "task file") -> M:
    """Validate parsed YAML against ``root``; raise TaskFileError listing every problem by its YAML path."""
    if not isinstance(data, dict):
        raise TaskFileError(file, [("", f"expected a mapping of keys, found {type(data).__name__}")], kind)
    try:
        return root.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            path, holder = _describe(tuple(err["loc"]), root)
            problems.append((path, _message(err, holder)))
        raise TaskFileError(file, problems, kind) from None


def read_yaml(path: str | Path, kind: str = "task file") -> Any:
    """Parse a YAML file safely and within bounds (:func:`phyplan.taskfile.safeyaml.load_yaml`); errors name the file
    and the line."""
    return load_yaml(path, kind)


def validate_task_dict(data: Any, file: str) -> TaskSpec:
    """Validate a parsed task file; raise TaskFileError listing every problem."""
    if not isinstance(data, dict):
        raise TaskFileError(file, [("", f"expected a mapping of task keys, found {type(data).__name__}")])
    spec = validate_model(TaskSpec, data, file)
    problems = _cross_check(spec)
    if problems:
        raise TaskFileError(file, problems)
    return spec


def load_task_spec(path: str | Path) -> TaskSpec:
    """Read and validate a task file."""
    return validate_task_dict(read_yaml(path), str(path))


def register_object_type(cls: type[ObjectBase]) -> None:
    """Make ``cls`` (a spec class with a ``type: Literal["name"]`` field and the facts of :class:`ObjectBase`) an
    object type of the task-file schema. Each backend then needs its own entry for the type (its builder table)."""
    field = cls.model_fields.get("type")
    kinds = typing.get_args(field.annotation) if field is not None else ()
    if len(kinds) != 1 or not isinstance(kinds[0], str):
        raise TypeError(f"{cls.__name__} needs a field `type: Literal['<name>']`")
    OBJECT_SPECS[kinds[0]] = cls
    _rebuild()


def unregister_object_type(kind: str) -> None:
    """Take object type ``kind`` out of the schema again (a test's toy type)."""
    OBJECT_SPECS.pop(kind, None)
    _rebuild()


def _rebuild() -> None:
    global OBJECT_TYPES
    OBJECT_TYPES = tuple(OBJECT_SPECS)
    MODES.clear()
    MODES.update({kind: cls.modes for kind, cls in OBJECT_SPECS.items() if cls.modes})
    union: Any = typing.Union[tuple(OBJECT_SPECS.values())]  # noqa: UP007  # a union built at run time
    annotation: Any = list[Annotated[union, Field(discriminator="type")]]
    TaskSpec.model_fields["objects"] = FieldInfo.from_annotation(annotation)
    TaskSpec.model_rebuild(force=True)
