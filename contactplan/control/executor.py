"""The 1 kHz control loop on a `Hardware`: estimator, state machine, QP, servo.

It never touches the emulator: it reads sensors and writes torques through the `Hardware`
interface, so a real robot driver could run it unchanged. Everything worth logging is handed
to an optional `observer` each tick.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from contactplan.control.balance import LoadBalance, planned_pressure_centres, sole_corner_offsets
from contactplan.control.estimator import BaseEstimate, PelvisEstimator
from contactplan.control.fsm import Observation, PhaseEvent, PhaseStateMachine
from contactplan.control.hardware import Hardware, SensorData
from contactplan.control.inputs import OperatorInputs
from contactplan.control.qp import OnlinePoseOptimizer, Reference
from contactplan.control.reference import (
    PlannedContact,
    PlannedPose,
    ReferenceGenerator,
    Segment,
    looser_floor,
    segments,
)
from contactplan.control.servo import Servo
from contactplan.control.static_torques import StaticTorques
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel, rotation_from_quat
from contactplan.spec.task import SwingMotion, TaskSpec


@dataclass
class TickRecord:
    """One tick's controller state, for logging."""

    time: float
    sensors: SensorData  # read at `time`: what this tick's estimate and servo law used
    estimate: BaseEstimate
    reference: Reference
    theta_d: np.ndarray
    thetadot_d: np.ndarray
    tau_d: np.ndarray
    command: np.ndarray
    support: list[str]
    events: list[PhaseEvent]
    segment: str
    model_q: np.ndarray | None = None  # the QP model's configuration after this tick
    hard: frozenset[str] = frozenset()  # point frames that were hard constraints this tick


@dataclass
class ExecutionResult:
    completed: bool
    aborted: str | None
    phases_entered: list[str]
    events: list[PhaseEvent]
    sim_time: float
    wall_time: float
    timings: dict[str, list[float]] = field(default_factory=dict)
    tracking_errors: list[float] = field(default_factory=list)


UNLOADED_DWELL = 0.2  # s a foot must stay unloaded before its swing lifts it (load balance)


