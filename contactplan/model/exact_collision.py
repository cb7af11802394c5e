"""Exact signed distances between the robot's collision primitives and the environment's.

The planner's costs use spheres covering the robot (`collision_spheres`): smooth and cheap,
but a box's edges stick out of its spheres by up to 3.3 cm and its corners by up to 5.9 cm,
so a plan that is clear by the spheres can put a torso corner into a roof tube. This module
measures what the spheres approximate: the distance between each URDF collision primitive
and each environment body, negative when they overlap (coal's GJK/EPA, the collision library
pinocchio ships with). It checks plans; it is not a cost (its gradient is not smooth).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from contactplan.model.environment import GROUND, Body, Environment
from contactplan.model.robot import RobotModel

# a pair is measured only when its bounding spheres are closer than this [m]: clearances
# beyond it are reported as "at least this"
REACH = 0.25


@dataclass(frozen=True)
class Clearance:
    """The smallest signed distance found and the pair it belongs to."""

    distance: float  # [m], negative: penetration depth
    link: str | None
    body: str | None

    @property
    def pair(self) -> str | None:
        return None if self.link is None else f"{self.link}/{self.body}"


def _body_shape(body: Body) -> coal.CollisionGeometry:
    if body.shape == "box":
        assert body.size is not None
        return coal.Box(*map(float, body.size))
    if body.shape == "cylinder":
        assert body.radius is not None and body.length is not None
        return coal.Cylinder(float(body.radius), float(body.length))
    assert body.radius is not None
    return coal.Sphere(float(body.radius))


class ExactCollision:
    """Robot primitives against environment bodies, at the robot model's last `update`."""

    def __init__(self, robot: RobotModel, env: Environment) -> None:
        self.robot = robot
        self.geometry = robot.collision_geometry()
        self.geometry_data = pin.GeometryData(self.geometry)
        model = robot.model
        objects = self.geometry.geometryObjects
        self.links = [str(model.frames[g.parentFrame].name) for g in objects]
        self.joints = [int(g.parentJoint) for g in objects]
        self.shapes = [g.geometry for g in objects]
        for shape in self.shapes:
            shape.computeLocalAABB()
        # bounding sphere of each primitive, in its own frame
        self.shape_center = [np.asarray(s.aabb_center, dtype=float) for s in self.shapes]
        self.shape_radius = np.array([float(s.aabb_radius) for s in self.shapes])
        self.env = env
        bodies = list(env.bodies.values())
        self.obstacles = frozenset(b.name for b in bodies if b.obstacle)
        self._targets: dict[str, tuple[coal.CollisionGeometry, coal.Transform3s]] = {
            b.name: (_body_shape(b), coal.Transform3s(b.rotation, b.position)) for b in bodies}
        if env.ground_height is not None:
            self._targets[GROUND] = (coal.Halfspace(np.array([0.0, 0.0, 1.0]),
                                                    float(env.ground_height)),
                                     coal.Transform3s())
        self.columns = list(env.distance_names)  # `Environment.body_distances` columns
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._skips: dict[tuple[tuple[str, str, str], ...], Callable[[int, str], bool]] = {}

    def _candidates(self, reach: float) -> Iterator[tuple[float, int, str]]:
        """(lower bound, primitive, body) of the pairs whose lower bound is within `reach`,
        nearest first. The bound is the exact distance from the centre of the primitive's
        bounding sphere to the body, minus that sphere's radius. Lazy: `clearances` stops at
        the first pair that cannot be nearer than what it has found."""
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.geometry,
                                     self.geometry_data)
        self._placements = self.geometry_data.oMg
        centers = np.array([self._placements[i].act(self.shape_center[i])
                            for i in range(len(self.shapes))])
        distances = self.env.body_distance_matrix(centers)  # body_distances' distances
        bound = distances - self.shape_radius[:, None]
        rows, cols = np.nonzero(bound < reach)
        order = np.argsort(bound[rows, cols], kind="stable")
        rows, cols = rows[order], cols[order]
        columns = self.columns
        for value, i, j in zip(bound[rows, cols].tolist(), rows.tolist(), cols.tolist(),
                               strict=True):
            yield value, i, columns[j]

    def _distance(self, i: int, name: str) -> float:
        placement = self._placements[i]
        shape, transform = self._targets[name]
        return float(coal.distance(self.shapes[i], coal.Transform3s(placement.rotation,
                                                                     placement.translation),
                                   shape, transform, self._request, coal.DistanceResult()))

    def pair_distances(self, skip: Callable[[int, str], bool] | None = None,
                       reach: float = REACH) -> list[tuple[float, str, str]]:
        """(distance, link, body) of every pair within `reach` by bounding spheres, at the
        robot's last `update`; `skip(primitive index, body name)` leaves a pair out."""
        out = []
        for _, i, name in self._candidates(reach):
            if skip is None or not skip(i, name):
                out.append((self._distance(i, name), self.links[i], name))
        return out

    def clearance(self, skip: Callable[[int, str], bool] | None = None,
                  reach: float = REACH) -> Clearance:
        """The smallest signed distance of any pair not skipped (`reach` if none is closer)."""
        return self.clearances(skip, reach)[0]

    def clearances(self, skip: Callable[[int, str], bool] | None = None,
                   reach: float = REACH) -> tuple[Clearance, Clearance]:
        """The smallest signed distance to any body, and to an obstacle (`obstacle: true`:
        a body nothing may touch, like a roof tube), of the pairs not skipped (`reach` where
        none is closer). Pairs are measured nearest bounding spheres first, until the next
        lower bound exceeds both minima."""
        nearest = obstacle = Clearance(reach, None, None)
        for bound, i, name in self._candidates(reach):
            if bound >= max(nearest.distance, obstacle.distance):
                break
            if skip is not None and skip(i, name):
                continue
            distance = self._distance(i, name)
            if distance < nearest.distance:
                nearest = Clearance(distance, self.links[i], name)
            if name in self.obstacles and distance < obstacle.distance:
                obstacle = Clearance(distance, self.links[i], name)
        return nearest, obstacle

    def contact_skip(self, contacts: Iterable[tuple[str, str, str]]
                     ) -> Callable[[int, str], bool]:
        """A `skip` for a pose's contacts (robot frame, kind, environment body): a planar
        contact's link and its neighbours are left out against its body (a sole lies on the
        floor by design, the ankle beside it). Point contacts leave nothing out: the link
        around a chest or a hip touches its body at the contact point, at distance ~0, and
        anything deeper is a real penetration (a torso sinking into a bar)."""
        key = tuple(contacts)
        cached = self._skips.get(key)
        if cached is not None:  # a function of the contacts alone: asked at every check
            return cached
        model = self.robot.model
        allowed: dict[str, set[int]] = {}
        for frame, kind, body in key:
            if kind != "planar":
                continue
            joint = self.robot.parent_joint(frame)
            near = {joint, int(model.parents[joint])} | {
                k for k in range(model.njoints) if model.parents[k] == joint}
            allowed.setdefault(body, set()).update(near)

        def skip(index: int, body: str) -> bool:
            return self.joints[index] in allowed.get(body, ())

        self._skips[key] = skip
        return skip
