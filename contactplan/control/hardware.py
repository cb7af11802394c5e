"""The boundary between the controller and a robot: sensors in, joint torques out.

The controller only ever talks to a `Hardware`; the PyBullet emulator implements it, and a
real robot driver could replace the emulator without touching the controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class SensorData:
    """What the robot measures at one tick (never ground truth)."""

    time: float
    q: np.ndarray  # joint positions [rad], in `Hardware.joint_names` order
    dq: np.ndarray  # joint velocities [rad/s]
    tau: np.ndarray  # measured joint torques [N m]
    imu_orientation: np.ndarray  # pelvis orientation in the world, quaternion [qx, qy, qz, qw]
    imu_angular_velocity: np.ndarray  # pelvis angular velocity, pelvis frame [rad/s]
    imu_linear_acceleration: np.ndarray  # proper acceleration, pelvis frame [m/s^2]
    # foot name -> 6-vector [fx, fy, fz, tx, ty, tz]: wrench the environment applies to the
    # foot, in the foot's sensor frame (the sole frame of robot.yaml).
    foot_wrench: dict[str, np.ndarray] = field(default_factory=dict)


class Hardware(Protocol):
    """A robot that can be read and commanded once per control tick."""

    joint_names: list[str]
    dt: float

    def read(self) -> SensorData:
        """Sample every sensor now."""
        ...

    def write(self, torques: np.ndarray) -> None:
        """Command joint torques [N m] (clipped by the hardware to its effort limits)."""
        ...

    def step(self) -> None:
        """Advance to the next control tick (the emulator integrates physics here)."""
        ...
