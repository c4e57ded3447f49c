"""Distances between the arms and the scene, and collision-free joint paths (RRT-Connect) between two poses.

The same :class:`Clearance` measures the simulated arms in the physics client (what they really came near) and the
arms' twins in the planning client (whether a planned waypoint keeps its margin). Distances come from pybullet's
closest-point queries, which ignore collision filters: an arm is measured against every other body, except

* its base against the body it stands on (its mount, found when the world is built), and
* its hand and fingers against the object they hold (``holding``: its bodies): a gripper's pads are not modelled,
  so the hand and that object do not collide; the hand lets go of it when it has backed away after the release
  (a pendulum's rod stays exempt until then, as a hand above the bob straddles it).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from phyplan.core.errors import SimulationError

HAND_LINKS = frozenset((7, 8, 9, 10, 11))  # the flange, the hand, both fingers and the grasp target
QUERY = 0.05  # m: distances are measured up to this; a larger clearance reads as QUERY
MARGIN = 0.005  # m: a planned waypoint keeps this far from every obstacle
EDGE_STEP = 0.04  # rad: the largest joint change between two checked configurations of a joint path
RRT_STEP = 0.3  # rad: how far one RRT-Connect extension reaches
RRT_BUDGET = 3000  # RRT-Connect extensions before giving up (no wall-clock limit: a trial must replay alike)
SHORTCUTS = 40  # attempts to shorten a found path
CARRIED = -3  # the "link" of a carried tool in a Nearest


@dataclass(frozen=True, slots=True)
class Nearest:
    """The closest approach found: the distance (negative: penetration), the arm, its link, and the obstacle."""

    distance: float
    arm: str = ""
    link: int = -2
    obstacle: str = ""

    def closer(self, other: Nearest) -> Nearest:
        return other if other.distance < self.distance else self


FAR = Nearest(QUERY)


def _around(boxes: Iterable[tuple[tuple[float, ...], tuple[float, ...]]]) -> tuple[list[float], list[float]]:
    """The corners of the box that holds ``boxes`` (each a low and a high corner), grown by ``QUERY``."""
    # plain tuples: this runs thousands of times a trial, and numpy's overhead was most of its cost
    lows, highs = zip(*boxes, strict=True)
    return [min(v) - QUERY for v in zip(*lows, strict=True)], [max(v) + QUERY for v in zip(*highs, strict=True)]


class Clearance:
    """The arms and the obstacles of one pybullet client, by name.

    ``arms`` maps an arm's name to its body in this client, or to the bodies that stand for its links (body ->
    link index); ``obstacles`` maps an object's name to its bodies (a pendulum: its bob and rod).
    """

    def __init__(self, cid: int, arms: Mapping[str, int | Mapping[int, int]], obstacles: Mapping[str, Iterable[int]]):
        self.cid = cid
        self.parts = {
            name: [(body, None)] if isinstance(body, int) else list(body.items()) for name, body in arms.items()
        }
        self.obstacles = {name: tuple(bodies) for name, bodies in obstacles.items()}
        self.mounts: dict[str, set[str]] = {name: set() for name in arms}
        self.holding: dict[str, frozenset[int]] = {}  # arm -> the bodies its hand holds
        self._link_counts: dict[int, range] = {}
        self._targets: dict[str, list[tuple[str, tuple[int, ...], bool]]] = {}
        # added to an arm's distances to what its hand holds: a planner may let the arm come closer to that
        # object than its margin (a forearm over a tool it carries), though not into it
        self.held_slack = 0.0
        for arm, parts in self.parts.items():
            for body, link in parts:
                if link not in (None, -1):
                    continue
                base = {"linkIndexA": -1} if link is None else {}
                for name, bodies in self.obstacles.items():
                    if any(pb.getClosestPoints(body, b, 0.002, physicsClientId=cid, **base) for b in bodies):
                        self.mounts[arm].add(name)

    def _points(self, a: int, b: int) -> list:
        return pb.getClosestPoints(a, b, QUERY, physicsClientId=self.cid)

    def _boxes(self, body: int) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """The bounding box of each of ``body``'s links, the base first."""
        cid = self.cid
        return [pb.getAABB(body, link, physicsClientId=cid) for link in self._links(body)]

    def _near(self, body: int, boxes: list | None = None) -> set[int]:
        """The bodies whose bounding boxes come within ``QUERY`` of ``body``'s (``boxes``: its links'), a cheap
        first cut."""
        lo, hi = _around(boxes or self._boxes(body))
        return {b for b, _ in pb.getOverlappingObjects(lo, hi, physicsClientId=self.cid) or ()}

    def _reaches(self, boxes: list, links: Iterable[int], body: int) -> bool:
        """Whether the box of any of ``links`` (``boxes`` holds a body's, the base first) comes within ``QUERY`` of
        ``body``'s bounding box: where none does, no point of theirs is that close (a box holds its link), and the
        closest-point query can be left out."""
        (x0, y0, z0), (x1, y1, z1) = _around(self._boxes(body))
        for link in links:
            (a0, b0, c0), (a1, b1, c1) = boxes[link + 1]
            if a0 <= x1 and a1 >= x0 and b0 <= y1 and b1 >= y0 and c0 <= z1 and c1 >= z0:
                return True
        return False

    def _links(self, body: int) -> range:
        """The body's links, the base (-1) first."""
        if body not in self._link_counts:
            self._link_counts[body] = range(-1, pb.getNumJoints(body, physicsClientId=self.cid))
        return self._link_counts[body]

    def _obstacles_of(self, name: str) -> list[tuple[str, tuple[int, ...], bool]]:
        """What arm ``name`` is measured against: each obstacle (its bodies, whether the arm stands on it), then
        each other arm."""
        if name not in self._targets:
            targets = [(n, bodies, n in self.mounts[name]) for n, bodies in self.obstacles.items()]
            targets += [(f"robot {o!r}", tuple(b for b, _ in p), False) for o, p in self.parts.items() if o != name]
            self._targets[name] = targets
        return self._targets[name]

    def arm(self, name: str, only: Iterable[str] | None = None) -> Nearest:
        """The closest approach of arm ``name`` to every obstacle and every other arm (or ``only`` those named)."""
        held, best = self.holding.get(name, frozenset()), FAR
        targets = self._obstacles_of(name)
        if only is not None:
            wanted = set(only)
            targets = [t for t in targets if t[0] in wanted]
        for body, fixed in self.parts[name]:
            boxes = self._boxes(body)
            near, every = self._near(body, boxes), self._links(body)
            for obstacle, bodies, mount in targets:
                for b in bodies:
                    if b not in near:
                        continue
                    if fixed is None and obstacle in self.obstacles:  # the links whose points would count
                        links = [k for k in every if not ((k == -1 and mount) or (k in HAND_LINKS and b in held))]
                        if not self._reaches(boxes, links, b):
                            continue
                    for p in self._points(body, b):
                        link = p[3] if fixed is None else fixed
                        if (link == -1 and mount) or (link in HAND_LINKS and b in held):
                            continue
                        d = p[8] + (self.held_slack if b in held else 0.0)
                        if d < best.distance:
                            best = Nearest(d, name, link, obstacle)
        return best

    def tool(self, name: str, body: int, arm: str, supports: frozenset[str] = frozenset()) -> tuple[Nearest, Nearest]:
        """The closest approach of carried tool ``name`` (``body``) to the scene and the other arms, and (apart) to
        the ``supports`` it rests on, which it may touch but not enter."""
        best, support, near = FAR, FAR, self._near(body)
        for obstacle, bodies in self.obstacles.items():
            if obstacle == name:
                continue
            for b in bodies:
                if b not in near:
                    continue
                for p in self._points(body, b):
                    found = Nearest(p[8], arm, CARRIED, f"{obstacle!r} (under the carried {name!r})")
                    if obstacle in supports:
                        support = support.closer(found)
                    else:
                        best = best.closer(found)
        for other, parts in self.parts.items():
            for b, _ in parts if other != arm else ():
                if b in near:
                    for p in self._points(body, b):
                        best = best.closer(Nearest(p[8], arm, CARRIED, f"robot {other!r} (under the carried {name!r})"))
        return best, support


