"""Pelvis estimator: synthetic sensor data from an independent kinematic oracle, and the emulator.

The oracle builds its own pinocchio model from the URDF and generates trajectories made of
segments during which one reference point (a toe, or the pelvis) is truly stationary: the
pelvis pose follows from that point's latched world position. Its IMU readings are finite
differences of the known trajectory, its foot wrenches world-vertical loads expressed in the
sole frames.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from contactplan.control.estimator import (
    PELVIS,
    BaseEstimate,
    PelvisEstimator,
    steady_state_gain,
)
from contactplan.control.hardware import SensorData
from contactplan.model.robot import RobotModel
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import EstimatorSpec

G = 9.81
DT = 0.001
ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "atlas" / "atlas.urdf"
ROBOT_YAML = URDF.parent / "robot.yaml"


@pytest.fixture(scope="module")
def spec() -> RobotSpec:
    return RobotSpec.model_validate(yaml.safe_load(ROBOT_YAML.read_text()))


@pytest.fixture(scope="module")
def robot(spec: RobotSpec) -> RobotModel:
    return RobotModel(URDF, spec)


# --- the kinematic oracle ------------------------------------------------------------------


@dataclass(frozen=True)
class Segment:
    """A motion during which `reference` stays still; joints and base rpy move to targets."""

    reference: str  # foot name or "pelvis"
    duration: float
    joints: dict[str, float] = field(default_factory=dict)  # targets [rad]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # base roll-pitch-yaw target [rad]


@dataclass(frozen=True)
class Noise:
    accel_sigma: float = 0.0
    accel_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation_sigma: float = 0.0
    joint_sigma: float = 0.0
    force_sigma: float = 0.0


class Oracle:
    """Exact pelvis trajectory, and the sensor data a robot moving along it would produce."""

    def __init__(self, spec: RobotSpec, q0: np.ndarray, segments: list[Segment]) -> None:
        self.model = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.names = list(self.model.names[2:])
        self.spec = spec
        self.weight = float(sum(i.mass for i in self.model.inertias)) * G
        self.q0 = q0.copy()
        # per segment: start time, start joints, start rpy, end joints, end rpy, anchor point
        self.plan: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
        self.plan, self.segments = [], segments
        t, joints = 0.0, q0[7:].copy()
        rpy = pin.rpy.matrixToRpy(pin.Quaternion(q0[6], *q0[3:6]).toRotationMatrix())
        base = q0[:3].copy()
        for seg in segments:
            end = joints.copy()
            for name, value in seg.joints.items():
                end[self.names.index(name)] = value
            q = np.concatenate([base, pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs(), joints])
            anchor = base.copy() if seg.reference == PELVIS else self._toe(q, seg.reference)
            self.plan.append((t, joints, np.array(rpy), end, np.array(seg.rpy), anchor))
            t, joints, rpy = t + seg.duration, end, np.array(seg.rpy)
            base = self.pose(t - 1e-12)[0]
        self.duration = t

    def _toe(self, q: np.ndarray, foot: str) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(self.spec.feet[foot].toe)].translation.copy()

    def segment_at(self, t: float) -> int:
        starts = [p[0] for p in self.plan]
        return max(0, int(np.searchsorted(starts, t, side="right")) - 1)

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(base position, base rotation, joints) at time t."""
        k = self.segment_at(t)
        t0, j0, e0, j1, e1, anchor = self.plan[k]
        tau = np.clip((t - t0) / self.segments[k].duration, 0.0, 1.0)
        s = 0.5 - 0.5 * np.cos(np.pi * tau)  # starts and ends at rest
        joints, rotation = j0 + s * (j1 - j0), pin.rpy.rpyToMatrix(e0 + s * (e1 - e0))
        if self.segments[k].reference == PELVIS:
            return anchor.copy(), rotation, joints
        q = np.concatenate([np.zeros(3), [0.0, 0.0, 0.0, 1.0], joints])
        toe_in_base = self._toe(q, self.segments[k].reference)
        return anchor - rotation @ toe_in_base, rotation, joints

    def q(self, t: float) -> np.ndarray:
        p, r, j = self.pose(t)
        return np.concatenate([p, pin.Quaternion(r).coeffs(), j])

    def sensors(
        self,
        t: float,
        noise: Noise = Noise(),
        rng: np.random.Generator | None = None,
        loads: dict[str, float] | None = None,
    ) -> SensorData:
        """IMU from central differences of the trajectory; feet loaded as the segment says."""
        h = 1e-4
        (p_m, r_m, _), (p, r, joints), (p_p, r_p, _) = (self.pose(t + d) for d in (-h, 0.0, h))
        accel_world = (p_p - 2.0 * p + p_m) / h**2
        gyro = pin.log3(r_m.T @ r_p) / (2.0 * h)
        accel = r.T @ (accel_world - np.array([0.0, 0.0, -G])) + np.asarray(noise.accel_bias)
        if loads is None:
            ref = self.segments[self.segment_at(t)].reference
            loads = {f: (0.8 if f == ref else 0.1) for f in self.spec.feet}
        q = np.concatenate([p, pin.Quaternion(r).coeffs(), joints])
        pin.framesForwardKinematics(self.model, self.data, q)
        wrenches = {}
        for foot, share in loads.items():
            sole = self.data.oMf[self.model.getFrameId(self.spec.feet[foot].sole)].rotation
            wrenches[foot] = np.concatenate([sole.T @ [0.0, 0.0, share * self.weight], np.zeros(3)])
        quat = pin.Quaternion(r).coeffs().copy()
        if rng is not None:
            accel = accel + rng.normal(0.0, noise.accel_sigma, 3)
            tilt = pin.exp3(rng.normal(0.0, noise.orientation_sigma, 3))
            quat = pin.Quaternion(r @ tilt).coeffs().copy()
            joints = joints + rng.normal(0.0, noise.joint_sigma, joints.shape)
            for w in wrenches.values():
                w[:3] += rng.normal(0.0, noise.force_sigma, 3)
        return SensorData(
            time=t,
            q=joints,
            dq=np.zeros_like(joints),
            tau=np.zeros_like(joints),
            imu_orientation=quat,
            imu_angular_velocity=gyro,
            imu_linear_acceleration=accel,
            foot_wrench=wrenches,
        )

    def velocity(self, t: float) -> np.ndarray:
        h = 1e-5
        return (self.pose(t + h)[0] - self.pose(t - h)[0]) / (2.0 * h)


