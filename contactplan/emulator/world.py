"""Build the PyBullet world: static environment primitives and the floating-base robot.

Everything here is placement and bookkeeping done once, before physics runs: loading, the
name <-> index maps (never index assumptions), and the conversion between a URDF link frame
and the inertial frame PyBullet uses for a body's base.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pybullet as p

from contactplan.emulator.geometry import quat_conjugate, quat_matrix, quat_multiply
from contactplan.spec.environment import BodySpec, EnvironmentSpec

GROUND_NAME = "ground"
GROUND_VISUAL_HALF_EXTENT = 25.0  # [m] the ground collides as an infinite plane
ROBOT_FRICTION = 1.0  # Bullet multiplies the two friction coefficients of a contact
ACTUATED_TYPES = (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)

Pose = tuple[np.ndarray, np.ndarray]  # position [x, y, z], quaternion [qx, qy, qz, qw]


def _static_body(
    cid: int,
    collision: int,
    visual: int,
    position: tuple[float, float, float],
    orientation: tuple[float, float, float, float],
    friction: float,
) -> int:
    body = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual,
        basePosition=position,
        baseOrientation=orientation,
        physicsClientId=cid,
    )
    p.changeDynamics(body, -1, lateralFriction=friction, restitution=0.0, physicsClientId=cid)
    return body


def _primitive_shapes(cid: int, body: BodySpec) -> tuple[int, int]:
    """Collision and visual shape of one environment primitive."""
    if body.shape == "box":
        assert body.size is not None
        half = [0.5 * s for s in body.size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=body.color, physicsClientId=cid
        )
    elif body.shape == "cylinder":
        assert body.radius is not None and body.length is not None
        col = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=body.radius, height=body.length, physicsClientId=cid
        )
        vis = p.createVisualShape(
            p.GEOM_CYLINDER,
            radius=body.radius,
            length=body.length,
            rgbaColor=body.color,
            physicsClientId=cid,
        )
    else:
        assert body.radius is not None
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=body.radius, physicsClientId=cid)
        vis = p.createVisualShape(
            p.GEOM_SPHERE, radius=body.radius, rgbaColor=body.color, physicsClientId=cid
        )
    return col, vis


def build_environment(cid: int, env: EnvironmentSpec) -> dict[int, str]:
    """Create every environment body as a static multibody; returns body id -> name."""
    names: dict[int, str] = {}
    if env.ground is not None:
        h = env.ground.height
        col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        # A thin box as the visual: TinyRenderer draws it reliably, the plane collides.
        vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[GROUND_VISUAL_HALF_EXTENT, GROUND_VISUAL_HALF_EXTENT, 0.005],
            visualFramePosition=[0.0, 0.0, -0.005],
            rgbaColor=[0.85, 0.85, 0.8, 1.0],
            physicsClientId=cid,
        )
        names[_static_body(cid, col, vis, (0.0, 0.0, h), (0, 0, 0, 1), env.ground.friction)] = (
            GROUND_NAME
        )
    for body in env.bodies:
        col, vis = _primitive_shapes(cid, body)
        orn = p.getQuaternionFromEuler(body.rpy)
        names[_static_body(cid, col, vis, body.position, orn, body.friction)] = body.name
    return names


def joint_order(urdf: str | Path) -> list[str]:
    """Actuated joint names in pinocchio's model order: the order of `q[7:]` everywhere."""
    import pinocchio as pin  # the reference convention for q is pinocchio's

    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    names: list[str] = []
    for jid in range(2, model.njoints):  # 0: universe, 1: the free flyer
        if model.joints[jid].nq != 1 or model.joints[jid].nv != 1:
            raise ValueError(
                f"{urdf}: joint '{model.names[jid]}' is not a 1-DoF revolute/prismatic joint"
            )
        names.append(str(model.names[jid]))
    return names


