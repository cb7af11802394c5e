"""Write `robots/atlas/atlas.urdf` from the Atlas figures file plus our own collision design.

Kinematics, masses, inertias and joint limits are copied number for number from the figures
YAML (public Drake Atlas v5 figures); the collision primitives and the named contact frames
are this project's design, defined below so that the URDF is reproducible:

    python tools/make_atlas_urdf.py /work/shared/reference/atlas_v5_figures.yaml \
        robots/atlas/atlas.urdf

The output is committed; nothing at run time needs this script. See `docs/robot-atlas.md`.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

Vec = tuple[float, float, float]

# ---------------------------------------------------------------------------------------------
# Collision design (metres, in each link's own frame; the same shapes are the visuals).
# ---------------------------------------------------------------------------------------------
PELVIS_BOX = ((0.0, 0.0, -0.035), (0.24, 0.30, 0.23))  # centre, size: z in [-0.15, 0.08]
# The torso is two boxes: the chest (front, up to the neck) and the backpack behind it, whose
# top is at shoulder height. One 0.40 m deep box to the neck put the back edge of a torso
# leaning on a bar 8 cm higher than the real robot's and would not pass under a cab roof rail.
TORSO_BOX = ((0.065, 0.0, 0.35), (0.23, 0.40, 0.66))  # chest: x in [-0.05, 0.18], z in [0.02, 0.68]
BACKPACK_BOX = ((-0.135, 0.0, 0.285), (0.17, 0.40, 0.53))  # x in [-0.22, -0.05], z in [0.02, 0.55]
HEAD_BOX = ((-0.03, 0.0, 0.03), (0.18, 0.18, 0.20))
SHOULDER_SPHERE_R = 0.10  # actuator housing at the shoulder roll joint (scap origin)
SCAP_R = 0.075
UARM_R = 0.07  # its end sphere is centred on the elbow joint: the elbow's outer surface
FOREARM_R = 0.055
LARM_LEN = 0.20  # proximal forearm on larm, from the elbow joint along -y
UFARM_LEN = 0.10  # distal forearm on ufarm, from the wrist joint back along +y
HAND_Y = (-0.02, -0.195)  # hand box span along the hand's -y axis; mount on the far face
HAND_XZ = (0.10, 0.09)
THIGH_R = 0.075  # its end sphere is centred on the knee joint: the knee's outer surface
SHIN_R = 0.06
SHIN_Z = (-0.04, -0.36)
FOOT_SPHERE_R = 0.01
FOOT_BOX_TOP = -0.02  # foot frame z of the side box top
FOOT_BOX_LIFT = 0.006  # side box bottom above the sole plane (>= 5 mm: spheres carry the sole)
FOREARM_FRAME_Y = -0.15  # mid forearm, larm frame
WRIST_FRAME_Y = -0.27  # 3 cm proximal of the wrist joint, on the ufarm cylinder
CHEST_Z = 0.34  # chest frame height on the torso box front face (the chest plate, which
# rests on a dashboard bar while the robot crouches), utorso frame

FRAME_MASS = 1e-4  # PyBullet gives an inertial-less link 1 kg: keep frames weightless
FRAME_INERTIA = 1e-8

COLORS = {
    "body": (0.35, 0.37, 0.40, 1.0),
    "limb": (0.70, 0.72, 0.75, 1.0),
    "foot": (0.15, 0.15, 0.15, 1.0),
    "head": (0.20, 0.30, 0.55, 1.0),
}


@dataclass(frozen=True)
class Box:
    """A box primitive: centre and full extents in the link frame."""

    center: Vec
    size: Vec


@dataclass(frozen=True)
class Sphere:
    """A sphere primitive."""

    center: Vec
    radius: float


@dataclass(frozen=True)
class Capsule:
    """A capsule from p0 to p1 (written as a cylinder and two end spheres)."""

    p0: Vec
    p1: Vec
    radius: float


@dataclass(frozen=True)
class Frame:
    """A named frame: a weightless child link on a fixed joint."""

    name: str
    link: str
    xyz: Vec
    rpy: Vec = (0.0, 0.0, 0.0)


Shape = Box | Sphere | Capsule


def _r(x: float) -> float:
    """Round derived coordinates to 1e-12 m so the URDF text stays readable."""
    return round(float(x), 12) + 0.0


def _add(a: Vec, b: Vec) -> Vec:
    return (_r(a[0] + b[0]), _r(a[1] + b[1]), _r(a[2] + b[2]))


def _scale(a: Vec, s: float) -> Vec:
    return (_r(a[0] * s), _r(a[1] * s), _r(a[2] * s))


def _unit(a: Vec) -> np.ndarray:
    v = np.asarray(a, dtype=float)
    return v / np.linalg.norm(v)


def _surface_direction(desired: Vec, axis: Vec) -> Vec:
    """`desired` made perpendicular to a capsule axis, so a point at radius r from the capsule's
    end sphere centre along it lies on the sphere *and* outside the capsule's cylinder."""
    d, u = np.asarray(desired, dtype=float), _unit(axis)
    if float(d @ u) <= 0.0:
        return tuple(float(x) for x in _unit(desired))  # type: ignore[return-value]
    d = d - float(d @ u) * u
    return tuple(float(x) for x in d / np.linalg.norm(d))  # type: ignore[return-value]