def standing_q0(robot: RobotModel) -> np.ndarray:
    """A slight crouch, soles on z = 0."""
    q = robot.neutral()
    for side in ("l", "r"):
        for joint, value in (("hpy", -0.3), ("kny", 0.6), ("aky", -0.3)):
            q[7 + robot.joint_index(f"{side}_leg_{joint}")] = value
    robot.update(q)
    q[2] = -min(robot.position(f.sole)[2] for f in robot.spec.feet.values())
    robot.update(q)
    return q


def run(
    estimator: PelvisEstimator, oracle: Oracle, noise: Noise = Noise(), seed: int | None = None
) -> tuple[list[BaseEstimate], np.ndarray, np.ndarray]:
    """Estimates, true positions and true velocities at every tick."""
    rng = None if seed is None else np.random.default_rng(seed)
    estimates, positions, velocities = [], [], []
    for k in range(round(oracle.duration / DT)):
        t = k * DT
        estimates.append(estimator.update(oracle.sensors(t, noise, rng)))
        positions.append(oracle.pose(t)[0])
        velocities.append(oracle.velocity(t))
    return estimates, np.array(positions), np.array(velocities)


def rms(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


LEFT_TOE_MOTION = [
    Segment(
        "l_foot",
        1.5,
        {"l_leg_kny": 1.1, "l_leg_hpy": -0.6, "l_leg_aky": -0.5, "r_leg_kny": 0.9},
        (0.05, 0.1, 0.15),
    ),
    Segment("l_foot", 1.0, {"l_leg_kny": 0.4, "l_leg_akx": 0.1, "back_bky": 0.2}, (-0.05, 0, 0)),
]


# --- gains ------------------------------------------------------------------------------------


@pytest.mark.parametrize("velocity_sigma", [None, 0.01])
def test_steady_state_gain_is_the_limit_of_the_kalman_recursion(velocity_sigma: float | None):
    dt, q_acc, sigma = DT, 1.0, 0.002
    a = np.array([[1.0, dt], [0.0, 1.0]])
    q = q_acc**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    h = np.eye(2) if velocity_sigma else np.array([[1.0, 0.0]])
    r = np.diag([sigma**2, velocity_sigma**2]) if velocity_sigma else np.array([[sigma**2]])
    p = np.eye(2)
    for _ in range(20000):  # time-varying filter: update, then predict
        k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
        p = a @ ((np.eye(2) - k @ h) @ p) @ a.T + q
    k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    np.testing.assert_allclose(steady_state_gain(dt, q_acc, sigma, velocity_sigma), k, rtol=1e-6)


# --- tracking -----------------------------------------------------------------------------------


def test_tracks_the_pelvis_while_a_toe_stays_fixed(robot: RobotModel, spec: RobotSpec) -> None:
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, LEFT_TOE_MOTION)
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    estimator.reset(q0)
    estimates, p_true, v_true = run(estimator, oracle)
    p_est = np.array([e.position for e in estimates])
    v_est = np.array([e.velocity for e in estimates])
    travel = np.ptp(p_true, axis=0).max()
    pos_rms, vel_rms = rms(p_est - p_true), rms(v_est - v_true)
    print(
        f"travel {travel:.3f} m, position RMS {pos_rms * 1e3:.4f} mm, "
        f"velocity RMS {vel_rms * 1e3:.3f} mm/s, peak speed {np.abs(v_true).max():.2f} m/s"
    )
    assert travel > 0.1  # the pelvis really moves
    assert {e.reference_point for e in estimates} == {"l_foot"}
    assert pos_rms < 0.5e-3
    assert vel_rms < 2e-3
    np.testing.assert_allclose(estimates[-1].q(), oracle.q(oracle.duration - DT), atol=1e-3)


