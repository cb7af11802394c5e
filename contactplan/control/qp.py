"""Online pose optimization (the paper's Eqs. 6-7) on PlaCo's KinematicsSolver.

Every tick solves  min sum_i w_i ||J_i qdot - kp (x_d - x) - kd (xdot_d - xdot)||^2
+ w_d ||B qdot||^2  subject to joint limits, then integrates q += qdot dT. PlaCo solves for a
displacement dq = qdot dT, so each task is given the target x + dT (kp e + kd edot): its
error is then exactly dT times Eq. 6's velocity target, and the regularization keeps its
weight (the whole objective is scaled by dT^2). By default (`base_feedback: tasks`) the
internal model integrates its own floating base (Eq. 7) and the estimated pelvis position
and the IMU orientation close the loop through the pelvis and torso tasks; with `reset` the
model's base is overwritten by the estimate every tick.
"""

from __future__ import annotations

from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import placo

from contactplan.control.avoidance import CollisionAvoidance, Contact
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel, rotation_from_quat
from contactplan.spec.task import ControllerSpec, TaskGainSpec


@dataclass
class PointTarget:
    """Desired world position (and velocity) of a frame; orientation for feet."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray | None = None  # desired world rotation (frame tasks)
    gains: str = "hand_position"  # which Table I row
    orientation_weight: float = 1.0  # share of the row's weight the orientation task gets


@dataclass
class Reference:
    """Everything the controller tracks at one instant."""

    joints: np.ndarray
    joint_velocities: np.ndarray
    pelvis: np.ndarray
    pelvis_velocity: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    torso_rotation: np.ndarray
    points: dict[str, PointTarget]  # URDF frame -> target
    torques: np.ndarray  # static joint torques tau_d (feed-forward)
    pelvis_rotation: np.ndarray | None = None  # planned base orientation (None: not given)


def _target(dt: float, gain: TaskGainSpec, x: np.ndarray, xd: np.ndarray, xdot: np.ndarray,
            xdot_d: np.ndarray) -> np.ndarray:
    """x + dT (kp (x_d - x) + kd (xdot_d - xdot)), the displacement target of a task."""
    return x + dt * (gain.kp * (xd - x) + gain.kd * (xdot_d - xdot))


def _pd3(dt: float, kp: float, kd: float, x: np.ndarray, a: np.ndarray, b: np.ndarray,
         c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """x + dT (kp (a - b) + kd (c - d)) for 3-vectors, in Python floats: numpy's operations
    one by one in the same order, so the same bits, at a third of numpy's per-call cost on
    such short vectors."""
    x0, x1, x2 = x.tolist()
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    c0, c1, c2 = c.tolist()
    d0, d1, d2 = d.tolist()
    return np.array([x0 + dt * (kp * (a0 - b0) + kd * (c0 - d0)),
                     x1 + dt * (kp * (a1 - b1) + kd * (c1 - d1)),
                     x2 + dt * (kp * (a2 - b2) + kd * (c2 - d2))])


class OnlinePoseOptimizer:
    """The 1 kHz QP of the controller, on the robot's PlaCo wrapper."""

    def __init__(self, robot: RobotModel, spec: ControllerSpec,
                 environment: Environment | None = None) -> None:
        self.robot = robot
        self.spec = spec
        self.dt = spec.dt
        self.wrapper = robot.wrapper
        self.solver = placo.KinematicsSolver(self.wrapper)
        self.solver.mask_fbase(False)
        self.solver.enable_joint_limits(True)
        self.solver.enable_velocity_limits(True)  # the URDF's joint speed limits
        self.solver.dt = self.dt
        g = spec.tasks
        self.joints_task = self.solver.add_joints_task()
        self.joints_task.configure("joints", "soft", g.joints.weight)
        self.hold_task = self.solver.add_joints_task()  # w_d ||B qdot||^2
        self.hold_task.configure("regularization", "soft", spec.regularization)
        self.base_frame = robot.spec.base_link if robot.spec else "pelvis"
        self.pelvis_task = self.solver.add_position_task(self.base_frame, np.zeros(3))
        self.pelvis_task.configure("pelvis", "soft", g.pelvis_position.weight)
        self.com_task = self.solver.add_com_task(np.zeros(3))
        self.com_task.configure("com", "soft", g.com_position.weight)
        torso = robot.spec.torso_link if robot.spec else "torso"
        self.torso_task = self.solver.add_orientation_task(torso, np.eye(3))
        self.torso_task.configure("torso", "soft", g.torso_orientation.weight)
        self.pelvis_rotation_task: placo.OrientationTask | None = None
        if g.pelvis_orientation.weight > 0:
            self.pelvis_rotation_task = self.solver.add_orientation_task(self.base_frame,
                                                                         np.eye(3))
            self.pelvis_rotation_task.configure("pelvis_orientation", "soft",
                                                g.pelvis_orientation.weight)
        self.torso_frame = torso
        self._base_joint = robot.model.frames[robot.model.getFrameId(self.base_frame)].parentJoint
        self._base_frames: dict[str, bool] = {}  # frame -> is it on the base link
        self.point_tasks: dict[str, tuple[placo.PositionTask, placo.OrientationTask | None]] = {}
        # (name, priority, weight) last given to each point task's configure(): re-sending the
        # same values every tick is a no-op that costs a Boost.Python call and a string
        self._configured: dict[int, tuple[str, str, float]] = {}
        self.q = robot.neutral()
        self.qdot = np.zeros(robot.nv)
        self.fallbacks = 0
        self.avoidance = (CollisionAvoidance(robot, environment, spec.avoid_collisions,
                                             self.solver)
                          if spec.avoid_collisions is not None and environment is not None
                          else None)

    def reset(self, q: np.ndarray) -> None:
        self.q = q.copy()
        self.qdot = np.zeros(self.robot.nv)

    def _on_base(self, frame: str) -> bool:
        """Whether `frame` moves with the base link (a contact there holds the pelvis)."""
        found = self._base_frames.get(frame)
        if found is None:
            model = self.robot.model
            found = model.frames[model.getFrameId(frame)].parentJoint == self._base_joint
            self._base_frames[frame] = found
        return found

    def _gains(self, name: str) -> TaskGainSpec:
        return getattr(self.spec.tasks, name)

    def _configure(self, task: placo.Task, name: str, priority: str, weight: float) -> None:
        """task.configure(name, priority, weight), skipped when nothing would change."""
        setting = (name, priority, weight)
        if self._configured.get(id(task)) != setting:
            task.configure(name, priority, weight)
            self._configured[id(task)] = setting

    def _point_task(self, frame: str, target: PointTarget):
        if frame not in self.point_tasks:
            position = self.solver.add_position_task(frame, target.position)
            orientation = None
            self.point_tasks[frame] = (position, orientation)
        position, orientation = self.point_tasks[frame]
        if target.rotation is not None and orientation is None:
            orientation = self.solver.add_orientation_task(frame, target.rotation)
            self.point_tasks[frame] = (position, orientation)
        return position, orientation

    def _set_active(self, reference: Reference) -> None:
        """Enable the tasks of the reference's points, disable the others (weight 0)."""
        points = reference.points
        for frame, (position, orientation) in self.point_tasks.items():
            if frame not in points:
                self._configure(position, frame, "soft", 0.0)
                if orientation is not None:
                    self._configure(orientation, frame + "_orientation", "soft", 0.0)

    def step(self, reference: Reference, base_position: np.ndarray,
             base_orientation_xyzw: np.ndarray, base_velocity: np.ndarray,
             base_angular_velocity_local: np.ndarray,
             support: AbstractSet[str] = frozenset(),
             touching: frozenset[Contact] = frozenset()) -> tuple[np.ndarray, np.ndarray]:
        """One tick: returns the desired joint positions and velocities (theta_d, thetadot_d).

        Points whose frames are in `support` carry the robot: their tasks become equality
        constraints, so the base can only move by joint motions that keep them in place (a
        weighted stance foot would let a swing-foot task drag the body). If that QP is
        infeasible (e.g. against a joint limit) the tick falls back to all-soft tasks.
        `touching`: the contacts (frame, kind, body) the collision avoidance lets touch.
        """
        dt = self.dt
        q = self.q
        measured_pelvis = np.asarray(base_position, dtype=float)
        if self.spec.base_feedback == "reset":
            q[:3] = base_position
            q[3:7] = base_orientation_xyzw
        # xdot comes from the previous solution's qdot, base included: the QP's base motion is
        # tied to its joint motion by the contact constraints, so mixing in the estimator's
        # base velocity would make the kd terms see motions that were never commanded and
        # ring; positions (x) are the feedback, from the estimator.
        v = self.qdot
        robot = self.robot
        robot.update(q)
        self.wrapper.state.q = q
        self.wrapper.update_kinematics()

        g = self.spec.tasks
        # joints (Python floats in the dictionaries: the same values, converted faster)
        theta = q[7:]
        names = robot.joint_names
        self.joints_task.set_joints(dict(zip(names, _target(
            dt, g.joints, theta, reference.joints, v[6:], reference.joint_velocities).tolist(),
            strict=True)))
        self.hold_task.set_joints(dict(zip(names, theta.tolist(), strict=True)))
        # pelvis
        base_frame = self.base_frame
        jac = robot.jacobian(base_frame)
        # the pelvis task closes the loop on the estimated pelvis: its error is measured, its
        # correction moves the internal model (and so the joints)
        gain = g.pelvis_position
        self.pelvis_task.target_world = _pd3(
            dt, gain.kp, gain.kd, q[:3], np.asarray(reference.pelvis, dtype=float),
            measured_pelvis, np.asarray(reference.pelvis_velocity, dtype=float), jac[:3] @ v)
        # CoM: the model's, or shifted by how far the estimated pelvis is from the model's
        # (the body moves rigidly with its base to first order), which closes the loop on the
        # physical CoM with the CoM task's gain instead of the pelvis task's small weight
        com = robot.com()
        measured_com = com + (measured_pelvis - q[:3]) if self.spec.com_feedback == "estimate" \
            else com
        gain = g.com_position
        self.com_task.target_world = _pd3(
            dt, gain.kp, gain.kd, com, np.asarray(reference.com, dtype=float), measured_com,
            np.asarray(reference.com_velocity, dtype=float), robot.com_jacobian() @ v)
        # torso orientation: rotate by dt (kp log(R_d R^T) - kd omega)
        gain = g.torso_orientation
        r_now = robot.rotation(self.torso_frame)
        # measured torso orientation: the IMU's pelvis orientation and the model's back joints
        r_measured = rotation_from_quat(base_orientation_xyzw) @ (
            robot.rotation(base_frame).T @ r_now)
        omega = robot.jacobian(self.torso_frame)[3:] @ v
        rate = gain.kp * pin.log3(reference.torso_rotation @ r_measured.T) - gain.kd * omega
        self.torso_task.R_world_frame = pin.exp3(dt * rate) @ r_now
        if self.pelvis_rotation_task is not None:
            gain = g.pelvis_orientation
            r_model = robot.rotation(base_frame)
            r_imu = rotation_from_quat(base_orientation_xyzw)
            if (self.spec.pelvis_orientation_target == "plan"
                    and reference.pelvis_rotation is not None
                    and not any(self._on_base(frame) for frame in support)):
                # the real pelvis's error from the plan moves the model's (as for the torso)
                error = pin.log3(reference.pelvis_rotation @ r_imu.T)
            else:  # the model's pelvis turns towards the measured one
                error = pin.log3(r_imu @ r_model.T)
            self.pelvis_rotation_task.R_world_frame = pin.exp3(dt * gain.kp * error) @ r_model
        # contact and swing points
        self._set_active(reference)
        for frame, point in reference.points.items():
            position, orientation = self._point_task(frame, point)
            gain = self._gains("foot_position" if point.rotation is not None else point.gains)
            jac = robot.jacobian(frame)
            x = robot.position(frame)
            velocity = np.asarray(point.velocity, dtype=float)
            target = _pd3(dt, gain.kp, gain.kd, x, np.asarray(point.position, dtype=float), x,
                          velocity, jac[:3] @ v)
            if self.spec.velocity_feedforward and frame not in support:
                target = target + dt * velocity  # track the motion, not only the place
            position.target_world = target
            priority = "hard" if frame in support else "soft"
            self._configure(position, frame, priority, gain.weight)
            if orientation is not None:
                if point.rotation is not None:
                    r_now = robot.rotation(frame)
                    rate = gain.kp * pin.log3(point.rotation @ r_now.T) - gain.kd * (jac[3:] @ v)
                    orientation.R_world_frame = pin.exp3(dt * rate) @ r_now
                    share = 1.0 if frame in support else point.orientation_weight
                    self._configure(orientation, frame + "_orientation", priority,
                                    gain.weight * share)
                else:
                    self._configure(orientation, frame + "_orientation", "soft", 0.0)
        if self.avoidance is not None:
            self.avoidance.update(measured_pelvis - q[:3], touching, dt)
        try:
            self.solver.solve(True)
        except RuntimeError:
            self.fallbacks += 1
            for frame in support:
                if frame in self.point_tasks and frame in reference.points:
                    position, orientation = self.point_tasks[frame]
                    weight = self._gains("foot_position" if reference.points[frame].rotation
                                         is not None else reference.points[frame].gains).weight
                    self._configure(position, frame, "soft", weight)
                    if orientation is not None and reference.points[frame].rotation is not None:
                        self._configure(orientation, frame + "_orientation", "soft", weight)
            self.wrapper.state.q = q
            self.wrapper.update_kinematics()
            self.solver.solve(True)
        q_new = np.asarray(self.wrapper.state.q).copy()
        dq = robot.difference(q, q_new)
        self.qdot = dq / dt
        self.q = q_new
        return q_new[7:].copy(), self.qdot[6:].copy()
