"""The robot file (`robots/<name>/robot.yaml`): which URDF, which named points, which gains.

The URDF carries kinematics, inertia, limits and collision shapes; this file names the frames
a task may refer to, so task files never mention URDF internals.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from contactplan.spec.base import Name, NonNegative, Positive, PositiveVec3, Spec, Vec3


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


class UrdfPackageSpec(Spec):
    """A URDF shipped inside an installed Python package (e.g. a `*_description` wheel)."""

    package: str = Field(
        min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$",
        description="import name of the package (e.g. `my_robot_description`, not the pip name)",
    )
    path: str = Field(min_length=1, description="URDF path inside the package directory")


class FrameSpec(Spec):
    """A frame the URDF lacks (a sole centre, a toe tip), fixed to one of its links."""

    parent: str = Field(description="URDF link the frame is welded to")
    xyz: Vec3 = Field((0.0, 0.0, 0.0), description="origin in the parent link frame [m]")
    rpy: Vec3 = Field((0.0, 0.0, 0.0), description="roll, pitch, yaw in the parent frame [rad]")


class CollisionShapeSpec(Spec):
    """A primitive collision shape on a link, in the link frame."""

    shape: Literal["box", "sphere", "cylinder", "capsule"] = Field(description="primitive")
    size: PositiveVec3 | None = Field(None, description="box full extents [m] (x, y, z)")
    radius: Positive | None = Field(None, description="sphere, cylinder or capsule radius [m]")
    length: Positive | None = Field(
        None, description="cylinder or capsule length along its z axis [m] (capsule: between "
        "the centres of its end spheres)")
    xyz: Vec3 = Field((0.0, 0.0, 0.0), description="shape centre in the link frame [m]")
    rpy: Vec3 = Field((0.0, 0.0, 0.0), description="shape orientation in the link frame [rad]")

    @model_validator(mode="after")
    def _dimensions_match_shape(self) -> CollisionShapeSpec:
        need = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length"),
                "capsule": ("radius", "length")}
        for field in need[self.shape]:
            if getattr(self, field) is None:
                raise ValueError(f"a {self.shape} needs '{field}'")
        return self


class CollisionSpec(Spec):
    """Primitive collision shapes replacing the URDF's own (meshes a simulator cannot use,
    or contact geometry that chatters, such as a flat box sole on a plane)."""

    replace: Literal["all", "listed"] = Field(
        "all", description="`all`: drop every collision element of the URDF; `listed`: only "
        "those of the links listed here")
    links: dict[str, list[CollisionShapeSpec]] = Field(
        description="URDF link -> its collision shapes")


class RobotSpec(Spec):
    """A robot: its URDF, named points, feet, hands, sensors and servo gains."""

    name: Name = Field(description="robot name")
    urdf: str | UrdfPackageSpec = Field(
        description="URDF path relative to this file, or `{package, path}` for a URDF inside "
        "an installed Python package; `package://` mesh paths are resolved either way")
    fixed_joints: list[str] = Field(
        default_factory=list,
        description="regular expressions of URDF joints to weld at zero (fingers, grippers "
        "the behaviour does not use); their mimic joints must be welded too")
    frames: dict[Name, FrameSpec] = Field(
        default_factory=dict,
        description="frames added to the URDF (name -> parent link and placement), usable "
        "wherever a URDF frame is expected below")
    collision: CollisionSpec | None = Field(
        None, description="primitive collision shapes replacing the URDF's (planner and "
        "simulator both use them)")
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
