"""Names and limits read from a URDF, enough to cross-check the user's files.

The spec layer deliberately avoids the kinematics libraries: a plain XML read tells which
links, frames and joints exist, so `contactplan check` is quick and its errors are clear.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class JointInfo:
    name: str
    kind: str
    parent: str
    child: str
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None


@dataclass
class UrdfInfo:
    """What a URDF declares: links (fixed frames are links too) and joints."""

    path: Path
    robot_name: str
    links: list[str] = field(default_factory=list)
    joints: list[JointInfo] = field(default_factory=list)

    @property
    def actuated(self) -> list[JointInfo]:
        return [j for j in self.joints if j.kind in ("revolute", "prismatic", "continuous")]


def _float(element: ET.Element | None, key: str) -> float | None:
    if element is None or element.get(key) is None:
        return None
    return float(element.get(key, "nan"))


def read_urdf(path: Path) -> UrdfInfo:
    """Parse a URDF's link and joint declarations (raises ValueError on a malformed file)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"malformed URDF XML: {exc}") from None
    if root.tag != "robot":
        raise ValueError("not a URDF (root element is not <robot>)")
    info = UrdfInfo(path, root.get("name", ""))
    info.links = [link.get("name", "") for link in root.findall("link")]
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        parent = joint.find("parent")
        child = joint.find("child")
        info.joints.append(
            JointInfo(
                name=joint.get("name", ""),
                kind=joint.get("type", ""),
                parent=parent.get("link", "") if parent is not None else "",
                child=child.get("link", "") if child is not None else "",
                lower=_float(limit, "lower"),
                upper=_float(limit, "upper"),
                effort=_float(limit, "effort"),
                velocity=_float(limit, "velocity"),
            )
        )
    return info