def test_tracks_with_noisy_sensors(robot: RobotModel, spec: RobotSpec) -> None:
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, LEFT_TOE_MOTION)
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    estimator.reset(q0)
    noise = Noise(accel_sigma=0.1, orientation_sigma=1e-3, joint_sigma=2e-4, force_sigma=10.0)
    estimates, p_true, v_true = run(estimator, oracle, noise, seed=3)
    p_est = np.array([e.position for e in estimates])
    v_est = np.array([e.velocity for e in estimates])
    pos_rms, vel_rms = rms(p_est - p_true), rms(v_est - v_true)
    print(f"noisy: position RMS {pos_rms * 1e3:.3f} mm, velocity RMS {vel_rms * 1e3:.1f} mm/s")
    assert pos_rms < 5e-3
    assert vel_rms < 0.05


def test_imu_bias_stays_bounded_with_a_reference_point(robot: RobotModel, spec: RobotSpec) -> None:
    q0 = standing_q0(robot)
    segments = [*LEFT_TOE_MOTION, Segment(PELVIS, 1.5, {"l_leg_kny": 1.0, "r_leg_kny": 0.3})]
    oracle = Oracle(spec, q0, segments)
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    estimator.reset(q0)
    bias = (0.3, -0.2, 0.4)  # [m/s^2]: 1.1 m of drift after 4 s of pure integration
    estimates, p_true, _ = run(estimator, oracle, Noise(accel_bias=bias))
    errors = np.array([e.position for e in estimates]) - p_true
    error = np.linalg.norm(errors, axis=1)
    # at rest on the pelvis, the error settles where the bias and the correction balance,
    # x = (I - K H) (A x + B b) for each world axis, about the latched pelvis position (which
    # keeps the error the estimate had when the reference switched to the pelvis)
    k = estimator.gains[PELVIS]
    a, b = np.array([[1.0, DT], [0.0, 1.0]]), np.array([0.5 * DT**2, DT])
    settle = np.linalg.solve(np.eye(2) - (np.eye(2) - k) @ a, (np.eye(2) - k) @ b)
    bias_world = oracle.pose(oracle.duration)[1] @ np.array(bias)
    predicted = estimates[-1].reference_position - p_true[-1] + settle[0] * bias_world
    print(
        f"bias: max position error {error.max() * 1e3:.3f} mm, "
        f"final {errors[-1] * 1e3} mm, predicted {predicted * 1e3} mm"
    )
    assert [e.reference_point for e in estimates][-1] == PELVIS
    assert error.max() < 5e-3
    np.testing.assert_allclose(errors[-1], predicted, rtol=0, atol=2e-6)


