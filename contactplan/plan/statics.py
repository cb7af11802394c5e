"""Static equilibrium at a fixed pose: the linear map from contact forces to base wrench and
joint torques, g(q) = B tau + sum_k J_k^T f_k, split into its base rows and joint rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactplan.model.robot import RobotModel
from contactplan.plan.forces import ContactBoxes
from contactplan.plan.problem import ContactTarget


@dataclass
class StaticsMatrices:
    """Rows of g(q) = B tau + J^T f at one pose, over the stacked point forces f (3 m)."""

    base_map: np.ndarray  # (6, 3m): base rows of J^T
    base_gravity: np.ndarray  # (6,): base rows of g(q)
    joint_map: np.ndarray  # (nj, 3m): joint rows of J^T
    joint_gravity: np.ndarray  # (nj,): joint rows of g(q); tau = joint_gravity - joint_map f
    points: np.ndarray  # (m, 3) world positions of the force points
    frames: list[str]


def statics_matrices(robot: RobotModel, q: np.ndarray,
                     contacts: list[ContactTarget]) -> StaticsMatrices:
    """Build the equilibrium rows at q for every force point of the contacts."""
    robot.update(q)
    gravity = robot.gravity(q)
    frames = [f for c in contacts for f in c.force_frames]
    jt = np.zeros((robot.nv, 3 * len(frames)))
    points = np.zeros((len(frames), 3))
    for k, frame in enumerate(frames):
        jt[:, 3 * k : 3 * k + 3] = robot.jacobian(frame)[:3].T
        points[k] = robot.position(frame)
    return StaticsMatrices(jt[:6], gravity[:6], jt[6:], gravity[6:], points, frames)


def force_boxes(contacts: list[ContactTarget]) -> ContactBoxes:
    """The box friction model of every force point, in the order of `statics_matrices`."""
    rows = [(c.surface.normal, c.surface.u_axis, c.surface.v_axis, c.mu, c.force_max,
             c.force_min) for c in contacts for _ in c.force_frames]
    n, t1, t2, mu, f_max, f_min = (np.array(column) for column in zip(*rows, strict=True))
    return ContactBoxes(n, t1, t2, mu, f_max, f_min)
