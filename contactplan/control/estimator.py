"""Pelvis position and velocity: a multiple-model steady-state Kalman filter on reference points.

A reference point is a robot point assumed stationary in the world: the toe of the most loaded
foot, or the pelvis itself while the feet carry little of the weight (e.g. seated). With the
point latched at its world position r_w, the IMU orientation R and the joint angles give the
pelvis position it implies, p = r_w - R r_rel(q_joints); the filter fuses that with the IMU's
acceleration in a constant-velocity model. The orientation is the IMU's, unmodified.

Each reference point is one model with its own steady-state gain (one Riccati solution each,
computed once), so an update is a handful of 3-vector operations plus the forward kinematics
of two soles and one toe: it runs at the control rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import solve_discrete_are

from contactplan.control.hardware import SensorData
from contactplan.model.robot import RobotModel
from contactplan.spec.task import EstimatorSpec

G = 9.81
PELVIS = "pelvis"  # the reference-point name of the base itself
IMU_ONLY = "imu"  # no reference point: every loaded foot slides (slip_ratio), IMU alone
SLIP_MIN_SHARE = 0.05  # share of the weight a foot needs to be judged for slip (or replace one)


@dataclass(frozen=True)
class BaseEstimate:
    """The estimated floating base at one tick, world frame."""

    time: float
    position: np.ndarray  # base link origin [m]
    velocity: np.ndarray  # of the base link origin [m/s]
    orientation: np.ndarray  # IMU quaternion [qx, qy, qz, qw], unmodified
    reference_point: str  # foot name, or "pelvis"
    reference_position: np.ndarray  # latched world position of that point (toe or pelvis) [m]
    joints: np.ndarray  # measured joint positions [rad], model order

    def q(self) -> np.ndarray:
        """Full pinocchio configuration: estimated base and measured joints."""
        return np.concatenate([self.position, self.orientation, self.joints])


def steady_state_gain(
    dt: float, accel_sigma: float, position_sigma: float, velocity_sigma: float | None = None
) -> np.ndarray:
    """Steady-state Kalman gain of one axis of a constant-velocity model, x = [p, v].

    Process noise: an acceleration error of standard deviation accel_sigma held over each tick
    (the discrete white-noise acceleration model, Q = sigma^2 G G^T with G = [dt^2/2, dt]);
    measurement: the position (sigma position_sigma) and, if velocity_sigma is given, a velocity
    (zero, for a stationary reference). Returns K (2 x m), m measurements; the update is
    x = x_pred + K (z - H x_pred), x_pred the prediction with the measured acceleration.
    """
    a = np.array([[1.0, dt], [0.0, 1.0]])
    g = np.array([[0.5 * dt * dt], [dt]])
    q = accel_sigma**2 * (g @ g.T)
    if velocity_sigma is None:
        h, r = np.array([[1.0, 0.0]]), np.array([[position_sigma**2]])
    else:
        h, r = np.eye(2), np.diag([position_sigma**2, velocity_sigma**2])
    p_prior = solve_discrete_are(a.T, h.T, q, r)
    return p_prior @ h.T @ np.linalg.inv(h @ p_prior @ h.T + r)


def rotation_xyzw(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion [qx, qy, qz, qw], normalized (Python floats: fast)."""
    if isinstance(quat, np.ndarray) and quat.dtype == np.float64:
        x, y, z, w = quat.tolist()  # the same Python floats as float() of each, faster
    else:
        x, y, z, w = (float(c) for c in quat)
    n = 2.0 / (x * x + y * y + z * z + w * w)
    return np.array(
        [
            [1.0 - n * (y * y + z * z), n * (x * y - z * w), n * (x * z + y * w)],
            [n * (x * y + z * w), 1.0 - n * (x * x + z * z), n * (y * z - x * w)],
            [n * (x * z - y * w), n * (y * z + x * w), 1.0 - n * (x * x + y * y)],
        ]
    )