# --- reference point heuristic ---------------------------------------------------------------


def test_reference_follows_the_loads_and_the_estimate_never_jumps(
    robot: RobotModel, spec: RobotSpec
) -> None:
    q0 = standing_q0(robot)
    segments = [
        Segment(PELVIS, 0.5, {"l_leg_kny": 0.9}),
        Segment("l_foot", 1.0, {"r_leg_kny": 1.2, "r_leg_hpy": -0.8}, (0.0, 0.1, 0.1)),
        Segment("r_foot", 1.0, {"l_leg_kny": 1.0, "l_leg_hpy": -0.7}, (0.0, 0.0, -0.1)),
        Segment(PELVIS, 0.5, {"r_leg_kny": 0.6}),
    ]
    oracle = Oracle(spec, q0, segments)
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    offset = np.array([0.03, -0.02, 0.01])  # a wrong initial position, kept by every latch
    estimator.reset(q0 + np.concatenate([offset, np.zeros(len(q0) - 3)]))
    estimates, p_true, _ = run(estimator, oracle)
    expected = [segments[oracle.segment_at(k * DT)].reference for k in range(len(estimates))]
    assert [e.reference_point for e in estimates] == expected
    p_est = np.array([e.position for e in estimates])
    drift = np.linalg.norm(p_est - p_true - offset, axis=1)
    steps = np.linalg.norm(np.diff(p_est, axis=0), axis=1)
    switches = [k for k in range(1, len(expected)) if expected[k] != expected[k - 1]]
    print(
        f"switch ticks {switches}, max drift {drift.max() * 1e3:.4f} mm, "
        f"max step at a switch {max(steps[k - 1] for k in switches) * 1e6:.2f} um"
    )
    assert len(switches) == 3
    assert drift.max() < 0.5e-3  # the estimate carries the initial offset: no re-anchoring
    assert max(steps[k - 1] for k in switches) < 1e-5  # at rest at a switch: no jump
    for k in [0, *switches]:  # each reference is latched where the estimate puts it
        anchor = oracle.plan[oracle.segment_at(k * DT)][5]  # the point's true world position
        np.testing.assert_allclose(estimates[k].reference_position - anchor, offset, atol=5e-6)


def test_upward_forces_use_the_foot_orientation(robot: RobotModel, spec: RobotSpec) -> None:
    """Pitched feet: the sole-frame normal forces would pick the other point than world z."""
    q0 = standing_q0(robot)
    q0[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.5, 0.0)).coeffs()
    oracle = Oracle(spec, q0, [Segment(PELVIS, 0.1)])
    w = oracle.weight
    model, data = oracle.model, oracle.data
    pin.framesForwardKinematics(model, data, q0)

    def sensors(world_forces: dict[str, np.ndarray]) -> SensorData:
        s = oracle.sensors(0.0, loads={})
        for foot, force in world_forces.items():
            sole = data.oMf[model.getFrameId(spec.feet[foot].sole)].rotation
            s.foot_wrench[foot] = np.concatenate([sole.T @ force, np.zeros(3)])
        return s

    cases = [  # world forces on (l_foot, r_foot) in weights -> expected reference
        (([0.9, 0.0, 0.2], [0.0, 0.0, 0.4]), "r_foot"),  # sole fz: left 0.61 W > right 0.35 W
        (([0.0, 0.0, 0.4], [0.9, 0.0, 0.2]), "l_foot"),
        (([0.6, 0.0, 0.2], [0.6, 0.0, 0.2]), PELVIS),  # sole fz total 0.93 W, world z 0.4 W
        (([0.0, 0.0, 0.1], [0.0, 0.0, 0.45]), "r_foot"),
        (([0.0, 0.0, 0.2], [0.0, 0.0, 0.25]), PELVIS),
    ]
    for (left, right), expected in cases:
        estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
        estimator.reset(q0)
        s = sensors({"l_foot": w * np.array(left), "r_foot": w * np.array(right)})
        sole_fz = sum(wr[2] for wr in s.foot_wrench.values())
        assert estimator.update(s).reference_point == expected, (left, right, sole_fz / w)
        ups = estimator.upward_forces()
        np.testing.assert_allclose(
            [ups["l_foot"], ups["r_foot"]], [w * left[2], w * right[2]], rtol=1e-9
        )