def _joint(figures: dict[str, Any], name: str) -> dict[str, Any]:
    return figures["joints"][name]


def collision_design(figures: dict[str, Any]) -> dict[str, list[Shape]]:
    """Primitive collision shapes of every link that can touch the environment."""
    shapes: dict[str, list[Shape]] = {
        "pelvis": [Box(*PELVIS_BOX)],
        "utorso": [Box(*TORSO_BOX), Box(*BACKPACK_BOX)],
        "head": [Box(*HEAD_BOX)],
    }
    for s in ("l", "r"):
        scap_end = tuple(_joint(figures, f"{s}_arm_ely")["xyz"])
        elbow = tuple(_joint(figures, f"{s}_arm_elx")["xyz"])
        knee = tuple(_joint(figures, f"{s}_leg_kny")["xyz"])
        shapes[f"{s}_scap"] = [
            Sphere((0.0, 0.0, 0.0), SHOULDER_SPHERE_R),
            Capsule((0.0, 0.0, 0.0), scap_end, SCAP_R),
        ]
        shapes[f"{s}_uarm"] = [Capsule((0.0, 0.0, 0.0), elbow, UARM_R)]
        shapes[f"{s}_larm"] = [Capsule((0.0, 0.0, 0.0), (0.0, -LARM_LEN, 0.0), FOREARM_R)]
        shapes[f"{s}_ufarm"] = [Capsule((0.0, UFARM_LEN, 0.0), (0.0, 0.0, 0.0), FOREARM_R)]
        hand_len = _r(HAND_Y[0] - HAND_Y[1])
        shapes[f"{s}_hand"] = [
            Box((0.0, _r(0.5 * (HAND_Y[0] + HAND_Y[1])), 0.0), (HAND_XZ[0], hand_len, HAND_XZ[1]))
        ]
        shapes[f"{s}_uleg"] = [Capsule((0.0, 0.0, 0.0), knee, THIGH_R)]
        shapes[f"{s}_lleg"] = [Capsule((0.0, 0.0, SHIN_Z[0]), (0.0, 0.0, SHIN_Z[1]), SHIN_R)]
        sole = figures["sole_points"][f"{s}_foot"]
        xs, ys, z_sole = (min(sole["x"]), max(sole["x"])), sorted(sole["y"]), sole["z"]
        foot: list[Shape] = [
            Sphere((x, y, _r(z_sole + FOOT_SPHERE_R)), FOOT_SPHERE_R) for x in xs for y in ys
        ]
        z_lo = z_sole + FOOT_BOX_LIFT
        center = (0.5 * (xs[0] + xs[1]), 0.5 * (ys[0] + ys[1]), 0.5 * (z_lo + FOOT_BOX_TOP))
        size = (xs[1] - xs[0], ys[1] - ys[0], FOOT_BOX_TOP - z_lo)
        foot.append(Box(_scale(center, 1.0), _scale(size, 1.0)))
        shapes[f"{s}_foot"] = foot
    return shapes


