"""Robot collision geometry as spheres, for smooth signed-distance costs against the scene.

Each primitive of the URDF's collision model (box, cylinder, capsule, sphere) is covered by
spheres; a sphere's centre moves with its joint, so its position and Jacobian are cheap and
its distance to an environment primitive is smooth, which a Gauss-Newton cost needs.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def _cover_box(half: np.ndarray) -> tuple[np.ndarray, float]:
    """Centres and radius of spheres covering the inner part of a box (radius = half min)."""
    radius = float(min(half))
    axes = []
    for h in half:
        count = max(1, int(np.ceil((h - radius) * 2 / radius)) + 1) if h > radius else 1
        axes.append(np.linspace(-(h - radius), h - radius, count) if count > 1 else [0.0])
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    return grid, radius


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


def sphere_positions(robot: RobotModel, spheres: SphereSet) -> np.ndarray:
    """World centres of the spheres at the robot's last `update`."""
    out = np.empty((len(spheres.radius), 3))
    for k, (j, c) in enumerate(zip(spheres.joint, spheres.center, strict=True)):
        m = robot.data.oMi[int(j)]
        out[k] = m.rotation @ c + m.translation
    return out


def sphere_jacobians(robot: RobotModel, spheres: SphereSet, positions: np.ndarray,
                     rows: np.ndarray | None = None) -> np.ndarray:
    """(N, 3, nv) translation Jacobians of the sphere centres (only `rows` if given)."""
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
