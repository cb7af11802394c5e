"""What the editor page shows about a pose: contact errors, equilibrium, joint-limit margins.

Every number is computed from the pose alone with the planner's own checks (forward
kinematics contact errors, the min torque-ratio force LP over the phase's friction boxes),
so what the page says is what the planner would judge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactplan.model.robot import RobotModel
from contactplan.plan.forces import BORDERLINE_SHARE, min_torque_ratio
from contactplan.plan.posture import contact_errors
from contactplan.plan.problem import ContactTarget
from contactplan.plan.statics import force_boxes, statics_matrices


@dataclass(frozen=True)
class ContactReport:
    """One contact's distance to its target (or its surface plane) [m]."""

    name: str
    surface: str
    error: float


@dataclass(frozen=True)
class PoseReport:
    """The editor's verdict on one pose."""

    contacts: list[ContactReport]
    balanced: bool  # some force distribution within the boxes balances the base
    residual: float  # base wrench no distribution can supply [N, N m], L1
    torque_ratio: float  # worst |tau_j| / effort_j of the best distribution
    worst_joint: str  # the joint that sets torque_ratio
    joint_margins: list[tuple[str, float]]  # (joint, distance to its nearer limit [rad]), asc.

    @property
    def worst_contact_error(self) -> float:
        return max((c.error for c in self.contacts), default=0.0)

    @property
    def torque_margin(self) -> float:
        """1 - torque ratio: the share of the worst joint's effort still unused."""
        return 1.0 - self.torque_ratio

    @property
    def min_joint_margin(self) -> float:
        return self.joint_margins[0][1] if self.joint_margins else float("inf")


def joint_margins(robot: RobotModel, q: np.ndarray) -> list[tuple[str, float]]:
    """Distance of every joint to its nearer limit, smallest first (negative: beyond it)."""
    joints = q[7:]
    margin = np.minimum(joints - robot.q_min, robot.q_max - joints)
    order = np.argsort(margin, kind="stable")
    return [(robot.joint_names[j], float(margin[j])) for j in order]


def pose_report(robot: RobotModel, contacts: list[ContactTarget], q: np.ndarray,
                equilibrium_tolerance: float) -> PoseReport:
    """Contact errors, static equilibrium and joint-limit margins of q."""
    statics = statics_matrices(robot, q, contacts)
    solution = min_torque_ratio(statics.base_map, statics.base_gravity, statics.joint_map,
                                statics.joint_gravity, robot.effort, force_boxes(contacts),
                                equilibrium_slack=BORDERLINE_SHARE * equilibrium_tolerance)
    robot.update(q)
    errors = contact_errors(robot, contacts)
    reports = [ContactReport(c.name, c.surface.name, e)
               for c, e in zip(contacts, errors, strict=True)]
    torques = np.abs(np.nan_to_num(solution.torques, nan=np.inf)) / robot.effort
    worst = robot.joint_names[int(np.argmax(torques))] if len(torques) else ""
    balanced = solution.ok and solution.residual <= equilibrium_tolerance
    return PoseReport(reports, balanced, float(solution.residual), float(solution.ratio), worst,
                      joint_margins(robot, q))
