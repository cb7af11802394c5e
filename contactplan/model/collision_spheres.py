"""Robot collision geometry as spheres, for smooth signed-distance costs against the scene.

Each primitive of the URDF's collision model (box, cylinder, capsule, sphere) is covered by
spheres; a sphere's centre moves with its joint, so its position and Jacobian are cheap and
its distance to an environment primitive is smooth, which a Gauss-Newton cost needs.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from contactplan.model.robot import LWA, RobotModel


@dataclass
class SphereSet:
    """Spheres fixed to robot joints: joint index, centre in the joint frame, radius."""

    joint: np.ndarray  # (N,) int
    center: np.ndarray  # (N, 3) in the parent joint frame
    radius: np.ndarray  # (N,)
    link: list[str]  # URDF link (geometry owner) of each sphere
    joints: list[int] = field(init=False, repr=False)  # the distinct joints carrying spheres
    joint_group: np.ndarray = field(init=False, repr=False)  # (N,) index into `joints`
    joint_array: np.ndarray = field(init=False, repr=False)  # `joints` as an array

    def __post_init__(self) -> None:
        distinct, inverse = np.unique(np.asarray(self.joint, dtype=int), return_inverse=True)
        self.joints = [int(j) for j in distinct]
        self.joint_group = inverse.reshape(-1)
        self.joint_array = np.asarray(self.joints)


def joint_placements(robot: RobotModel, spheres: SphereSet) -> np.ndarray:
    """(J, 4, 4) world placements of the joints carrying spheres (`spheres.joints` order), at
    the robot's last `update`: the matrices pinocchio holds, one accessor call per joint
    (`oMi.tolist()` hands out the placements without an indexing call each)."""
    placements = robot.data.oMi.tolist()
    return np.array([placements[j].homogeneous for j in spheres.joints])


MAX_BOX_SPHERE_RADIUS = 0.08  # m: bounds what a box's edges stick out of its spheres


def _cover_box(half: np.ndarray) -> tuple[np.ndarray, float]:
    """Centres and radius of spheres covering a box from the inside.

    Spheres of radius r inset by r from the faces leave an edge uncovered by r (sqrt(2) - 1)
    and a corner by r (sqrt(3) - 1): with r = half the smallest side, a 0.4 m wide torso box
    would hide 8 cm of its top edges from the collision cost (enough to plan a torso into a
    roof tube). So r is capped, and only the spheres touching the box's surface are kept (the
    inner ones can never be the nearest to an obstacle outside).
    """
    radius = float(min(min(half), MAX_BOX_SPHERE_RADIUS))
    axes = []
    for h in half:
        count = max(1, int(np.ceil((h - radius) * 2 / radius)) + 1) if h > radius else 1
        axes.append(np.linspace(-(h - radius), h - radius, count) if count > 1 else [0.0])
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    inset = np.asarray(half, dtype=float) - radius
    on_shell = np.any(np.abs(np.abs(grid) - inset) < 1e-9, axis=1)
    return grid[on_shell], radius


def _cover_segment(half_length: float, radius: float) -> np.ndarray:
    count = max(1, int(np.ceil(2 * half_length / radius)) + 1)
    z = np.linspace(-half_length, half_length, count)
    return np.column_stack([np.zeros(count), np.zeros(count), z])


def robot_spheres(robot: RobotModel) -> SphereSet:
    """Spheres covering every collision primitive of the robot's URDF."""
    joints: list[int] = []
    centers: list[np.ndarray] = []
    radii: list[float] = []
    links: list[str] = []
    for geom in robot.collision_geometry().geometryObjects:
        shape = geom.geometry
        kind = type(shape).__name__
        if kind == "Sphere":
            local, radius = np.zeros((1, 3)), float(shape.radius)
        elif kind == "Box":
            local, radius = _cover_box(np.asarray(shape.halfSide))
        elif kind in ("Cylinder", "Capsule"):
            radius = float(shape.radius)
            half = float(shape.halfLength)
            local = _cover_segment(half if kind == "Capsule" else max(half - radius / 2, 0), radius)
        else:
            continue
        placement: pin.SE3 = geom.placement
        world = (placement.rotation @ local.T).T + placement.translation
        owner = robot.model.frames[geom.parentFrame].name
        for c in world:
            joints.append(int(geom.parentJoint))
            centers.append(c)
            radii.append(radius)
            links.append(owner)
    return SphereSet(np.array(joints, dtype=int), np.array(centers), np.array(radii), links)


