"""Online collision avoidance: the QP keeps a link off an obstacle its reference runs into."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import yaml

from contactplan.control.qp import OnlinePoseOptimizer, PointTarget, Reference
from contactplan.emulator.world import RobotBody, build_environment
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.spec.environment import EnvironmentSpec
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import AvoidanceSpec, ControllerSpec

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "atlas" / "atlas.urdf"
HAND = "r_hand"


def _robot() -> tuple[RobotModel, RobotSpec, np.ndarray]:
    spec = RobotSpec.model_validate(yaml.safe_load((URDF.parent / "robot.yaml").read_text()))
    robot = RobotModel(URDF, spec)
    q = robot.neutral()
    q[2] = 0.86  # standing, feet on the ground
    for side in ("l", "r"):
        for joint, value in (("hpy", -0.3), ("kny", 0.6), ("aky", -0.3)):
            q[7 + robot.joint_index(f"{side}_leg_{joint}")] = value
    robot.update(q)
    q[2] -= min(robot.position(spec.feet[f].sole)[2] for f in spec.feet)
    robot.update(q)
    return robot, spec, q


def _world(hand: np.ndarray, obstacle: bool) -> EnvironmentSpec:
    """A 4 cm panel 20 cm in front of the hand mount, across its way forward."""
    return EnvironmentSpec.model_validate({
        "name": "wall", "ground": {"height": 0.0},
        "bodies": [{"name": "panel", "shape": "box", "size": [0.04, 0.4, 0.4],
                    "position": [hand[0] + 0.2, hand[1], hand[2]], "obstacle": obstacle}]})


def _reach(avoid: AvoidanceSpec | None, obstacle: bool = True, ticks: int = 1500
           ) -> tuple[RobotModel, np.ndarray, EnvironmentSpec]:
    """Drive the hand 20 cm forward, into the panel (feet held), with the QP alone; returns
    its final q."""
    robot, spec, q0 = _robot()
    mount = spec.hands[HAND]
    start = robot.position(mount)
    world = _world(start, obstacle)
    soles = {spec.feet[f].sole for f in spec.feet}
    points = {s: PointTarget(robot.position(s), rotation=robot.rotation(s),
                             gains="foot_position") for s in soles}
    points[mount] = PointTarget(start + np.array([0.2, 0.0, 0.0]))
    reference = Reference(q0[7:].copy(), np.zeros(len(q0) - 7), q0[:3].copy(), np.zeros(3),
                          robot.com(), np.zeros(3), robot.rotation(spec.torso_link), points,
                          np.zeros(len(q0) - 7))
    qp = OnlinePoseOptimizer(robot, ControllerSpec(avoid_collisions=avoid),
                             Environment.from_spec(world))
    qp.reset(q0)
    for _ in range(ticks):
        qp.step(reference, qp.q[:3].copy(), qp.q[3:7].copy(), np.zeros(3), np.zeros(3), soles)
    return robot, qp.q.copy(), world


def _hand_clearance(robot: RobotModel, q: np.ndarray, world: EnvironmentSpec) -> float:
    """PyBullet's distance between the URDF's hand box and the panel (not our spheres)."""
    cid = p.connect(p.DIRECT)
    try:
        bodies = build_environment(cid, world)
        body = RobotBody.load(cid, robot.urdf_path)
        body.place(q)
        panel = next(b for b, name in bodies.items() if name == "panel")
        hand = next(j for j in range(p.getNumJoints(body.body, physicsClientId=cid))
                    if p.getJointInfo(body.body, j, physicsClientId=cid)[12].decode() == HAND)
        points = p.getClosestPoints(body.body, panel, 1.0, linkIndexA=hand,
                                    physicsClientId=cid)
        return min(pt[8] for pt in points)
    finally:
        p.disconnect(cid)


def test_the_hand_stops_short_of_an_obstacle_it_is_driven_into() -> None:
    avoid = AvoidanceSpec(margin=0.03)
    robot, q, world = _reach(avoid)
    kept = _hand_clearance(robot, q, world)
    assert kept > 0.0  # off the panel, by PyBullet's own geometry
    # without avoidance the same reference puts the hand through it
    robot, q, world = _reach(None)
    assert _hand_clearance(robot, q, world) < -0.02
    # and a body not marked as an obstacle is touchable: it is not avoided by default
    robot, q, world = _reach(avoid, obstacle=False)
    assert _hand_clearance(robot, q, world) < -0.02
