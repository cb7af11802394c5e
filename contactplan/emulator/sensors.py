"""Sensor models: contact forces as a sole F/T sensor sees them, and a noisy pelvis IMU.

The emulator knows the true state; these models turn it into what hardware would report,
so the controller and estimator are exercised on measurements, not on ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactplan.emulator.geometry import cross, quat_from_rotvec, quat_multiply

GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class SensorNoise:
    """Gaussian white noise (sigma) and constant bias per sensor channel; zero by default."""

    imu_orientation_sigma: float = 0.0  # [rad] rotation-vector noise, pelvis frame
    imu_gyro_sigma: float = 0.0  # [rad/s]
    imu_gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad/s]
    imu_accel_sigma: float = 0.0  # [m/s^2]
    imu_accel_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m/s^2]
    joint_position_sigma: float = 0.0  # [rad]
    joint_velocity_sigma: float = 0.0  # [rad/s]
    joint_torque_sigma: float = 0.0  # [N m]
    foot_force_sigma: float = 0.0  # [N], each force axis
    foot_torque_sigma: float = 0.0  # [N m], each torque axis


class ImuModel:
    """Pelvis IMU at the base link origin.

    The linear acceleration is the finite difference of the base-origin velocity over one
    physics step (exact for Bullet's semi-implicit integrator), minus gravity, in the pelvis
    frame: what an accelerometer measures (+9.81 up at rest, 0 in free fall).
    """

    def __init__(self, noise: SensorNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self._velocity: np.ndarray | None = None
        self.acceleration = np.zeros(3)  # world frame, of the base origin
        self._gyro_bias = np.asarray(noise.imu_gyro_bias)  # converted once, added every read
        self._accel_bias = np.asarray(noise.imu_accel_bias)

    def update(self, velocity_world: np.ndarray, dt: float) -> None:
        """Call after every physics step with the new base-origin velocity."""
        if self._velocity is not None:
            self.acceleration = (velocity_world - self._velocity) / dt
        self._velocity = velocity_world.copy()

    def measure(
        self, orientation: np.ndarray, rotation: np.ndarray, omega_world: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(quaternion xyzw, gyro in pelvis frame, proper acceleration in pelvis frame)."""
        n = self.noise
        quat = orientation.copy()
        if n.imu_orientation_sigma > 0.0:
            quat = quat_multiply(
                quat, quat_from_rotvec(self.rng.normal(0.0, n.imu_orientation_sigma, 3))
            )
            quat /= np.linalg.norm(quat)
        gyro = rotation.T @ omega_world + self._gyro_bias
        accel = rotation.T @ (self.acceleration - GRAVITY) + self._accel_bias
        if n.imu_gyro_sigma > 0.0:
            gyro = gyro + self.rng.normal(0.0, n.imu_gyro_sigma, 3)
        if n.imu_accel_sigma > 0.0:
            accel = accel + self.rng.normal(0.0, n.imu_accel_sigma, 3)
        return quat, gyro, accel


@dataclass
class ContactSet:
    """All contact points between the robot and the environment at one instant.

    `force` is the total force the environment applies on the robot at each point: normal
    plus both friction directions (getContactPoints fields 9-13 with the robot as body A).
    """

    link: np.ndarray  # (N,) PyBullet link index on the robot
    body: np.ndarray  # (N,) environment body id
    position: np.ndarray  # (N, 3) point on the robot, world frame
    normal_force: np.ndarray  # (N,) [N]
    force: np.ndarray  # (N, 3) world frame [N]

    @classmethod
    def from_points(cls, points: tuple, environment: dict[int, str]) -> ContactSet:
        """From `getContactPoints(bodyA=robot)`; robot self-contacts are dropped."""
        rows = [cp for cp in points if cp[2] in environment]
        if not rows:
            empty = np.zeros((0, 3))
            return cls(np.zeros(0, int), np.zeros(0, int), empty, np.zeros(0), empty.copy())
        a = np.array(
            [
                (*cp[5], *cp[7], cp[9], cp[10], *cp[11], cp[12], *cp[13], cp[3], cp[2])
                for cp in rows
            ],
            dtype=float,
        )
        normal_force = a[:, 6]
        force = (
            normal_force[:, None] * a[:, 3:6] + a[:, 7:8] * a[:, 8:11] + a[:, 11:12] * a[:, 12:15]
        )
        return cls(a[:, 15].astype(int), a[:, 16].astype(int), a[:, 0:3], normal_force, force)

    def wrenches(
        self, group_of_link: dict[int, int], origins: np.ndarray, rotations: np.ndarray
    ) -> np.ndarray:
        """(K, 6) [f, tau] on each link group k about origins[k], in the frame rotations[k].

        `group_of_link` maps a robot link index to its group (a foot); other links are ignored.
        """
        select = np.zeros((len(origins), len(self.link)))
        for i, link in enumerate(self.link.tolist()):
            k = group_of_link.get(link)
            if k is not None:
                select[k, i] = 1.0
        f = select @ self.force
        tau = select @ cross(self.position, self.force) - cross(origins, f)
        # Row vectors times R are R^T v: world -> sensor frame, for f and tau at once.
        wrench = np.empty((len(origins), 2, 3))  # np.stack([f, tau], axis=1), cheaper
        wrench[:, 0] = f
        wrench[:, 1] = tau
        return (wrench @ rotations).reshape(len(origins), 6)