def named_frames(figures: dict[str, Any]) -> list[Frame]:
    """Named contact and reference frames (see docs/robot-atlas.md for the placement)."""
    frames = [
        Frame(name, f["link"], tuple(f["xyz"]), tuple(f.get("rpy", (0.0, 0.0, 0.0))))
        for name, f in figures["frames"].items()
    ]
    (pc, ps), (tc, ts) = PELVIS_BOX, TORSO_BOX
    frames.append(Frame("pelvis_bottom", "pelvis", (pc[0], pc[1], _r(pc[2] - 0.5 * ps[2]))))
    frames.append(Frame("chest", "utorso", (_r(tc[0] + 0.5 * ts[0]), tc[1], CHEST_Z)))
    # mid points of the torso box's top side edges (the shoulders' tops): keep-outs hold
    # them clear of a roof tube beside the head
    for s, side in (("l", 1.0), ("r", -1.0)):
        frames.append(Frame(f"{s}_torso_top", "utorso",
                            (tc[0], _r(tc[1] + side * 0.5 * ts[1]), _r(tc[2] + 0.5 * ts[2]))))
    # rear top corners of the backpack box: the torso's highest points when it is bent
    # forward (0.11 m above the shoulder tops at 0.8 rad), which a roof tube meets first
    bc, bs = BACKPACK_BOX
    for s, side in (("l", 1.0), ("r", -1.0)):
        frames.append(Frame(f"{s}_torso_back_top", "utorso",
                            (_r(bc[0] - 0.5 * bs[0]), _r(bc[1] + side * 0.5 * bs[1]),
                             _r(bc[2] + 0.5 * bs[2]))))
    for s in ("l", "r"):
        sole = figures["sole_points"][f"{s}_foot"]
        xs, ys = (min(sole["x"]), max(sole["x"])), sorted(sole["y"])
        for tag, x, y in (
            ("fl", xs[1], ys[1]),
            ("fr", xs[1], ys[0]),
            ("bl", xs[0], ys[1]),
            ("br", xs[0], ys[0]),
        ):
            frames.append(Frame(f"{s}_foot_c_{tag}", f"{s}_foot", (x, y, sole["z"])))
        elbow = tuple(_joint(figures, f"{s}_arm_elx")["xyz"])
        # Olecranon: larm -z (the side facing down when the upper arm hangs and the elbow is
        # flexed), on the uarm end sphere centred on the elbow joint.
        d_elbow = _surface_direction((0.0, 0.0, -1.0), _scale(elbow, -1.0))
        frames.append(Frame(f"{s}_elbow", f"{s}_larm", _scale(d_elbow, UARM_R)))
        frames.append(Frame(f"{s}_forearm", f"{s}_larm", (0.0, FOREARM_FRAME_Y, -FOREARM_R)))
        wrist = _joint(figures, f"{s}_arm_uwy")["xyz"]
        frames.append(
            Frame(f"{s}_wrist", f"{s}_larm", (0.0, WRIST_FRAME_Y, _r(wrist[2] - FOREARM_R)))
        )
        knee = tuple(_joint(figures, f"{s}_leg_kny")["xyz"])
        d_knee = _surface_direction((1.0, 0.0, 0.0), _scale(knee, -1.0))
        frames.append(Frame(f"{s}_knee", f"{s}_lleg", _scale(d_knee, THIGH_R)))
    return frames


# ---------------------------------------------------------------------------------------------
# URDF writing
# ---------------------------------------------------------------------------------------------
def _num(v: float) -> str:
    """Shortest round-trip text of a number, so figures are copied exactly."""
    v = float(v)
    return "0" if v == 0.0 else repr(v)


def _vec(v: Any) -> str:
    return " ".join(_num(x) for x in v)


def _origin(parent: ET.Element, xyz: Any, rpy: Any = (0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy))