def test_hysteresis_band_and_the_papers_exact_rule(robot: RobotModel, spec: RobotSpec) -> None:
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, [Segment(PELVIS, 0.1)])
    shares = [
        (0.5, 0.3),
        (0.3, 0.5),
        (0.38, 0.40),
        (0.40, 0.38),
        (0.2, 0.28),
        (0.1, 0.1),
        (0.25, 0.26),
        (0.25, 0.235),
    ]
    paper = ["l_foot", "r_foot", "r_foot", "l_foot", PELVIS, PELVIS, "r_foot", PELVIS]
    banded = ["l_foot", "r_foot", "r_foot", "r_foot", "r_foot", PELVIS, PELVIS, PELVIS]
    for hysteresis, expected in ((0.0, paper), (0.05, banded)):
        estimator = PelvisEstimator(robot, EstimatorSpec(reference_hysteresis=hysteresis), DT)
        estimator.reset(q0)
        got = []
        for left, right in shares:
            s = oracle.sensors(0.0, loads={"l_foot": left, "r_foot": right})
            got.append(estimator.update(s).reference_point)
        assert got == expected, hysteresis


# --- sliding feet (slip_ratio) -----------------------------------------------------------------


def _pushed_feet(oracle: Oracle, t: float, forces: dict[str, tuple[float, float]]
                 ) -> SensorData:
    """Sensors at t with each foot's world force (horizontal along x, vertical), in weights."""
    s = oracle.sensors(t, loads={})
    q = oracle.q(t)
    pin.framesForwardKinematics(oracle.model, oracle.data, q)
    for foot, (horizontal, vertical) in forces.items():
        sole = oracle.data.oMf[oracle.model.getFrameId(oracle.spec.feet[foot].sole)].rotation
        world = oracle.weight * np.array([horizontal, 0.0, vertical])
        s.foot_wrench[foot] = np.concatenate([sole.T @ world, np.zeros(3)])
    return s


def test_a_sliding_foot_is_not_taken_as_the_reference(robot: RobotModel, spec: RobotSpec
                                                       ) -> None:
    """The right foot carries the most but is pushed at its friction limit and slides (the
    oracle keeps the left toe still, so the right foot travels with the moving legs); the
    paper's rule latches it and errs by its travel, slip_ratio takes the left foot."""
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, LEFT_TOE_MOTION)
    forces = {"r_foot": (0.55, 0.65), "l_foot": (0.03, 0.3)}  # r: 0.85 of its load
    ticks = round(oracle.duration / DT)
    toe = oracle.model.getFrameId(spec.feet["r_foot"].toe)
    pin.framesForwardKinematics(oracle.model, oracle.data, oracle.q(0.0))
    start = oracle.data.oMf[toe].translation.copy()
    pin.framesForwardKinematics(oracle.model, oracle.data, oracle.q(oracle.duration - DT))
    slide = float(np.linalg.norm(oracle.data.oMf[toe].translation - start))
    errors, refs = {}, {}
    for ratio in (None, 0.7):
        estimator = PelvisEstimator(robot, EstimatorSpec(slip_ratio=ratio), DT)
        estimator.reset(q0)
        got = [estimator.update(_pushed_feet(oracle, k * DT, forces)) for k in range(ticks)]
        truth = np.array([oracle.pose(k * DT)[0] for k in range(ticks)])
        errors[ratio] = np.linalg.norm(np.array([e.position for e in got]) - truth, axis=1)
        refs[ratio] = {e.reference_point for e in got}
        assert estimator.slipping() == {"l_foot": False, "r_foot": ratio is not None}
    print(f"right toe slides {slide * 100:.1f} cm; final error: paper's rule "
          f"{errors[None][-1] * 100:.2f} cm, slip_ratio 0.7 {errors[0.7][-1] * 1e3:.3f} mm")
    assert slide > 0.05
    assert refs[None] == {"r_foot"} and refs[0.7] == {"l_foot"}
    assert errors[None][-1] > 0.5 * slide
    assert errors[0.7].max() < 0.5e-3