@dataclass
class RobotBody:
    """A loaded robot and the name maps every other module works with."""

    cid: int
    body: int
    base_link: str
    joint_names: list[str]  # actuated joints, pinocchio order
    joint_indices: np.ndarray  # PyBullet joint index of each name in `joint_names`
    effort: np.ndarray  # URDF effort limit of each actuated joint [N m or N]
    link_index: dict[str, int]  # URDF link name -> PyBullet link index (-1: base)
    parent_index: dict[int, int]  # PyBullet link index -> parent link index
    fixed_to_parent: dict[int, bool]  # link index -> its parent joint is fixed
    base_inertial: Pose  # base link frame -> base inertial frame (PyBullet's base pose)

    @classmethod
    def load(cls, cid: int, urdf: str | Path) -> RobotBody:
        """Load the URDF with its own inertias, map joints and links by name."""
        urdf = Path(urdf)
        if not urdf.is_file():
            raise FileNotFoundError(f"robot URDF not found: {urdf}")
        order = joint_order(urdf)
        body = p.loadURDF(
            str(urdf),
            useFixedBase=False,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        base_link = p.getBodyInfo(body, physicsClientId=cid)[0].decode()
        link_index = {base_link: -1}
        parent_index: dict[int, int] = {}
        fixed: dict[int, bool] = {-1: False}
        actuated: dict[str, int] = {}
        limits: dict[str, float] = {}
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, j, physicsClientId=cid)
            name, jtype = info[1].decode(), info[2]
            link_index[info[12].decode()] = j  # PyBullet: link index == its parent joint index
            parent_index[j] = info[16]
            fixed[j] = jtype == p.JOINT_FIXED
            if jtype in ACTUATED_TYPES:
                actuated[name] = j
                limits[name] = float(info[10])
            elif jtype != p.JOINT_FIXED:
                raise ValueError(f"{urdf}: joint '{name}' has an unsupported type {jtype}")
        if sorted(actuated) != sorted(order):
            raise ValueError(
                f"{urdf}: actuated joints {sorted(actuated)} differ from the model"
                f" joints {sorted(order)}"
            )
        for name in order:
            if not limits[name] > 0.0:
                raise ValueError(f"{urdf}: joint '{name}' needs a positive <limit effort>")
        dyn = p.getDynamicsInfo(body, -1, physicsClientId=cid)
        return cls(
            cid=cid,
            body=body,
            base_link=base_link,
            joint_names=list(order),
            joint_indices=np.array([actuated[n] for n in order], dtype=int),
            effort=np.array([limits[n] for n in order]),
            link_index=link_index,
            parent_index=parent_index,
            fixed_to_parent=fixed,
            base_inertial=(np.array(dyn[3]), np.array(dyn[4])),
        )

    def configure_dynamics(self, joint_damping: float) -> None:
        """Honest defaults: no artificial link damping, the environment's friction rules."""
        for link in self.link_index.values():
            p.changeDynamics(
                self.body,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                lateralFriction=ROBOT_FRICTION,
                restitution=0.0,
                physicsClientId=self.cid,
            )
        for j in self.joint_indices:
            p.changeDynamics(
                self.body, int(j), jointDamping=joint_damping, physicsClientId=self.cid
            )

    def rigid_group(self, link: str) -> list[int]:
        """`link` and every frame link welded to it by fixed joints (one rigid body)."""
        if link not in self.link_index:
            raise ValueError(f"link '{link}' is not in the robot URDF")
        group = [self.link_index[link]]
        changed = True
        while changed:
            changed = False
            for child, parent in self.parent_index.items():
                if parent in group and self.fixed_to_parent[child] and child not in group:
                    group.append(child)
                    changed = True
        return group

    def rigid_body_names(self) -> dict[int, str]:
        """Link index -> name of the moving link it is welded to (frames fold into bodies)."""
        names = {index: name for name, index in self.link_index.items()}
        out: dict[int, str] = {}
        for index in names:
            root = index
            while root != -1 and self.fixed_to_parent[root]:
                root = self.parent_index[root]
            out[index] = names[root]
        return out

    # -- base frame conversion -------------------------------------------------------------

    def base_link_pose(self) -> Pose:
        """World pose of the base's URDF link frame (PyBullet reports its inertial frame)."""
        com_pos, com_orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        return self.link_pose_from_inertial(com_pos, com_orn)

    def link_pose_from_inertial(self, com_pos: Sequence[float], com_orn: Sequence[float]) -> Pose:
        """Base link frame pose from the base inertial frame pose PyBullet reports."""
        position, orn, _ = self.link_frame_from_inertial(com_pos, com_orn)
        return position, orn

    def link_frame_from_inertial(
        self, com_pos: Sequence[float], com_orn: Sequence[float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`link_pose_from_inertial` plus the link frame's rotation matrix (computed anyway)."""
        offset, _ = self.base_inertial
        orn = quat_multiply(com_orn, self._inertial_conjugate)
        orn /= np.sqrt(orn.dot(orn))  # what np.linalg.norm computes for a vector, minus its checks
        rotation = quat_matrix(orn)
        return np.asarray(com_pos) - rotation @ offset, orn, rotation

    @cached_property
    def _inertial_conjugate(self) -> np.ndarray:
        """Inverse of the base inertial frame's rotation (constant; read every physics step)."""
        return quat_conjugate(self.base_inertial[1])

    def place(self, q: np.ndarray) -> None:
        """Initial placement at a pinocchio configuration, at rest (never during a run)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (7 + len(self.joint_names),):
            raise ValueError(f"q has shape {q.shape}, expected ({7 + len(self.joint_names)},)")
        quat = q[3:7] / np.linalg.norm(q[3:7])
        offset, inertial = self.base_inertial
        pos = q[:3] + quat_matrix(quat) @ offset
        orn = quat_multiply(quat, inertial)
        p.resetBasePositionAndOrientation(
            self.body, pos.tolist(), orn.tolist(), physicsClientId=self.cid
        )
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        for index, value in zip(self.joint_indices, q[7:], strict=True):
            p.resetJointState(self.body, int(index), float(value), 0.0, physicsClientId=self.cid)


# -- placement errors and friction patches (fault injection) ---------------------------------


def move_body(cid: int, body: int, offset: Sequence[float], yaw: float) -> None:
    """Shift a static body by `offset` [m] and turn it by `yaw` [rad] about the world
    vertical through its centre (placement errors are applied after building the world)."""
    position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    turn = p.getQuaternionFromEuler((0.0, 0.0, yaw))
    orientation = quat_multiply(np.asarray(turn), np.asarray(orientation))
    p.resetBasePositionAndOrientation(
        body,
        (np.asarray(position) + np.asarray(offset)).tolist(),
        (orientation / np.linalg.norm(orientation)).tolist(),
        physicsClientId=cid,
    )


PATCH_THICKNESS = 0.002  # [m]; the pad stands half of it (1 mm) proud of the surface


def add_patch(
    cid: int,
    host: int | None,
    ground_height: float,
    top_half_height: float,
    center: Sequence[float],
    size: Sequence[float],
    friction: float,
) -> int:
    """A thin static pad on the top face of `host` (None: the ground), in the host's frame."""
    half = [0.5 * size[0], 0.5 * size[1], 0.5 * PATCH_THICKNESS]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.5, 0.9, 1.0], physicsClientId=cid
    )
    local = np.array([center[0], center[1], top_half_height])
    if host is None:
        position, orientation = local + np.array([0.0, 0.0, ground_height]), (0, 0, 0, 1)
    else:
        host_position, host_orientation = p.getBasePositionAndOrientation(host, physicsClientId=cid)
        position = np.asarray(host_position) + quat_matrix(np.asarray(host_orientation)) @ local
        orientation = host_orientation
    return _static_body(cid, col, vis, tuple(position.tolist()), tuple(orientation), friction)


def clearance(cid: int, robot: int, bodies: Sequence[int], reach: float = 0.05) -> dict[int, float]:
    """Smallest signed distance [m] between the robot and each body (negative: overlap);
    bodies farther than `reach` get +inf."""
    out: dict[int, float] = {}
    for body in bodies:
        points = p.getClosestPoints(robot, body, reach, physicsClientId=cid)
        out[body] = min((float(cp[8]) for cp in points), default=float("inf"))
    return out