def _primitives(shape: Shape) -> list[tuple[str, dict[str, str], Vec, Vec]]:
    """(tag, attributes, xyz, rpy) of the URDF primitives that make up one shape."""
    zero = (0.0, 0.0, 0.0)
    if isinstance(shape, Box):
        return [("box", {"size": _vec(shape.size)}, shape.center, zero)]
    if isinstance(shape, Sphere):
        return [("sphere", {"radius": _num(shape.radius)}, shape.center, zero)]
    axis = np.subtract(shape.p1, shape.p0)
    length = float(np.linalg.norm(axis))
    u = axis / length
    if u[2] < 0.0 or (u[2] == 0.0 and u[1] < 0.0):
        u = -u  # a cylinder is symmetric: pick the direction with the simpler rotation
    z = np.array([0.0, 0.0, 1.0])
    rotvec = np.cross(z, u)
    sin, cos = float(np.linalg.norm(rotvec)), float(z @ u)
    if sin < 1e-12:
        rotvec = np.array([math.pi, 0.0, 0.0]) if cos < 0 else np.zeros(3)
    else:
        rotvec = rotvec / sin * math.atan2(sin, cos)
    rpy = tuple(float(a) for a in Rotation.from_rotvec(rotvec).as_euler("xyz"))
    mid = _scale(_add(shape.p0, shape.p1), 0.5)
    length = _r(length)
    radius = {"radius": _num(shape.radius)}
    return [
        ("cylinder", {"radius": _num(shape.radius), "length": _num(length)}, mid, rpy),
        ("sphere", radius, shape.p0, zero),
        ("sphere", radius, shape.p1, zero),
    ]


def _color_of(link: str) -> str:
    if link.endswith("foot"):
        return "foot"
    if link == "head":
        return "head"
    return "body" if link in ("pelvis", "utorso") else "limb"


def _geometry_elements(link_el: ET.Element, link: str, shapes: list[Shape]) -> None:
    for shape in shapes:
        for tag, attrs, xyz, rpy in _primitives(shape):
            for kind in ("visual", "collision"):
                el = ET.SubElement(link_el, kind)
                _origin(el, xyz, rpy)
                ET.SubElement(ET.SubElement(el, "geometry"), tag, attrs)
                if kind == "visual":
                    ET.SubElement(el, "material", name=_color_of(link))


def _inertial(link_el: ET.Element, mass: float, com: Any, inertia: Any) -> None:
    el = ET.SubElement(link_el, "inertial")
    _origin(el, com)
    ET.SubElement(el, "mass", value=_num(mass))
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ET.SubElement(el, "inertia", {k: _num(v) for k, v in zip(names, inertia, strict=True)})


def build_urdf(figures: dict[str, Any]) -> ET.Element:
    """The whole robot element: figure links and joints, our shapes, our frames."""
    robot = ET.Element("robot", name="atlas")
    robot.append(ET.Comment(" Generated by tools/make_atlas_urdf.py; do not edit by hand. "))
    for name, rgba in COLORS.items():
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=_vec(rgba))
    shapes = collision_design(figures)
    for name, link in figures["links"].items():
        el = ET.SubElement(robot, "link", name=name)
        _inertial(el, link["mass"], link["com"], link["inertia"])
        _geometry_elements(el, name, shapes.get(name, []))
    for name, j in figures["joints"].items():
        el = ET.SubElement(robot, "joint", name=name, type="revolute")
        _origin(el, j["xyz"], j["rpy"])
        ET.SubElement(el, "parent", link=j["parent"])
        ET.SubElement(el, "child", link=j["child"])
        ET.SubElement(el, "axis", xyz=_vec(j["axis"]))
        limits = {k: _num(j[k]) for k in ("lower", "upper", "effort", "velocity")}
        ET.SubElement(el, "limit", limits)
    for frame in named_frames(figures):
        el = ET.SubElement(robot, "link", name=frame.name)
        inertia = (FRAME_INERTIA, 0.0, 0.0, FRAME_INERTIA, 0.0, FRAME_INERTIA)
        _inertial(el, FRAME_MASS, (0.0, 0.0, 0.0), inertia)
        joint = ET.SubElement(robot, "joint", name=f"{frame.name}_fixed", type="fixed")
        _origin(joint, frame.xyz, frame.rpy)
        ET.SubElement(joint, "parent", link=frame.link)
        ET.SubElement(joint, "child", link=frame.name)
    return robot


def urdf_text(figures: dict[str, Any]) -> str:
    """The URDF file's text (deterministic, so the committed file can be checked)."""
    robot = build_urdf(figures)
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def main() -> None:
    """Command line: figures YAML in, URDF out."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("figures", type=Path, help="atlas_v5_figures.yaml")
    parser.add_argument("output", type=Path, help="URDF to write")
    args = parser.parse_args()
    text = urdf_text(yaml.safe_load(args.figures.read_text()))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