def test_with_every_foot_sliding_the_imu_carries_the_estimate_for_max_coast(
        robot: RobotModel, spec: RobotSpec) -> None:
    """Both feet at their friction limit: no reference point for max_coast, the IMU alone
    predicts (exact here: a noise-free IMU), then the most loaded foot again."""
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, LEFT_TOE_MOTION)
    forces = {"r_foot": (0.5, 0.6), "l_foot": (0.3, 0.35)}
    coast = 0.2
    estimator = PelvisEstimator(robot, EstimatorSpec(slip_ratio=0.7, max_coast=coast), DT)
    estimator.reset(q0)
    ticks = round(0.6 / DT)
    got = [estimator.update(_pushed_feet(oracle, k * DT, forces)) for k in range(ticks)]
    names = [e.reference_point for e in got]
    coasting = round(coast / DT)
    assert names[:coasting] == ["imu"] * coasting
    assert set(names[coasting:]) == {"r_foot"}
    truth = np.array([oracle.pose(k * DT)[0] for k in range(coasting)])
    drift = np.linalg.norm(np.array([e.position for e in got[:coasting]]) - truth, axis=1)
    assert drift.max() < 1e-4
    # the foot taken after the coast is latched where the estimate is: no jump
    step = np.linalg.norm(got[coasting].position - got[coasting - 1].position)
    assert step < 1e-3


def test_slip_ratio_leaves_the_pelvis_reference_and_unslipping_feet_alone(
        robot: RobotModel, spec: RobotSpec) -> None:
    """Feet well inside friction, or carrying too little to judge: the paper's choice."""
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, [Segment(PELVIS, 0.1)])
    cases = [
        ({"r_foot": (0.1, 0.6), "l_foot": (0.0, 0.3)}, "r_foot"),  # no slip
        ({"r_foot": (0.03, 0.04), "l_foot": (0.02, 0.02)}, PELVIS),  # seated: paper's pelvis
        ({"r_foot": (0.5, 0.6), "l_foot": (0.03, 0.03)}, "r_foot"),  # no other: no coast
    ]
    for forces, expected in cases:
        estimator = PelvisEstimator(robot, EstimatorSpec(slip_ratio=0.7), DT)
        estimator.reset(q0)
        assert estimator.update(_pushed_feet(oracle, 0.0, forces)).reference_point == expected
    coasting = PelvisEstimator(robot, EstimatorSpec(slip_ratio=0.7, max_coast=0.1), DT)
    coasting.reset(q0)
    sliding = {"r_foot": (0.5, 0.6), "l_foot": (0.03, 0.03)}  # the other under 5 % W
    assert coasting.update(_pushed_feet(oracle, 0.0, sliding)).reference_point == "imu"


def test_update_time(robot: RobotModel, spec: RobotSpec) -> None:
    """Report only: the estimator runs once per 1 kHz tick (target <= 50 us)."""
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, LEFT_TOE_MOTION)
    data = [oracle.sensors(k * DT) for k in range(200)]
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    estimator.reset(q0)
    times = []
    for _ in range(10):
        for s in data:
            t0 = time.perf_counter()
            estimator.update(s)
            times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    print(f"update: median {np.median(us):.1f} us, p99 {np.percentile(us, 99):.1f} us")
    assert np.median(us) < 1000.0  # a whole control period would be broken


