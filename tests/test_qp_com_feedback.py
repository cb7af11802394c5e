"""CoM feedback from the estimate: the body moves against a measured pelvis offset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from contactplan.control.qp import OnlinePoseOptimizer, PointTarget, Reference
from contactplan.model.robot import RobotModel
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import ControllerSpec

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "atlas" / "atlas.urdf"


def _standing(robot: RobotModel) -> np.ndarray:
    q = robot.neutral()
    for side in ("l", "r"):
        for joint, value in (("hpy", -0.3), ("kny", 0.6), ("aky", -0.3)):
            q[7 + robot.joint_index(f"{side}_leg_{joint}")] = value
    return q


def _com_shift(feedback: str, offset: np.ndarray, ticks: int = 200) -> np.ndarray:
    """CoM motion of the QP's model, feet held, when the estimate says the pelvis is
    `offset` away from the model's and the reference is the pose itself."""
    spec = RobotSpec.model_validate(yaml.safe_load((URDF.parent / "robot.yaml").read_text()))
    robot = RobotModel(URDF, spec)
    q0 = _standing(robot)
    robot.update(q0)
    soles = [spec.feet[f].sole for f in spec.feet]
    points = {s: PointTarget(robot.position(s), rotation=robot.rotation(s),
                             gains="foot_position") for s in soles}
    reference = Reference(q0[7:].copy(), np.zeros(len(q0) - 7), q0[:3].copy(), np.zeros(3),
                          robot.com(), np.zeros(3), robot.rotation(spec.torso_link), points,
                          np.zeros(len(q0) - 7))
    qp = OnlinePoseOptimizer(robot, ControllerSpec(com_feedback=feedback))
    qp.reset(q0)
    start = robot.com().copy()
    for _ in range(ticks):
        qp.step(reference, qp.q[:3] + offset, q0[3:7], np.zeros(3), np.zeros(3), set(soles))
    robot.update(qp.q)
    return robot.com() - start


def test_estimated_offset_moves_the_com_back_and_model_mode_ignores_it() -> None:
    offset = np.array([0.03, 0.0, 0.0])  # the estimate: pelvis 3 cm ahead of the model
    with_estimate = _com_shift("estimate", offset)
    model_only = _com_shift("model", offset)
    # the CoM task now sees the CoM 3 cm ahead of its target and pulls the body back
    assert with_estimate[0] < -0.005
    assert abs(model_only[0]) < 0.5 * abs(with_estimate[0])
