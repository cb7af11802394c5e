"""The feed-forward's force bounds on the way from one pose to the next.

A contact both poses hold carries, during the transition, what the body needs where it is,
not yet what the next pose asks of it. The equilibrium of the returned forces is checked
with pinocchio (generalized gravity against the sum of J^T f), not read from the solver.
"""

from __future__ import annotations

import json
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
DATA = Path(__file__).resolve().parent / "data"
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


def _foot_totals(robot: RobotModel, statics: StaticTorques) -> dict[str, np.ndarray]:
    assert robot.spec is not None
    return {name: sum((statics.forces[c] for c in foot.corners), np.zeros(3))
            for name, foot in robot.spec.feet.items()}


def test_the_next_poses_floor_does_not_bind_on_the_way(robot: RobotModel) -> None:
    statics = StaticTorques(robot, dt=0.001)
    q = _leaning(robot)
    here, there = _feet(robot, 0.0), _feet(robot, 190.0)  # the next pose loads every corner
    # the next pose's floors where the body is not yet there: no balanced normal forces
    # meet them, and they give way (the right foot carries what the lean leaves it) instead
    # of the distribution squeezing the feet with friction to meet them
    assert statics.solve(q, list(there.values())) is not None
    assert _base_residual(q, statics.forces) < 1.0
    totals = _foot_totals(robot, statics)
    assert totals["r_foot"][2] < 4 * 190.0
    assert max(float(np.linalg.norm(t[:2])) for t in totals.values()) < 5.0
    assert _tangential(statics) < 0.05 * robot.mass * 9.81
    # the looser floor of the two: normal forces balance the body, nothing squeezes
    kept = [looser_floor(here[n], there[n]) for n in there]
    assert statics.solve(q, kept) is not None
    assert _tangential(statics) < 5.0
    assert _base_residual(q, statics.forces) < 1.0
    assert robot.spec is not None
    right = sum(float(statics.forces[c][2]) for c in robot.spec.feet["r_foot"].corners)
    assert right < 4 * 190.0  # the right foot carries what the lean leaves it


def test_floors_the_real_body_cannot_meet_do_not_squeeze_the_feet(robot: RobotModel) -> None:
    """The configuration the car egress's controller model had as the body rose from its
    crouch beside the roof rail (its centre of mass over the outer sole): the plan's
    180 N-per-corner floors cannot hold there. With hard floors the distribution balanced
    the moments with a 576 N squeeze between the feet along the ground, and the commanded
    torques drove the inner foot forward off its load; the floors must give way instead."""
    record = json.loads((DATA / "crouched_beside_rail.json").read_text())
    assert record["joint_names"] == robot.joint_names
    q = np.concatenate([record["base_position"], record["base_orientation_xyzw"],
                        record["joints"]])
    statics = StaticTorques(robot, dt=0.001)
    assert statics.solve(q, list(_feet(robot, 180.0).values())) is not None
    assert _base_residual(q, statics.forces) < 1.0
    totals = _foot_totals(robot, statics)
    weight = robot.mass * 9.81
    # the inner (left) foot carries what the lean leaves it, under its floors
    assert totals["l_foot"][2] < 4 * 180.0 - 100.0
    assert totals["r_foot"][2] > 0.7 * weight
    for total in totals.values():  # no squeeze between the feet
        assert float(np.linalg.norm(total[:2])) < 0.06 * weight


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