# --- in the emulator ---------------------------------------------------------------------------


def test_atlas_squatting_in_the_emulator(robot: RobotModel, spec: RobotSpec) -> None:
    """Ground truth vs estimate while PD servos bend the legs (measured sensors, with noise)."""
    try:
        from contactplan.emulator import Emulator, SensorNoise
        from contactplan.spec.environment import EnvironmentSpec, GroundSpec
    except ImportError as exc:  # the emulator is a sibling module, written separately
        pytest.skip(f"emulator not importable: {exc}")
    q0 = standing_q0(robot)
    gains = robot.servo_gains()
    corners = [c for f in spec.feet.values() for c in f.corners]
    robot.update(q0)
    xy = np.array([robot.position(c)[:2] for c in corners])
    balance = np.vstack([np.ones(len(corners)), xy.T])
    weight = robot.mass * G
    fz = np.linalg.lstsq(balance, weight * np.array([1.0, *robot.com()[:2]]), rcond=None)[0]
    assert np.all(fz > 0.0)
    tau = robot.gravity(q0).copy()
    for c, f in zip(corners, fz, strict=True):
        tau -= robot.jacobian(c)[:3].T @ np.array([0.0, 0.0, f])
    tau_ff = tau[6:]
    knees = [robot.joint_index(f"{s}_leg_{j}") for s in "lr" for j in ("hpy", "kny", "aky")]
    bend = np.zeros(robot.nj)
    bend[knees] = [-0.15, 0.3, -0.15] * 2  # lowers the pelvis by about 4 cm
    noise = SensorNoise(
        imu_orientation_sigma=5e-4,
        imu_accel_sigma=0.05,
        imu_accel_bias=(0.05, -0.05, 0.1),
        joint_position_sigma=1e-4,
        foot_force_sigma=5.0,
    )
    flat = EnvironmentSpec(name="flat", ground=GroundSpec(height=0.0, friction=0.8))
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    estimator.reset(q0)
    errors, refs, heights = [], [], []
    with Emulator(spec, flat, q0, urdf=URDF, noise=noise, seed=1) as emu:
        for k in range(2000):
            s = min(1.0, k / 1500.0)
            target = q0[7:] + (0.5 - 0.5 * np.cos(np.pi * s)) * bend
            data = emu.read()
            estimate = estimator.update(data)
            truth = emu.truth()
            errors.append(np.linalg.norm(estimate.position - truth.position))
            heights.append(truth.position[2])
            refs.append(estimate.reference_point)
            emu.write(tau_ff + gains.kp * (target - data.q) - gains.kd * data.dq)
            emu.step()
    errors_mm = np.array(errors) * 1e3
    first_toe = next(k for k, r in enumerate(refs) if r != PELVIS)
    drop = heights[0] - heights[-1]
    print(
        f"emulator: pelvis drop {drop * 1e3:.1f} mm, estimate error max {errors_mm.max():.2f} "
        f"mm, RMS {np.sqrt(np.mean(errors_mm**2)):.2f} mm, references {sorted(set(refs))}, "
        f"first toe at tick {first_toe}"
    )
    assert drop > 0.02  # the pelvis really moved
    # the first ticks, before the contacts load, are on the pelvis; standing: always a toe
    assert set(refs[100:]) <= set(spec.feet)
    assert errors_mm.max() < 5.0  # the brief asks < 20 mm; measured < 1 mm


