"""A moving target: Eq. 6's PD lags it by v / kp; with the velocity feed-forward it does not."""

from __future__ import annotations

import numpy as np
from atlas_poses import atlas_legs_bent

from contactplan.control.qp import OnlinePoseOptimizer, PointTarget, Reference
from contactplan.spec.task import ControllerSpec

SPEED = 0.1  # m/s, forward
TICKS = 1000  # 1 s at the default 1 kHz


def _lag(feedforward: bool) -> float:
    """How far the QP model's right sole trails a target moving at SPEED after 1 s, the left
    foot a hard support."""
    robot, spec, q0 = atlas_legs_bent(-0.4, 0.8, -0.4)
    left, right = spec.feet["l_foot"].sole, spec.feet["r_foot"].sole
    start = robot.position(right).copy()
    velocity = np.array([SPEED, 0.0, 0.0])
    points = {left: PointTarget(robot.position(left), rotation=robot.rotation(left),
                                gains="foot_position"),
              right: PointTarget(start.copy(), velocity.copy(), robot.rotation(right),
                                 gains="foot_position")}
    reference = Reference(q0[7:].copy(), np.zeros(len(q0) - 7), q0[:3].copy(), np.zeros(3),
                          robot.com(), np.zeros(3), robot.rotation(spec.torso_link), points,
                          np.zeros(len(q0) - 7))
    qp = OnlinePoseOptimizer(robot, ControllerSpec(velocity_feedforward=feedforward))
    qp.reset(q0)
    for k in range(1, TICKS + 1):
        points[right].position = start + velocity * k * qp.dt
        qp.step(reference, qp.q[:3], qp.q[3:7], np.zeros(3), np.zeros(3), {left})
    robot.update(qp.q)
    return float(points[right].position[0] - robot.position(right)[0])


def test_the_paper_law_lags_a_moving_foot_by_speed_over_kp_and_feedforward_removes_it() -> None:
    gains = ControllerSpec().tasks.foot_position
    # Eq. 6 with xdot the previous solution's: xdot = (kp e + kd v) / (1 + kd), so the error
    # obeys de/dt = (v - kp e) / (1 + kd): it rises to v / kp (2.5 cm) with time constant
    # (1 + kd) / kp
    t = TICKS * ControllerSpec().dt
    expected = SPEED / gains.kp * (1.0 - np.exp(-t * gains.kp / (1.0 + gains.kd)))
    lag = _lag(feedforward=False)
    assert abs(lag - expected) < 0.05 * expected, (lag, expected)
    assert abs(_lag(feedforward=True)) < 0.002
