"""Orientation tasks of the online QP: the model's pelvis held to the IMU's or turned to the
plan's, and a swinging sole's orientation traded for its position."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
from atlas_poses import atlas_legs_bent

from contactplan.control.qp import OnlinePoseOptimizer, PointTarget, Reference
from contactplan.control.reference import PlannedPose, ReferenceGenerator, Segment
from contactplan.model.robot import RobotModel, quat_from_rpy
from contactplan.spec.project import load_task
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import ControllerSpec, ControllerTasksSpec, TaskGainSpec


def _robot() -> tuple[RobotModel, RobotSpec, np.ndarray]:
    return atlas_legs_bent(-0.4, 0.8, -0.4)


def _reference(robot: RobotModel, spec: RobotSpec, q0: np.ndarray,
               points: dict[str, PointTarget]) -> Reference:
    return Reference(q0[7:].copy(), np.zeros(len(q0) - 7), q0[:3].copy(), np.zeros(3),
                     robot.com(), np.zeros(3), robot.rotation(spec.torso_link), points,
                     np.zeros(len(q0) - 7))


def _pelvis_roll_after(weight: float, imu_roll: float, ticks: int = 300) -> float:
    """The QP model's pelvis roll after `ticks` with both soles hard and the IMU saying the
    pelvis is rolled by `imu_roll` (the model starts level)."""
    robot, spec, q0 = _robot()
    soles = [spec.feet[f].sole for f in spec.feet]
    points = {s: PointTarget(robot.position(s), rotation=robot.rotation(s),
                             gains="foot_position") for s in soles}
    reference = _reference(robot, spec, q0, points)
    tasks = ControllerTasksSpec(pelvis_orientation=TaskGainSpec(weight=weight, kp=10.0, kd=0.0))
    qp = OnlinePoseOptimizer(robot, ControllerSpec(tasks=tasks))
    qp.reset(q0)
    imu = quat_from_rpy((imu_roll, 0.0, 0.0))
    for _ in range(ticks):
        qp.step(reference, qp.q[:3], imu, np.zeros(3), np.zeros(3), set(soles))
    robot.update(qp.q)
    return float(pin.rpy.matrixToRpy(robot.rotation(spec.base_link))[0])


def test_the_model_pelvis_turns_to_the_imu_only_with_the_task() -> None:
    roll = 0.05
    # with it the model's pelvis follows the IMU with the task's kp (10/s): after 0.3 s it
    # has closed most of the gap (the feet held, the legs turn under it)
    assert abs(_pelvis_roll_after(500.0, roll) - roll) < 0.2 * roll
    # without it (Table I) nothing ties the model's pelvis to the real one
    assert abs(_pelvis_roll_after(0.0, roll)) < 0.1 * roll


def _sole_miss(orientation_weight: float, ticks: int = 1500) -> tuple[float, float]:
    """A seated model (the pelvis on a point like a seat's, held level by the pelvis
    orientation task as a real seat holds it, the left foot planted) aims its right sole 40 cm
    outward on the floor with the sole level: how far from the target it settles, and its hip
    roll."""
    robot, spec, q0 = atlas_legs_bent(-1.5559, 2.15, -0.55)  # the task's seated legs
    left, right = spec.feet["l_foot"].sole, spec.feet["r_foot"].sole
    target = robot.position(right) + np.array([0.05, -0.40, 0.0])
    seat = "pelvis_bottom"
    points = {left: PointTarget(robot.position(left), rotation=robot.rotation(left),
                                gains="foot_position"),
              seat: PointTarget(robot.position(seat)),
              right: PointTarget(target, rotation=robot.rotation(right), gains="foot_position",
                                 orientation_weight=orientation_weight)}
    tasks = ControllerTasksSpec(pelvis_orientation=TaskGainSpec(weight=500.0, kp=10.0, kd=0.0))
    qp = OnlinePoseOptimizer(robot, ControllerSpec(tasks=tasks))
    qp.reset(q0)
    reference = _reference(robot, spec, q0, points)
    for _ in range(ticks):
        qp.step(reference, qp.q[:3], q0[3:7], np.zeros(3), np.zeros(3), {left, seat})
    robot.update(qp.q)
    return (float(np.linalg.norm(robot.position(right) - target)),
            float(qp.q[7 + robot.joint_index("r_leg_hpx")]))


def test_a_lighter_sole_orientation_lets_a_seated_leg_reach_farther() -> None:
    robot, _, _ = _robot()
    hip_roll_limit = robot.q_min[robot.joint_index("r_leg_hpx")]
    full, roll = _sole_miss(1.0)
    assert full > 0.06 and abs(roll - hip_roll_limit) < 1e-3  # held level: the hip roll ends
    light, _ = _sole_miss(0.01)                                  # at its limit, 6+ cm short
    assert light < 0.4 * full


def _pelvis_roll_towards_plan(target: str, seated: bool, planned_roll: float = 0.1,
                              ticks: int = 500) -> float:
    """The pelvis roll after `ticks` of a QP whose reference rolls the pelvis by
    `planned_roll`, on an ideal robot (the IMU reads the model's own pelvis), both soles hard
    and, when `seated`, the pelvis held at a point on it as on a seat."""
    robot, spec, q0 = _robot()
    soles = [spec.feet[f].sole for f in spec.feet]
    points = {s: PointTarget(robot.position(s), rotation=robot.rotation(s),
                             gains="foot_position") for s in soles}
    support = set(soles)
    if seated:
        points["pelvis_bottom"] = PointTarget(robot.position("pelvis_bottom"))
        support.add("pelvis_bottom")
    reference = _reference(robot, spec, q0, points)
    reference.pelvis_rotation = pin.rpy.rpyToMatrix(planned_roll, 0.0, 0.0)
    tasks = ControllerTasksSpec(pelvis_orientation=TaskGainSpec(weight=500.0, kp=10.0, kd=0.0))
    qp = OnlinePoseOptimizer(robot, ControllerSpec(tasks=tasks, pelvis_orientation_target=target))
    qp.reset(q0)
    for _ in range(ticks):
        qp.step(reference, qp.q[:3], qp.q[3:7].copy(), np.zeros(3), np.zeros(3), support)
    robot.update(qp.q)
    return float(pin.rpy.matrixToRpy(robot.rotation(spec.base_link))[0])


def test_the_plan_target_turns_a_standing_pelvis_to_the_planned_orientation() -> None:
    planned = 0.1
    # towards the plan, measured with the IMU: the pelvis reaches the planned roll (kp 10/s,
    # 0.5 s), the legs turning under it
    assert abs(_pelvis_roll_towards_plan("plan", seated=False) - planned) < 0.1 * planned
    # towards the IMU (the default): nothing asks for the planned pelvis orientation
    assert abs(_pelvis_roll_towards_plan("imu", seated=False)) < 0.1 * planned
    # a support contact on the pelvis (a hip on a seat): the IMU's, as with the default
    assert abs(_pelvis_roll_towards_plan("plan", seated=True)) < 0.1 * planned


def test_the_reference_carries_the_planned_pelvis_orientation_only_when_it_is_tracked() -> None:
    """The generator blends the planned pelvis orientation for the QP when the task tracks it
    (`pelvis_orientation_target: plan` with a weight), and leaves it out otherwise."""
    robot, spec, q0 = _robot()
    rolled = q0.copy()
    rolled[3:7] = quat_from_rpy((0.2, 0.0, 0.0))
    poses = []
    for name, q in (("a", q0), ("b", rolled)):
        robot.update(q)
        poses.append(PlannedPose(name, q.copy(), np.zeros(robot.nv - 6), {}, robot.com().copy(),
                                 robot.rotation(spec.torso_link).copy(), {}))
    task = load_task(Path(__file__).parent / "data" / "squat_task.yaml").task
    segment = Segment("transition", 0, 2.0, [], [(0.0, "a"), (2.0, "b")])

    def pelvis_rolls(target: str, weight: float) -> list[float | None]:
        controller = task.controller.model_copy(update={
            "pelvis_orientation_target": target,
            "tasks": ControllerTasksSpec(pelvis_orientation=TaskGainSpec(weight=weight, kp=2.0,
                                                                         kd=0.0))})
        generator = ReferenceGenerator(robot, poses, [None, None],
                                       task.model_copy(update={"controller": controller}))
        found = [generator.transition(segment, t)[0].pelvis_rotation for t in (0.0, 1.0, 2.0)]
        found.append(generator.hold(1)[0].pelvis_rotation)
        return [None if r is None else float(pin.rpy.matrixToRpy(r)[0]) for r in found]

    start, middle, end, held = pelvis_rolls("plan", 500.0)
    assert start is not None and middle is not None and end is not None and held is not None
    assert abs(start) < 1e-9 and abs(end - 0.2) < 1e-9 and abs(held - 0.2) < 1e-9
    assert 0.0 < middle < 0.2  # blended on the way
    assert pelvis_rolls("imu", 500.0) == [None] * 4  # the IMU target needs no plan
    assert pelvis_rolls("plan", 0.0) == [None] * 4  # the task is off
