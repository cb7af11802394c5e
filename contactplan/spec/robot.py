"""The robot file (`robots/<name>/robot.yaml`): which URDF, which named points, which gains.

The URDF carries kinematics, inertia, limits and collision shapes; this file names the frames
a task may refer to, so task files never mention URDF internals.
"""

from __future__ import annotations

from pydantic import Field

from contactplan.spec.base import Name, NonNegative, Positive, Spec


class FootSpec(Spec):
    """A foot: a planar contact body with a force/torque sensor."""

    link: str = Field(description="URDF link carrying the foot's force/torque sensor")
    sole: str = Field(description="URDF frame at the sole centre, z along the sole normal")
    toe: str = Field(description="URDF frame at the toe tip on the sole (estimator reference)")
    corners: list[str] = Field(
        min_length=3, description="URDF frames at the sole corners; planar contact forces act here"
    )


class ServoGroupSpec(Spec):
    """Servo gains for the joints whose names match `joints` (a regular expression)."""

    joints: str = Field(description="regular expression matched against whole joint names")
    kp: NonNegative = Field(description="position gain [N m/rad]")
    kd: NonNegative = Field(description="velocity gain [N m s/rad]")
    kf: NonNegative = Field(0.0, description="torque feedback gain [-] (0: pure PD)")


class RobotSpec(Spec):
    """A robot: its URDF, named points, feet, hands, sensors and servo gains."""

    name: Name = Field(description="robot name")
    urdf: str = Field(description="URDF path, relative to this file")
    base_link: str = Field(description="floating-base link (carries the IMU)")
    torso_link: str = Field(description="link whose orientation the torso task controls")
    points: dict[Name, str] = Field(
        description="named robot points a task may use -> URDF frame names"
    )
    feet: dict[Name, FootSpec] = Field(description="feet (planar contacts, F/T sensors)")
    hands: dict[Name, str] = Field(default_factory=dict, description="hand name -> URDF frame")
    servo: list[ServoGroupSpec] = Field(
        min_length=1, description="servo gain groups; the first group matching a joint wins"
    )
    soft_touchdown_kf: Positive = Field(
        0.3, lt=1.0,
        description="ankle torque-feedback gain Kf used during a soft touchdown [-]; below 1 "
        "so the torque loop on the measured torque stays stable",
    )
