"""The feed-forward's force bounds on the way from one pose to the next.

A contact both poses hold carries, during the transition, what the body needs where it is,
not yet what the next pose asks of it. The equilibrium of the returned forces is checked
with pinocchio (generalized gravity against the sum of J^T f), not read from the solver.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from contactplan.control.reference import PlannedContact, looser_floor
from contactplan.control.static_torques import StaticTorques
from contactplan.model.robot import RobotModel
from contactplan.spec.robot import RobotSpec

URDF = Path(__file__).resolve().parents[1] / "robots" / "atlas" / "atlas.urdf"
UP = [0.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    spec = RobotSpec.model_validate(yaml.safe_load((URDF.parent / "robot.yaml").read_text()))
    return RobotModel(URDF, spec)


def _feet(robot: RobotModel, force_min: float) -> dict[str, PlannedContact]:
    assert robot.spec is not None
    contacts = {}
    for name, foot in robot.spec.feet.items():
        points = [{"contact": name, "frame": corner, "normal": UP,
                   "tangents": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "mu": 0.8,
                   "force_min": force_min, "force_max": 3000.0} for corner in foot.corners]
        contacts[name] = PlannedContact(name, "planar", foot.sole, np.array(UP), points)
    return contacts


def _leaning(robot: RobotModel) -> np.ndarray:
    """Standing wide (the soles 0.78 m apart), the torso rolled over the left foot: the right
    foot carries well under the 760 N the next pose's floors would ask of it."""
    q = robot.neutral()
    q[2] = 0.9
    q[7 + robot.joint_names.index("back_bkx")] = -0.5
    q[7 + robot.joint_names.index("l_leg_hpx")] = 0.3
    q[7 + robot.joint_names.index("r_leg_hpx")] = -0.3
    return q


def _tangential(statics: StaticTorques) -> float:
    return max(float(np.linalg.norm(f[:2])) for f in statics.forces.values())


def _base_residual(q: np.ndarray, forces: dict[str, np.ndarray]) -> float:
    model = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    residual = pin.computeGeneralizedGravity(model, data, q)
    for frame, f in forces.items():
        jac = pin.getFrameJacobian(model, data, model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
        residual = residual - jac[:3].T @ f
    return float(np.max(np.abs(residual[:6])))


def test_the_next_poses_floor_does_not_bind_on_the_way(robot: RobotModel) -> None:
    statics = StaticTorques(robot, dt=0.001)
    q = _leaning(robot)
    here, there = _feet(robot, 0.0), _feet(robot, 190.0)  # the next pose loads every corner
    # the next pose's floors where the body is not yet there: no balanced normal forces
    # exist, and the distribution squeezes the feet with friction instead
    assert statics.solve(q, list(there.values())) is not None
    assert _tangential(statics) > 100.0
    # the looser floor of the two: normal forces balance the body, nothing squeezes
    kept = [looser_floor(here[n], there[n]) for n in there]
    assert statics.solve(q, kept) is not None
    assert _tangential(statics) < 5.0
    assert _base_residual(q, statics.forces) < 1.0
    assert robot.spec is not None
    right = sum(float(statics.forces[c][2]) for c in robot.spec.feet["r_foot"].corners)
    assert right < 4 * 190.0  # the right foot carries what the lean leaves it


def test_the_looser_floor_keeps_the_next_poses_other_bounds(robot: RobotModel) -> None:
    here, there = _feet(robot, 50.0), _feet(robot, 190.0)
    for point in there["l_foot"].points:
        point["force_max"] = 900.0
    kept = looser_floor(here["l_foot"], there["l_foot"])
    assert [p["force_min"] for p in kept.points] == [50.0] * 4
    assert [p["force_max"] for p in kept.points] == [900.0] * 4
    assert kept.frame == there["l_foot"].frame
    assert [p["force_min"] for p in there["l_foot"].points] == [190.0] * 4  # not modified
    # a lower floor in the next pose is the one that holds
    assert [p["force_min"] for p in looser_floor(there["l_foot"], here["l_foot"]).points] \
        == [50.0] * 4