class Executor:
    """Runs a planned behaviour on a hardware interface."""

    def __init__(self, robot: RobotModel, task: TaskSpec, poses: list[PlannedPose],
                 supports: list[PlannedPose | None], hardware: Hardware,
                 inputs: OperatorInputs | None = None,
                 observer: Callable[[TickRecord], None] | None = None,
                 profile: bool = False,
                 vias: list[dict[str, PlannedPose]] | None = None,
                 environment: Environment | None = None) -> None:
        self.robot = robot
        self.task = task
        self.poses = poses
        self.hw = hardware
        self.dt = task.controller.dt
        self.segments = segments(task, [s is not None for s in supports], vias)
        self.segments[0].duration += task.controller.settle
        self.fsm = PhaseStateMachine(task, self.segments)
        self.reference = ReferenceGenerator(robot, poses, supports, task, vias)
        self.qp = OnlinePoseOptimizer(robot, task.controller, environment)
        # the estimator and the static torques use their own model data (separate pinocchio
        # Data objects), so the QP's kinematics are never clobbered mid-tick
        self.estimator = PelvisEstimator(RobotModel(robot.urdf_path, robot.spec),
                                         task.controller.estimator, self.dt)
        self.reference.measure_soles = self.estimator.sole_positions
        # read only at a swing's lift-off: computed then, not every tick
        self.reference.model_drift = lambda: self._model_drift(self._estimate)
        self._estimate: BaseEstimate | None = None
        self.statics = StaticTorques(RobotModel(robot.urdf_path, robot.spec), self.dt)
        balance = task.controller.load_balance
        self.balance = None if balance is None else LoadBalance(
            balance, robot.mass * 9.81, self.dt)
        self._corner_offsets = {} if self.balance is None else sole_corner_offsets(robot)
        self._weight = robot.mass * 9.81
        assert robot.spec is not None
        self.servo = Servo(robot, robot.spec.soft_touchdown_kf)
        self.inputs = inputs
        self._reached = -1  # index of the segment whose support pose was reached
        self._unloaded_for = 0.0  # s the swing feet have been unloaded (load balance on)
        self.feet = set(robot.spec.feet)
        self.observer = observer
        self.profile = profile
        self._touching_cache: dict[int, frozenset[tuple[str, str, str]]] = {}
        self._kept_cache: dict[tuple[int, str], PlannedContact] = {}
        self.timings: dict[str, list[float]] = {"qp": [], "estimator": [], "servo": [],
                                                 "hardware": [], "tick": []}

    def _wait_for_support(self, now: float, error: float) -> None:
        """Hold a transition's clock at the end of its shift until the body is on the support
        pose: a contact must not lift while the robot still leans on it (a timeout, not a
        fall, ends a wait that never succeeds)."""
        segment = self.fsm.segment
        if segment.kind != "transition" or segment.transition is None or not any(
                isinstance(w.motion, SwingMotion) for w in segment.windows):
            return  # releases hand their load over during the shift itself
        if self.reference.supports[segment.phase] is None:
            return
        shift_end = segment.shift_end
        local = self.fsm.local_time(now)
        if self._reached == self.fsm.index or local < shift_end - self.dt:
            return
        unloaded = self._swing_feet_unloaded(segment)
        self._unloaded_for = self._unloaded_for + self.dt if unloaded else 0.0
        if error <= segment.transition.support_tolerance and (
                self.balance is None or self._unloaded_for >= UNLOADED_DWELL):
            self._reached = self.fsm.index  # on the support pose: let the motions run
        else:
            self.fsm.start = now - (shift_end - self.dt)  # hold the clock at the shift's end

    def _reference(self, now: float) -> tuple[Reference, list[str], set[str]]:
        segment = self.fsm.segment
        local = self.fsm.local_time(now)
        if segment.kind == "hold":
            return self.reference.hold(segment.phase)
        return self.reference.transition(segment, local)

    def _support(self, names: list[str], segment_phase: int) -> list:
        out = []
        a = self.poses[segment_phase]
        b = self.poses[min(segment_phase + 1, len(self.poses) - 1)]
        for name in names:
            if self.fsm.segment.kind == "hold":
                contact = a.contacts.get(name)
            elif name in a.contacts and name in b.contacts:
                contact = self._kept_contact(segment_phase, name)
            else:
                contact = b.contacts.get(name) if name in b.contacts else a.contacts.get(name)
            if contact is not None:
                out.append(contact)
        return out

    def _loaded_supports(self, support: list) -> tuple[frozenset[str], float]:
        """The supporting feet this tick's feed-forward force distribution loads with at least
        `abort.support_expected` of the weight (normal force over the foot's points), and the
        share of the weight it puts on the feet together."""
        floor = self.task.abort.support_expected * self._weight
        out = []
        total = 0.0
        for contact in support:
            if contact.name not in self.feet:
                continue
            normal = np.asarray(contact.normal, dtype=float)
            load = sum(float(normal @ self.statics.forces[p["frame"]]) for p in contact.points
                       if p["frame"] in self.statics.forces)
            total += load
            if load >= floor:
                out.append(contact.name)
        return frozenset(out), total / self._weight if self._weight > 0 else 0.0

    def _kept_contact(self, phase: int, name: str) -> PlannedContact:
        """A contact both ends of a transition hold, as the feed-forward bounds it on the way:
        the next pose's record with, at each force point, the looser of the two poses' lower
        bounds. The next pose's floor holds only once the body is there: a stand-up that wants
        every sole corner loaded, applied while the body still leans over one foot, has no
        balanced normal forces and the feed-forward squeezes the feet together instead."""
        key = (phase, name)
        if key not in self._kept_cache:
            self._kept_cache[key] = looser_floor(self.poses[phase].contacts[name],
                                                 self.poses[phase + 1].contacts[name])
        return self._kept_cache[key]

    def run(self, max_time: float | None = None) -> ExecutionResult:
        """Run until the behaviour completes, aborts (plus a safe-hold tail) or max_time."""
        q0 = self.poses[0].q
        self.qp.reset(q0)
        self.estimator.reset(q0)
        self.fsm.begin(0.0)
        total = sum(s.duration for s in self.segments) + sum(
            (s.transition.timeout if s.transition else 0.0) for s in self.segments)
        limit = max_time if max_time is not None else total
        hold_after_abort = 2.0
        aborted_at: float | None = None
        held: tuple[Reference, list[str], set[str]] | None = None
        started = time.perf_counter()
        errors: list[float] = []
        sensors = self.hw.read()
        ticks = 0
        while True:
            now = sensors.time
            measured = sensors  # this tick's reading: the estimate and the servo use it
            t0 = time.perf_counter()
            estimate = self.estimator.update(sensors)
            self.reference.foot_forces = self.estimator.upward_forces()
            self.reference.pelvis_estimate = estimate.position
            self._estimate = estimate
            t1 = time.perf_counter()
            if self.fsm.aborted:
                if held is None:
                    held = self._safe_hold()
                reference, support_names, compliant = held
            else:
                self._wait_for_support(now, errors[-1] if errors else 0.0)
                reference, support_names, compliant = self._reference(now)
                if self.reference.resync_requested is not None:
                    self._resync(estimate, self.reference.resync_requested)
                    self.reference.resync_requested = None
                    reference, support_names, compliant = self._reference(now)
            if self.inputs is not None:
                self.inputs.apply(now, reference, self.robot)
            support = self._support(support_names, self.fsm.segment.phase)
            if self.balance is not None:
                reference.com = reference.com + self._balance_offset(support)
            hard = frozenset({c.frame for c in support} | self.reference.planted)
            theta_d, thetadot_d = self.qp.step(
                reference, estimate.position, estimate.orientation, estimate.velocity,
                sensors.imu_angular_velocity, hard,
                self._touching(self.fsm.segment.phase))
            t2 = time.perf_counter()
            tau_d = self.statics.update(self.qp.q, support, reference.torques,
                                        self.reference.unload)
            self._comply(support)
            airborne = self.feet - {c.name for c in support} - {
                name for name in self.feet
                if self._foot_frame(name) in self.reference.planted}
            command = self.servo.command(theta_d, thetadot_d, tau_d, sensors.q, sensors.dq,
                                         sensors.tau, compliant, airborne)
            t3 = time.perf_counter()
            self.hw.write(command)
            self.hw.step()
            sensors = self.hw.read()
            t4 = time.perf_counter()
            error = float(np.linalg.norm(reference.pelvis - estimate.position))
            errors.append(error)
            rotation = rotation_from_quat(sensors.imu_orientation)
            tilt = float(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0)))
            forces = self.estimator.upward_forces()
            loaded, feet_share = self._loaded_supports(support)
            events = self.fsm.tick(Observation(sensors.time, error, tilt, forces, loaded,
                                               self._weight, feet_share))
            if ticks == 0:
                events = self.fsm.events[:1] + events  # the first phase's enter event
            if self.observer is not None:
                self.observer(TickRecord(now, measured, estimate, reference, theta_d, thetadot_d,
                                         tau_d, command, support_names, events,
                                         self.fsm.segment.kind, self.qp.q, hard))
            if self.profile:
                for key, value in (("estimator", t1 - t0), ("qp", t2 - t1), ("servo", t3 - t2),
                                   ("hardware", t4 - t3), ("tick", t4 - t0)):
                    self.timings[key].append(value)
            ticks += 1
            if self.fsm.aborted and aborted_at is None:
                aborted_at = sensors.time
            if self.fsm.finished:
                break
            if aborted_at is not None and sensors.time - aborted_at >= hold_after_abort:
                break
            if sensors.time >= limit:
                if not self.fsm.aborted:
                    self.fsm.aborted = "the behaviour did not finish within its time budget"
                break
        return ExecutionResult(self.fsm.finished, self.fsm.aborted, self.fsm.entered,
                               self.fsm.events, sensors.time, time.perf_counter() - started,
                               self.timings, errors)

    def _resync(self, estimate: BaseEstimate, phase: int) -> None:
        """Put the QP model's base on the estimate, its held contacts with it."""
        turn, move = self._model_drift(estimate)
        back = turn.T
        self.reference.move_targets(phase, back, -back @ move)
        self.qp.q[:3] = estimate.position
        self.qp.q[3:7] = estimate.orientation

    def _model_drift(self, estimate: BaseEstimate | None) -> tuple[np.ndarray, np.ndarray]:
        """(turn, move) with p_model = turn @ p_world + move: from the estimated base to the
        QP model's, which integrates its own."""
        assert estimate is not None, "the drift is asked for after the first estimate"
        q = self.qp.q
        turn = rotation_from_quat(q[3:7]) @ rotation_from_quat(estimate.orientation).T
        return turn, q[:3] - turn @ estimate.position

    def _touching(self, phase: int) -> frozenset[tuple[str, str, str]]:
        """Contacts the collision avoidance lets touch: those of both ends of the current
        segment (a foot landing, a wrist leaving), each force point on its surface's body."""
        if phase not in self._touching_cache:
            ends = (self.poses[phase], self.poses[min(phase + 1, len(self.poses) - 1)])
            self._touching_cache[phase] = frozenset(
                (point["frame"], contact.kind, point["surface"].split(".")[0])
                for pose in ends for contact in pose.contacts.values()
                for point in contact.points)
        return self._touching_cache[phase]

    def _swing_feet_unloaded(self, segment: Segment) -> bool:
        """With load balance on: every foot this transition swings carries less than
        `lift_below` of the weight (measured), so lifting it drops nothing."""
        if self.balance is None:
            return True
        forces = self.estimator.upward_forces()
        limit = self.balance.spec.lift_below * self.balance.weight
        return all(forces.get(w.motion.swing, 0.0) < limit for w in segment.windows
                   if isinstance(w.motion, SwingMotion) and w.motion.swing in self.feet)

    def _balance_offset(self, support: list) -> np.ndarray:
        """The load balance's CoM target offset this tick: the static torques' planned force
        on the supporting feet's sole corners against the feet's measured forces and
        centres of pressure, both placed with the estimated soles; held while any other
        contact supports the body."""
        assert self.balance is not None
        if any(contact.name not in self._corner_offsets for contact in support):
            # a hand, chest or hip takes part of the load, and of its horizontal part: the
            # feet's centre of pressure is then not under the centre of mass
            return self.balance.update({}, {})
        soles = self.estimator.sole_placements()  # once: both sides are placed with them
        planned = planned_pressure_centres([c.name for c in support], self.statics.forces,
                                           self._corner_offsets, soles)
        return self.balance.update(planned, self.estimator.pressure_centres(soles))

    def _foot_frame(self, foot: str) -> str:
        assert self.robot.spec is not None
        return self.robot.spec.feet[foot].sole

    def _comply(self, support: list) -> None:
        """Feed the feet's force errors back into their targets (see ReferenceGenerator)."""
        feet = {}
        desired = {}
        for contact in support:
            if contact.kind != "planar":
                continue
            feet[contact.name] = (contact.frame, np.asarray(contact.normal))
            desired[contact.name] = self.statics.foot_press
        self.reference.comply(feet, desired, self.dt)

    def _safe_hold(self) -> tuple[Reference, list[str], set[str]]:
        """Freeze the desired pose where the controller is now, keeping current contacts."""
        reference, support, _ = self._reference(self.fsm.start + self.fsm.local_time(
            self.hw.read().time))
        q = self.qp.q
        reference.joints = q[7:].copy()
        reference.joint_velocities = np.zeros_like(reference.joint_velocities)
        reference.pelvis = q[:3].copy()
        reference.pelvis_velocity = np.zeros(3)
        for point in reference.points.values():
            point.velocity = np.zeros(3)
        return reference, support, set()