class NoPathError(SimulationError):
    """No collision-free path was found for an arm within the planning budget."""


def joint_line(a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """The configurations from ``a`` (excluded) to ``b`` along a straight joint-space line, ``EDGE_STEP`` apart."""
    n = max(1, math.ceil(float(np.abs(b - a).max()) / EDGE_STEP))
    return [a + (b - a) * (k / n) for k in range(1, n + 1)]


def edge_free(a: np.ndarray, b: np.ndarray, free: Callable[[np.ndarray], bool]) -> bool:
    """Whether every configuration of :func:`joint_line` from ``a`` to ``b`` is ``free``: the same answer, checked
    in bisection order (the end, the middle, then the middles of the halves, ...), so that a blocked edge is found
    after a few checks wherever it is blocked."""
    line = joint_line(a, b)
    if not free(line[-1]):
        return False
    spans = collections.deque([(-1, len(line) - 1)])  # between two checked configurations (-1: ``a``)
    while spans:
        lo, hi = spans.popleft()
        if hi - lo > 1:
            mid = (lo + hi) // 2
            if not free(line[mid]):
                return False
            spans += [(lo, mid), (mid, hi)]
    return True


def rrt_connect(
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    free: Callable[[np.ndarray], bool],
    rng: np.random.Generator,
) -> list[np.ndarray] | None:
    """A collision-free joint path from ``start`` to ``goal`` (both included), or None within the budget.

    Two trees grow toward random configurations and toward each other (Kuffner and LaValle's RRT-Connect); every
    edge is checked at ``EDGE_STEP``; the path found is then shortened by random shortcuts.
    """
    if edge_free(start, goal, free):
        return [start, goal]
    trees = [([start], [-1]), ([goal], [-1])]

    def extend(tree: tuple[list, list], target: np.ndarray) -> tuple[int, bool]:
        """Step from the nearest node toward ``target``; the new node's index (or -1) and whether it got there."""
        nodes, parents = tree
        i = int(np.argmin([float(np.abs(n - target).max()) for n in nodes]))
        delta = target - nodes[i]
        far = float(np.abs(delta).max())
        reached = far <= RRT_STEP
        q = target if reached else nodes[i] + delta * (RRT_STEP / far)
        if not edge_free(nodes[i], q, free):
            return -1, False
        nodes.append(q)
        parents.append(i)
        return len(nodes) - 1, reached

    def branch(tree: tuple[list, list], i: int) -> list[np.ndarray]:
        nodes, parents = tree
        out = []
        while i >= 0:
            out.append(nodes[i])
            i = parents[i]
        return out

    for k in range(RRT_BUDGET):
        grow, other = trees[k % 2], trees[1 - k % 2]
        i, _ = extend(grow, rng.uniform(lower, upper))
        if i < 0:
            continue
        while True:  # connect: the other tree steps toward the new node until it is reached or blocked
            j, reached = extend(other, grow[0][i])
            if j < 0:
                break
            if reached:
                a, b = branch(grow, i), branch(other, j)
                path = a[::-1] + b[1:] if grow is trees[0] else b[::-1] + a[1:]
                return _shortcut(path, free, rng)
    return None


def _shortcut(path: list[np.ndarray], free: Callable[[np.ndarray], bool], rng: np.random.Generator) -> list:
    for _ in range(SHORTCUTS):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i > 1 and edge_free(path[i], path[j], free):
            path = path[: i + 1] + path[j:]
    return path
