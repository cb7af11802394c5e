"""The robot as the planner and controller see it: a PlaCo/pinocchio floating-base model.

Configurations follow pinocchio's free-flyer convention, q = [x, y, z, qx, qy, qz, qw,
joints in model order]; velocities are [base linear, base angular (base frame), joints].
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import placo

from contactplan.spec.robot import RobotSpec

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class ServoGains:
    """Per-joint servo gains (model joint order)."""

    kp: np.ndarray
    kd: np.ndarray
    kf: np.ndarray


class RobotModel:
    """Kinematics and statics of one robot, loaded from its URDF through PlaCo."""

    def __init__(self, urdf_path: str | Path, spec: RobotSpec | None = None) -> None:
        self.urdf_path = Path(urdf_path)
        self.spec = spec
        # collisions are loaded separately (collision_geometry): PlaCo's loader would also run a
        # self-collision report on every load
        self.wrapper = placo.RobotWrapper(str(self.urdf_path), placo.Flags.ignore_collisions)
        self.model: pin.Model = self.wrapper.model
        self.data: pin.Data = self.model.createData()
        self.joint_names: list[str] = list(self.wrapper.joint_names())
        self.nq = self.model.nq
        self.nv = self.model.nv
        self.nj = self.nv - 6
        self.q_min = self.model.lowerPositionLimit[7:].copy()
        self.q_max = self.model.upperPositionLimit[7:].copy()
        self.effort = self.model.effortLimit[6:].copy()
        self.velocity_limit = self.model.velocityLimit[6:].copy()
        self.mass = float(sum(inertia.mass for inertia in self.model.inertias))
        self._frame_ids: dict[str, int] = {}
        self.q = self.neutral()
        self.update(self.q)

    # --- configuration -----------------------------------------------------------------

    def neutral(self) -> np.ndarray:
        q = pin.neutral(self.model)
        return np.asarray(q, dtype=float)

    def configuration(self, base_xyz: np.ndarray, base_quat_xyzw: np.ndarray,
                      joints: dict[str, float] | np.ndarray | None = None) -> np.ndarray:
        """Build q from a base pose and joint values (dict by name, or an array)."""
        q = self.neutral()
        q[:3] = base_xyz
        q[3:7] = np.asarray(base_quat_xyzw) / np.linalg.norm(base_quat_xyzw)
        if isinstance(joints, dict):
            for name, value in joints.items():
                q[7 + self.joint_index(name)] = value
        elif joints is not None:
            q[7:] = joints
        return q

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    def frame_id(self, name: str) -> int:
        if name not in self._frame_ids:
            if not self.model.existFrame(name):
                raise KeyError(f"no frame '{name}' in {self.urdf_path.name}")
            self._frame_ids[name] = self.model.getFrameId(name)
        return self._frame_ids[name]

    def update(self, q: np.ndarray) -> None:
        """Compute kinematics, Jacobians and the CoM at q (call before the queries below)."""
        self.q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, self.q)
        pin.updateFramePlacements(self.model, self.data)
        pin.centerOfMass(self.model, self.data, self.q, False)

    # --- queries at the last `update` -----------------------------------------------

    def placement(self, frame: str) -> pin.SE3:
        return self.data.oMf[self.frame_id(frame)]

    def position(self, frame: str) -> np.ndarray:
        return self.data.oMf[self.frame_id(frame)].translation.copy()

    def rotation(self, frame: str) -> np.ndarray:
        return self.data.oMf[self.frame_id(frame)].rotation.copy()

    def jacobian(self, frame: str) -> np.ndarray:
        """6 x nv Jacobian of a frame, world-aligned at the frame origin (linear; angular)."""
        return pin.getFrameJacobian(self.model, self.data, self.frame_id(frame), LWA)

    def com(self) -> np.ndarray:
        return self.data.com[0].copy()

    def com_jacobian(self) -> np.ndarray:
        return pin.jacobianCenterOfMass(self.model, self.data, self.q, False)

    def gravity(self, q: np.ndarray | None = None) -> np.ndarray:
        """Generalized gravity g(q): with contacts, static equilibrium is g = B tau + sum J^T f."""
        return np.asarray(pin.computeGeneralizedGravity(self.model, self.data,
                                                        self.q if q is None else q))

    def integrate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.asarray(pin.integrate(self.model, q, v))

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        return np.asarray(pin.difference(self.model, q0, q1))

    # --- spec-derived data -------------------------------------------------------------

    def servo_gains(self) -> ServoGains:
        """Gains of the robot file's first matching servo group, per joint."""
        if self.spec is None:
            raise ValueError("servo gains need the robot spec")
        kp, kd, kf = (np.zeros(self.nj) for _ in range(3))
        for j, name in enumerate(self.joint_names):
            group = next(g for g in self.spec.servo if re.fullmatch(g.joints, name))
            kp[j], kd[j], kf[j] = group.kp, group.kd, group.kf
        return ServoGains(kp, kd, kf)

    def frame_of(self, point: str) -> str:
        """URDF frame of a robot point, hand or foot (foot: its sole)."""
        assert self.spec is not None
        if point in self.spec.points:
            return self.spec.points[point]
        if point in self.spec.hands:
            return self.spec.hands[point]
        if point in self.spec.feet:
            return self.spec.feet[point].sole
        return point

    def collision_geometry(self) -> pin.GeometryModel:
        """The URDF's collision primitives (pinocchio geometry model)."""
        return pin.buildGeomFromUrdf(self.model, str(self.urdf_path), pin.GeometryType.COLLISION)

    def link_of(self, frame: str) -> str:
        """The moving link a frame is welded to (what a physics engine reports contacts on)."""
        joint = self.parent_joint(frame)
        for candidate in self.model.frames:
            if candidate.type == pin.FrameType.BODY and candidate.parentJoint == joint:
                return str(candidate.name)
        return frame

    def parent_joint(self, frame: str) -> int:
        return int(self.model.frames[self.frame_id(frame)].parentJoint)


def quat_from_rpy(rpy: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """[qx, qy, qz, qw] of a roll-pitch-yaw rotation."""
    rotation = pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float))
    return np.asarray(pin.Quaternion(rotation).coeffs())


def rotation_from_quat(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_xyzw
    return np.asarray(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix())
