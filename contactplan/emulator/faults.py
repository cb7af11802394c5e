"""Injected faults: concrete model, environment, sensor and event errors for one emulator run.

These are *drawn values*, not distributions (`contactplan.campaign.draw` turns a campaign file
and a seed into them). The emulator applies them to its own physics only: the controller's
model, the plan and the environment file stay nominal, so the controller meets the errors
through its sensors, as it would on hardware. An empty `Faults()` changes nothing.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from contactplan.emulator.sensors import SensorNoise

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class InertiaError:
    """A link's true mass is `mass_scale` times the URDF's (inertia scaled alike), its centre of
    mass `com_offset` away from the URDF's, in the link frame [m]."""

    mass_scale: float = 1.0
    com_offset: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Placement:
    """An environment body really sits `offset` [m] from its file position, turned by `yaw`
    [rad] about the vertical through its centre."""

    offset: Vec3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0


@dataclass(frozen=True)
class Push:
    """A constant world-frame force [N] at a link's centre of mass for `duration` [s]."""

    time: float
    duration: float
    force: Vec3
    link: str | None = None  # default: the robot's torso link


@dataclass(frozen=True)
class FrictionPatch:
    """A thin low-friction pad 1 mm proud of the top face of `body` (or of the ground).

    `center` is in the body's frame (x, y from its centre; the ground's: world x, y), `size`
    its extents along the body's x and y [m]. It moves with the body's placement error and
    counts as part of that body in contacts and success checks.
    """

    body: str
    center: tuple[float, float]
    size: tuple[float, float]
    friction: float


@dataclass(frozen=True)
class ContactLoss:
    """Collisions between a robot point's rigid body and an environment body are switched off
    for `duration` [s] from `time`: the contact vanishes and comes back."""

    point: str  # robot point or foot name of robot.yaml
    body: str
    time: float
    duration: float


@dataclass(frozen=True)
class Faults:
    """Everything injected into one run; the defaults inject nothing."""

    inertia: dict[str, InertiaError] = field(default_factory=dict)  # URDF link -> error
    joint_friction: dict[str, float] = field(default_factory=dict)  # joint -> Coulomb [N m]
    joint_damping: dict[str, float] = field(default_factory=dict)  # joint -> extra [N m s/rad]
    body_friction: dict[str, float] = field(default_factory=dict)  # environment body -> mu
    placement: dict[str, Placement] = field(default_factory=dict)  # environment body -> error
    noise: SensorNoise | None = None
    latency_ticks: int = 0
    pushes: list[Push] = field(default_factory=list)
    patches: list[FrictionPatch] = field(default_factory=list)
    contact_losses: list[ContactLoss] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (for logs and campaign reports)."""
        return dataclasses.asdict(self)


def write_perturbed_urdf(source: Path, errors: dict[str, InertiaError], target: Path) -> Path:
    """Copy a URDF with the inertial errors applied to `target`; relative mesh paths are made
    absolute so the copy loads from anywhere. Unknown link names are an error."""
    tree = ET.parse(source)
    root = tree.getroot()
    links = {link.get("name"): link for link in root.iter("link")}
    unknown = sorted(set(errors) - set(links))
    if unknown:
        raise ValueError(f"inertia errors for links not in {source.name}: {unknown}")
    for name, error in errors.items():
        inertial = links[name].find("inertial")
        if inertial is None:
            raise ValueError(f"link '{name}' has no <inertial> to perturb")
        mass = inertial.find("mass")
        if mass is None:
            raise ValueError(f"link '{name}' has no <mass>")
        mass.set("value", repr(float(mass.get("value", "0")) * error.mass_scale))
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                if key in inertia.attrib:
                    inertia.set(key, repr(float(inertia.get(key, "0")) * error.mass_scale))
        origin = inertial.find("origin")
        if origin is None:
            origin = ET.SubElement(inertial, "origin")
        xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        origin.set("xyz", " ".join(repr(a + b) for a, b in zip(xyz, error.com_offset, strict=True)))
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename and "://" not in filename and not Path(filename).is_absolute():
            mesh.set("filename", str((source.parent / filename).resolve()))
    tree.write(target)
    return target