class PelvisEstimator:
    """Multiple-model Kalman filter on reference points (the robot file's toes and the pelvis)."""

    def __init__(self, robot: RobotModel, spec: EstimatorSpec, dt: float) -> None:
        if robot.spec is None:
            raise ValueError("the estimator needs the robot spec (feet and base link)")
        self.robot, self.spec, self.dt = robot, spec, float(dt)
        self._model = robot.model
        self._data = self._model.createData()  # own kinematics: the controller's stay untouched
        self.feet: list[str] = list(robot.spec.feet)
        self._sole_ids = [robot.frame_id(robot.spec.feet[f].sole) for f in self.feet]
        self._toe_ids = [robot.frame_id(robot.spec.feet[f].toe) for f in self.feet]
        self._use_cop = spec.foot_point == "center_of_pressure"
        self._sole_box = [self._corner_box(robot, f) for f in self.feet]
        self._min_cop_force = 0.02 * robot.mass * G  # below: the CoP is noise, keep the last
        base = self._model.frames[robot.frame_id(robot.spec.base_link)]
        if base.parentJoint != 1:
            raise ValueError(f"base link '{robot.spec.base_link}' is not the floating-base body")
        # base link frame in the free-flyer joint frame (identity for a URDF root link)
        self._base_rotation_t = base.placement.rotation.T.copy()
        self._base_offset = base.placement.translation.copy()
        self._base_is_joint = bool(base.placement.isIdentity())
        self.weight = robot.mass * G
        # one gain per model; the toes share theirs (same noise), the pelvis adds v = 0
        toe_gain = steady_state_gain(self.dt, spec.process_noise, spec.measurement_noise)
        self.gains: dict[str, np.ndarray] = {foot: toe_gain for foot in self.feet}
        self.gains[PELVIS] = steady_state_gain(
            self.dt, spec.process_noise, spec.measurement_noise, spec.stationary_velocity_noise
        )
        self._gain_values = {name: k.tolist() for name, k in self.gains.items()}
        self._half_dt2 = 0.5 * self.dt * self.dt
        self._foot_index = {foot: i for i, foot in enumerate(self.feet)}
        self._threshold = spec.reference_force_fraction * self.weight
        self._band = spec.reference_hysteresis * self.weight
        self._q_local = robot.neutral()  # base at the identity: FK gives base-frame placements
        self._q_local[:7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        self._up_force = [0.0] * len(self.feet)
        self._horizontal = [0.0] * len(self.feet)  # world-horizontal foot forces [N]
        self._slip_ratio = spec.slip_ratio
        self._slipping = [False] * len(self.feet)
        self.reset(robot.neutral())

    # --- public ---------------------------------------------------------------------------

    def reset(self, q0: np.ndarray) -> None:
        """Start from a known base position, at rest; the next update() is at this instant."""
        q0 = np.asarray(q0, dtype=float)
        self.position = q0[:3].copy()
        self.velocity = np.zeros(3)
        self.reference: str | None = None  # chosen at the next update
        self.reference_position = q0[:3].copy()
        self._anchor = np.zeros(3)  # reference point in the sole frame (centre-of-pressure mode)
        self._wrenches: dict[str, np.ndarray] = {}  # last foot wrenches, sole frame
        self._predict_next = False
        self._rotation = rotation_xyzw(q0[3:7])
        self._coasted = 0.0  # s on the IMU alone since the last reference point
        self._latched: str | None = None  # the last reference point (not IMU_ONLY)

    def update(self, sensors: SensorData) -> BaseEstimate:
        """One tick: predict with the IMU, pick the reference point, correct with kinematics."""
        rotation = rotation_xyzw(sensors.imu_orientation)
        self._rotation = rotation
        position, velocity = self.position, self.velocity
        if self._predict_next:
            accel = rotation @ sensors.imu_linear_acceleration
            accel[2] -= G
            position += self.dt * velocity + self._half_dt2 * accel
            velocity += self.dt * accel
        self._predict_next = True

        self._q_local[7:] = sensors.q
        pin.forwardKinematics(self._model, self._data, self._q_local)
        reference = self._choose_reference(rotation, sensors.foot_wrench)
        if self._slip_ratio is not None:
            reference = self._avoid_slipping(reference)
        switched = reference != self.reference
        self._wrenches = sensors.foot_wrench

        if reference == IMU_ONLY:
            pass  # predicted with the IMU above; nothing stationary to correct it with
        elif reference == PELVIS:
            if switched:
                self.reference_position = position.copy()  # latch: no jump
            (k_pp, k_pv), (k_vp, k_vv) = self._gain_values[PELVIS]
            e_p = self.reference_position - position
            position += k_pp * e_p - k_pv * velocity  # v = 0 is measured too
            velocity += k_vp * e_p - k_vv * velocity
        else:
            i = self._foot_index[reference]
            if self._use_cop:
                toe = rotation @ self._rolling_point(i, sensors.foot_wrench.get(reference),
                                                     rotation, switched)
            else:
                toe = rotation @ self._toe_in_base(i)
            if switched:
                self.reference_position = position + toe  # latch: no jump
            (k_p,), (k_v,) = self._gain_values[reference]
            e_p = self.reference_position - toe - position
            position += k_p * e_p
            velocity += k_v * e_p
        self.reference = reference
        if reference != IMU_ONLY:
            self._latched = reference

        return BaseEstimate(
            time=sensors.time,
            position=position.copy(),
            velocity=velocity.copy(),
            orientation=np.array(sensors.imu_orientation, dtype=float),
            reference_point=reference,
            reference_position=self.reference_position.copy(),
            joints=np.array(sensors.q, dtype=float),
        )

    def sole_positions(self) -> dict[str, np.ndarray]:
        """World position of each foot's sole frame at the last update: the estimated base,
        the IMU orientation and the measured joints (where the feet really are)."""
        return {foot: position for foot, (position, _) in self.sole_placements().items()}

    def sole_placements(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World position and rotation of each foot's sole frame at the last update."""
        out = {}
        for foot, sole in zip(self.feet, self._sole_ids, strict=True):
            placement = pin.updateFramePlacement(self._model, self._data, sole)
            point, turn = placement.translation, placement.rotation
            if not self._base_is_joint:
                point = self._base_rotation_t @ (point - self._base_offset)
                turn = self._base_rotation_t @ turn
            out[foot] = (self.position + self._rotation @ point, self._rotation @ turn)
        return out

    def pressure_centres(self, placements: dict[str, tuple[np.ndarray, np.ndarray]] | None
                         = None) -> dict[str, tuple[float, np.ndarray]]:
        """Each loaded foot's upward force [N] and the world position of its centre of
        pressure (from its force/torque sensor, kept inside the sole) at the last update;
        `placements`: `sole_placements()`, when the caller has them already."""
        out = {}
        forces = self.upward_forces()
        placements = placements if placements is not None else self.sole_placements()
        for i, foot in enumerate(self.feet):
            cop = self._sole_cop(i, self._wrenches.get(foot))
            if cop is None:
                continue
            position, turn = placements[foot]
            out[foot] = (forces[foot], position + turn @ cop)
        return out

    def upward_forces(self) -> dict[str, float]:
        """World-z force on each foot [N] at the last update (for logging and tests)."""
        return dict(zip(self.feet, self._up_force, strict=True))

    # --- internals ------------------------------------------------------------------------

    def _choose_reference(self, rotation: np.ndarray, wrenches: dict[str, np.ndarray]) -> str:
        """The paper's heuristic, with an optional hysteresis band against chattering.

        Feet carry less than reference_force_fraction of the weight: the pelvis. Otherwise the
        foot with the larger upward (world z) force; its sole-frame wrench is rotated to the
        world by the sole orientation from the IMU and the joint angles.
        """
        up = rotation[2]  # world z axis, in the base frame
        if not self._base_is_joint:
            up = up @ self._base_rotation_t  # ... in the free-flyer joint frame
        model, data, forces = self._model, self._data, self._up_force
        horizontal = self._horizontal
        for i, (foot, sole) in enumerate(zip(self.feet, self._sole_ids, strict=True)):
            wrench = wrenches.get(foot)
            if wrench is None:
                forces[i] = 0.0
                horizontal[i] = 0.0
            else:
                turn = pin.updateFramePlacement(model, data, sole).rotation
                forces[i] = float(up @ turn @ wrench[:3])
                if self._slip_ratio is not None:  # |f - (f.z) z|, world frame
                    world = rotation @ (turn @ wrench[:3]) if self._base_is_joint else \
                        rotation @ (self._base_rotation_t @ (turn @ wrench[:3]))
                    horizontal[i] = float(np.hypot(world[0], world[1]))
        band, current = self._band, self._latched if self.reference == IMU_ONLY \
            else self.reference
        threshold = self._threshold
        if current is not None:
            threshold += 0.5 * band if current == PELVIS else -0.5 * band
        if sum(forces) < threshold:
            return PELVIS
        best = max(range(len(forces)), key=forces.__getitem__)
        if current is not None and current != PELVIS:
            if forces[best] - forces[self._foot_index[current]] <= band:
                return current
        return self.feet[best]

    def _avoid_slipping(self, choice: str) -> str:
        """The paper's choice unless that foot slides: then the most loaded foot that does
        not, and with none, the IMU alone for up to `max_coast` (then the choice again; by
        default 0: at once).

        A foot slides when its horizontal force reaches the friction limit; `slip_ratio`,
        set a little below the friction coefficient, marks the feet that are there (world
        frame: the sole of a foot rolling onto its heel is tilted). Only feet carrying at
        least SLIP_MIN_SHARE of the weight are judged or taken: a lightly loaded foot's
        force ratio says nothing. The pelvis (no force sensor) is kept as the paper picks it.
        """
        if choice == PELVIS:
            self._coasted = 0.0
            return choice
        assert self._slip_ratio is not None
        minimum = SLIP_MIN_SHARE * self.weight
        standing = []
        for i, up in enumerate(self._up_force):
            self._slipping[i] = up >= minimum and self._horizontal[i] > self._slip_ratio * up
            if up >= minimum and not self._slipping[i]:
                standing.append(i)
        if self._foot_index[choice] in standing:
            self._coasted = 0.0
            return choice
        if standing:
            self._coasted = 0.0
            return self.feet[max(standing, key=self._up_force.__getitem__)]
        if self._coasted < self.spec.max_coast:
            self._coasted += self.dt
            return IMU_ONLY
        return choice

    def slipping(self) -> dict[str, bool]:
        """Which feet were taken to slide at the last update (all False without slip_ratio)."""
        return dict(zip(self.feet, self._slipping, strict=True))

    def _rolling_point(self, foot: int, wrench: np.ndarray | None, rotation: np.ndarray,
                       switched: bool) -> np.ndarray:
        """Base-frame position of the foot's centre of pressure, the reference point.

        The sole point under the centre of pressure is the one that stays put: anywhere while
        the foot is flat, the heel edge when it rolls back. Each tick the reference moves to
        the new centre of pressure along the sole, and its world position moves with it by
        the same sole displacement, so a flat foot gives the same estimate as any fixed
        point of it, and a rolling one keeps the point that touches.
        """
        sole = pin.updateFramePlacement(self._model, self._data, self._sole_ids[foot])
        cop = self._sole_cop(foot, wrench)
        if cop is None:
            cop = self._anchor
        if not switched:
            step = sole.rotation @ (cop - self._anchor)
            if not self._base_is_joint:
                step = self._base_rotation_t @ step
            self.reference_position = self.reference_position + rotation @ step
        self._anchor = cop
        point = sole.translation + sole.rotation @ cop
        if self._base_is_joint:
            return point
        return self._base_rotation_t @ (point - self._base_offset)

    def _sole_cop(self, foot: int, wrench: np.ndarray | None) -> np.ndarray | None:
        """The foot's centre of pressure in its sole frame, kept inside the sole; None while
        it carries too little for the sensor's torques to mean a place."""
        if wrench is None or wrench[2] <= self._min_cop_force:
            return None
        low, high = self._sole_box[foot]
        return np.array([np.clip(-wrench[4] / wrench[2], low[0], high[0]),
                         np.clip(wrench[3] / wrench[2], low[1], high[1]), 0.0])

    def _corner_box(self, robot: RobotModel, foot: str) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the sole corners in the sole frame (the centre of pressure stays inside)."""
        assert robot.spec is not None
        data = self._model.createData()
        pin.framesForwardKinematics(self._model, data, robot.neutral())
        sole = data.oMf[robot.frame_id(robot.spec.feet[foot].sole)]
        corners = np.array([sole.actInv(data.oMf[robot.frame_id(c)]).translation
                            for c in robot.spec.feet[foot].corners])
        return corners.min(axis=0), corners.max(axis=0)

    def _toe_in_base(self, foot: int) -> np.ndarray:
        """Toe position relative to the base link origin, base frame (FK already done)."""
        toe = pin.updateFramePlacement(self._model, self._data, self._toe_ids[foot]).translation
        if self._base_is_joint:
            return toe
        return self._base_rotation_t @ (toe - self._base_offset)