def sphere_positions(robot: RobotModel, spheres: SphereSet,
                     placements: np.ndarray | None = None) -> np.ndarray:
    """World centres of the spheres at the robot's last `update` (`placements`: the
    `joint_placements` at it, when the caller has them).

    One batched matrix-vector product over all spheres. The rotations are stacked
    column-major, as pinocchio hands them out one by one, so numpy makes the same BLAS call
    per sphere as ``rotation @ centre`` did and the centres are bit-for-bit the same
    (`sphere_positions_reference` is that per-sphere loop, kept for the tests).
    """
    joints, inverse = spheres.joints, spheres.joint_group
    # one accessor call per joint (`homogeneous` holds the rotation and translation as they
    # are) instead of two, and two copies for all joints instead of two per joint
    if placements is None:
        placements = joint_placements(robot, spheres)
    rotations = np.empty((len(joints), 3, 3)).transpose(0, 2, 1)  # column-major 3 x 3 blocks
    rotations[...] = placements[:, :3, :3]
    translations = placements[:, :3, 3]
    per_sphere = np.empty((len(inverse), 3, 3)).transpose(0, 2, 1)
    per_sphere[...] = rotations[inverse]
    return np.matmul(per_sphere, spheres.center[:, :, None])[:, :, 0] + translations[inverse]


def sphere_positions_reference(robot: RobotModel, spheres: SphereSet) -> np.ndarray:
    """The per-sphere loop that `sphere_positions` replaces (slow; the tests' oracle)."""
    out = np.empty((len(spheres.radius), 3))
    for k, (j, c) in enumerate(zip(spheres.joint, spheres.center, strict=True)):
        m = robot.data.oMi[int(j)]
        out[k] = m.rotation @ c + m.translation
    return out


def sphere_jacobians(robot: RobotModel, spheres: SphereSet, positions: np.ndarray,
                     rows: np.ndarray | None = None, placements: np.ndarray | None = None
                     ) -> np.ndarray:
    """(N, 3, nv) translation Jacobians of the sphere centres (only `rows` if given;
    `placements`: the `joint_placements` at the last `update`, when the caller has them).

    J = J_lin - [r]x J_ang per sphere (r from its joint origin), with one joint Jacobian per
    distinct joint and one batched product; the same BLAS product per sphere as the loop in
    `sphere_jacobians_reference`, so the same numbers.
    """
    index = np.arange(len(spheres.radius)) if rows is None else np.asarray(rows, dtype=np.intp)
    if not len(index):
        return np.empty((0, 3, robot.nv))
    # np.unique(spheres.joint[index], return_inverse=True) from the precomputed groups
    # (`spheres.joints` is sorted): the same joints, in the same order, without a sort
    groups = spheres.joint_group[index]
    present = np.zeros(len(spheres.joints), dtype=bool)
    present[groups] = True
    joints = spheres.joint_array[present]
    group = (np.cumsum(present) - 1)[groups]
    model, data = robot.model, robot.data
    jacobians = np.array([pin.getJointJacobian(model, data, j, LWA) for j in joints.tolist()])
    if placements is None:
        placements = joint_placements(robot, spheres)
    origins = placements[present, :3, 3]  # the joints' translations, as pinocchio holds them
    r = positions[index] - origins[group]
    skew = np.zeros((len(index), 3, 3))  # pin.skew, entry by entry
    skew[:, 0, 1], skew[:, 0, 2] = -r[:, 2], r[:, 1]
    skew[:, 1, 0], skew[:, 1, 2] = r[:, 2], -r[:, 0]
    skew[:, 2, 0], skew[:, 2, 1] = -r[:, 1], r[:, 0]
    per_sphere = jacobians[group]
    return per_sphere[:, :3] - np.matmul(skew, per_sphere[:, 3:])