def _heel_roll(robot: RobotModel, spec: RobotSpec, angle: float, duration: float):
    """Oracle: the whole robot, joints frozen, rolls back about its left heel edge by `angle`
    (the toe lifts); the left foot carries the weight at its heel (the centre of pressure)."""
    model = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    data = model.createData()
    weight = float(sum(i.mass for i in model.inertias)) * G
    q0 = standing_q0(robot)
    pin.framesForwardKinematics(model, data, q0)
    foot = spec.feet["l_foot"]
    sole0 = data.oMf[model.getFrameId(foot.sole)]
    corners = [sole0.actInv(data.oMf[model.getFrameId(c)]).translation for c in foot.corners]
    back = min(c[0] for c in corners)
    heel = sole0.act(np.array([back, 0.0, 0.0]))
    lateral = sole0.rotation[:, 1]
    base0, rot0 = q0[:3].copy(), pin.Quaternion(q0[6], *q0[3:6]).toRotationMatrix()

    def pose(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / duration, 0.0, 1.0))
        turn = pin.exp3(-angle * s * lateral)  # toe up
        return heel + turn @ (base0 - heel), turn @ rot0

    def sensors(t: float) -> SensorData:
        h = 1e-4
        (p_m, r_m), (p, r), (p_p, r_p) = (pose(t + d) for d in (-h, 0.0, h))
        accel = r.T @ ((p_p - 2.0 * p + p_m) / h**2 + np.array([0.0, 0.0, G]))
        q = np.concatenate([p, pin.Quaternion(r).coeffs(), q0[7:]])
        pin.framesForwardKinematics(model, data, q)
        sole = data.oMf[model.getFrameId(foot.sole)]
        force = sole.rotation.T @ [0.0, 0.0, weight]
        torque = np.cross([back, 0.0, 0.0], force)  # the load acts at the heel
        wrenches = {"l_foot": np.concatenate([force, torque]), "r_foot": np.zeros(6)}
        return SensorData(time=t, q=q0[7:].copy(), dq=np.zeros(len(q0) - 7),
                          tau=np.zeros(len(q0) - 7), imu_orientation=pin.Quaternion(r).coeffs(),
                          imu_angular_velocity=pin.log3(r_m.T @ r_p) / (2.0 * h),
                          imu_linear_acceleration=accel, foot_wrench=wrenches)

    return q0, pose, sensors


@pytest.mark.parametrize("foot_point", ["toe", "center_of_pressure"])
def test_a_foot_rolling_onto_its_heel(robot: RobotModel, spec: RobotSpec, foot_point: str) -> None:
    """The toe leaves the ground when the foot rolls back: the toe model is then wrong by the
    toe's rise, the centre-of-pressure model keeps the heel, which is where the load is."""
    angle, duration = 0.2, 1.0
    q0, pose, sensors = _heel_roll(robot, spec, angle, duration)
    estimator = PelvisEstimator(robot, EstimatorSpec(foot_point=foot_point), DT)
    estimator.reset(q0)
    errors = []
    for k in range(int(1.5 * duration / DT)):
        t = k * DT
        estimate = estimator.update(sensors(t))
        errors.append(np.linalg.norm(estimate.position - pose(t)[0]))
    assert estimate.reference_point == "l_foot"
    final = errors[-1]
    if foot_point == "toe":
        assert final > 0.03  # the toe rose ~5 cm and the estimate went down with it
    else:
        assert max(errors) < 2e-3


def test_sole_positions_are_where_the_oracle_has_the_soles(robot: RobotModel,
                                                           spec: RobotSpec) -> None:
    """The estimated soles (estimated base, IMU orientation, measured joints) against the
    oracle's own forward kinematics, at the end of a motion with the body tilting."""
    q0 = standing_q0(robot)
    oracle = Oracle(spec, q0, LEFT_TOE_MOTION)
    estimator = PelvisEstimator(robot, EstimatorSpec(), DT)
    estimator.reset(q0)
    run(estimator, oracle)
    t = (round(oracle.duration / DT) - 1) * DT
    pin.framesForwardKinematics(oracle.model, oracle.data, oracle.q(t))
    soles = estimator.sole_positions()
    assert set(soles) == set(spec.feet)
    for foot, feet_spec in spec.feet.items():
        truth = oracle.data.oMf[oracle.model.getFrameId(feet_spec.sole)].translation
        np.testing.assert_allclose(soles[foot], truth, atol=1e-3)
    # the right sole moved during the motion: the test sees a moving foot, not only the start
    pin.framesForwardKinematics(oracle.model, oracle.data, q0)
    start = oracle.data.oMf[oracle.model.getFrameId(spec.feet["r_foot"].sole)].translation
    assert np.linalg.norm(soles["r_foot"] - start) > 0.01