def sphere_jacobians_reference(robot: RobotModel, spheres: SphereSet, positions: np.ndarray,
                               rows: np.ndarray | None = None) -> np.ndarray:
    """The per-sphere loop that `sphere_jacobians` replaces (the tests' oracle)."""
    index = np.arange(len(spheres.radius)) if rows is None else rows
    out = np.empty((len(index), 3, robot.nv))
    cache: dict[int, np.ndarray] = {}
    for n, k in enumerate(index):
        j = int(spheres.joint[k])
        if j not in cache:
            cache[j] = pin.getJointJacobian(robot.model, robot.data, j, LWA)
        jac = cache[j]
        r = positions[k] - robot.data.oMi[j].translation
        out[n] = jac[:3] - pin.skew(r) @ jac[3:]
    return out


def spheres_near_frame(robot: RobotModel, spheres: SphereSet, frame: str, reach: float
                       ) -> np.ndarray:
    """Which spheres come within `reach` of `frame` (surface to frame origin), at the neutral
    configuration: the part of the body around a point contact that may touch its surface.

    On the contact's own link the answer holds in every configuration; on a neighbouring
    link it is the neutral pose's, which is what a mask fixed for a whole solve needs.
    """
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.neutral())
    origin = data.oMf[model.getFrameId(frame)].translation
    centres = np.array([data.oMi[int(j)].act(c) for j, c in
                        zip(spheres.joint, spheres.center, strict=True)])
    return np.linalg.norm(centres - origin, axis=1) - spheres.radius < reach


POINT_CONTACT_REACH = 0.06  # m around a point contact where its link may touch the surface


def touching_bodies(robot: RobotModel, spheres: SphereSet,
                    contacts: Iterable[tuple[str, str, str]],
                    cache: dict[str, np.ndarray] | None = None) -> list[set[str]]:
    """Per sphere, the environment bodies it may touch, at any depth: those of the contacts
    (frame, kind "point" or "planar", body) made by its own joint's link or a neighbour's.

    For a point contact only the spheres around the point may (within POINT_CONTACT_REACH
    of it): a chest resting on a bar may touch it, the torso's edges a hand's width away
    may not sink into it (`resting_bodies` says which they may touch without sinking).
    A planar contact's whole link (the foot) may touch its surface. `cache` keeps the
    spheres-near-frame masks between calls.
    """
    return _contact_bodies(robot, spheres, contacts, cache)[0]


def resting_bodies(robot: RobotModel, spheres: SphereSet,
                   contacts: Iterable[tuple[str, str, str]],
                   cache: dict[str, np.ndarray] | None = None) -> list[set[str]]:
    """Per sphere, the bodies of its link's point contacts that it may touch but not sink
    into (the rest of a torso leaning on a bar): no collision margin, no penetration."""
    return _contact_bodies(robot, spheres, contacts, cache)[1]


def _contact_bodies(robot: RobotModel, spheres: SphereSet,
                    contacts: Iterable[tuple[str, str, str]],
                    cache: dict[str, np.ndarray] | None) -> tuple[list[set[str]], list[set[str]]]:
    model = robot.model
    cache = {} if cache is None else cache
    touching: list[set[str]] = [set() for _ in spheres.joint]
    resting: list[set[str]] = [set() for _ in spheres.joint]
    for frame, kind, body in contacts:
        joint = robot.parent_joint(frame)
        near = {joint, int(model.parents[joint])} | {
            i for i in range(model.njoints) if model.parents[i] == joint
        }
        around = None
        if kind == "point":
            if frame not in cache:
                cache[frame] = spheres_near_frame(robot, spheres, frame, POINT_CONTACT_REACH)
            around = cache[frame]
        for k, j in enumerate(spheres.joint):
            if int(j) in near:
                (touching if around is None or around[k] else resting)[k].add(body)
    return touching, [r - t for r, t in zip(resting, touching, strict=True)]
