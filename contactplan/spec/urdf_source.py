"""Find the robot's URDF and write the one every engine loads.

A robot file may name its URDF inside an installed Python package, add frames the URDF lacks,
weld joints the behaviour does not use, and replace collision meshes by primitives. Rather
than teach PlaCo, pinocchio and PyBullet each of these, the robot file's URDF is rewritten
once into a *prepared* URDF (cached by content): `package://` and relative mesh paths made
absolute, frames added, joints welded, collisions replaced, and a tiny inertial given to every
link that has none (PyBullet would give such a link 1 kg and a unit inertia, pinocchio 0 kg).
A URDF that needs none of this is used as it is.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from contactplan.spec.errors import Problem, SpecError, closest
from contactplan.spec.robot import CollisionShapeSpec, RobotSpec, UrdfPackageSpec
from contactplan.spec.yaml_source import YamlSource

PACKAGE_SCHEME = "package://"
FILE_SCHEME = "file://"
FRAME_MASS = 1.0e-4  # [kg] inertial of a link without one (a frame)
FRAME_INERTIA = 1.0e-8  # [kg m^2]
PREPARED_FORMAT = "contactplan.urdf/1"  # bump to invalidate every prepared URDF


def cache_dir() -> Path:
    """Where prepared URDFs live (beside the plan cache, `CONTACTPLAN_CACHE`)."""
    return Path(os.environ.get("CONTACTPLAN_CACHE", ".contactplan-cache")) / "urdf"


def package_directory(name: str) -> Path | None:
    """Directory of an installed Python package, found without importing it."""
    try:
        found = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if found is None or not found.submodule_search_locations:
        return None
    return Path(next(iter(found.submodule_search_locations))).resolve()


def locate_urdf(robot: RobotSpec, robot_path: Path, src: YamlSource) -> Path:
    """The URDF file the robot file names; a `SpecError` at `urdf` if there is none."""
    if isinstance(robot.urdf, str):
        path = (robot_path.parent / robot.urdf).resolve()
        if not path.is_file():
            raise SpecError([src.problem(("urdf",), f"file not found: {path}")])
        return path
    spec: UrdfPackageSpec = robot.urdf
    directory = package_directory(spec.package)
    if directory is None:
        pip_name = spec.package.split(".")[0].replace("_", "-")
        raise SpecError(
            [
                src.problem(
                    ("urdf", "package"),
                    f"no installed Python package '{spec.package}' "
                    f"(install it, e.g. `pip install {pip_name}`)",
                )
            ]
        )
    path = (directory / spec.path).resolve()
    if not path.is_file():
        found = sorted(str(p.relative_to(directory)) for p in directory.rglob("*.urdf"))
        hint = f"; it has {', '.join(found[:5])}" if found else "; it has no .urdf file"
        raise SpecError(
            [
                src.problem(
                    ("urdf", "path"),
                    f"no file '{spec.path}' in package '{spec.package}' ({directory}){hint}",
                    closest(spec.path, found),
                )
            ]
        )
    return path


def _package_roots(name: str, urdf: Path, own: UrdfPackageSpec | None) -> list[Path]:
    """Directories a `package://name/` URI may point to, in order: the robot file's own
    package, an installed Python package of that name (`-` read as `_`), and a folder of
    that name above the URDF (the ROS layout `name/urdf/robot.urdf`)."""
    candidates = [name, name.replace("-", "_")]
    imports = [own.package.split(".")[0]] if own is not None else []
    imports = [c for c in imports if c in candidates] + [c for c in candidates if c.isidentifier()]
    roots = [d for d in dict.fromkeys(package_directory(c) for c in imports) if d is not None]
    return roots + [parent for parent in urdf.parents if parent.name == name]


def _resolve_mesh(uri: str, urdf: Path, own: UrdfPackageSpec | None) -> tuple[str, str | None]:
    """Absolute path of a mesh reference, or an error message."""
    if uri.startswith(PACKAGE_SCHEME):
        name, _, rest = uri[len(PACKAGE_SCHEME) :].partition("/")
        roots = _package_roots(name, urdf, own)
        if not roots:
            return uri, f"mesh '{uri}': no installed package or folder '{name}' to resolve it"
        found = [path for path in ((root / rest).resolve() for root in roots) if path.is_file()]
        path = found[0] if found else (roots[0] / rest).resolve()
    elif uri.startswith(FILE_SCHEME):
        path = Path(uri[len(FILE_SCHEME) :])
    elif "://" in uri:
        return uri, f"mesh '{uri}': unsupported URI scheme"
    else:
        path = (urdf.parent / uri).resolve()
    if not path.is_file():
        return uri, f"mesh '{uri}': file not found: {path}"
    return str(path), None


def _needs_preparing(robot: RobotSpec, root: ET.Element) -> bool:
    if isinstance(robot.urdf, UrdfPackageSpec) or robot.frames or robot.collision:
        return True
    if robot.fixed_joints:
        return True
    if any(link.find("inertial") is None for link in root.findall("link")):
        return True
    # relative mesh paths only matter once the file moves; package:// needs resolving anyway
    return any(mesh.get("filename", "").startswith(PACKAGE_SCHEME) for mesh in root.iter("mesh"))


def _vec(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _origin(parent: ET.Element, xyz: tuple[float, ...], rpy: tuple[float, ...]) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy))


def _collision_element(shape: CollisionShapeSpec, name: str) -> ET.Element:
    element = ET.Element("collision", name=name)
    _origin(element, shape.xyz, shape.rpy)
    geometry = ET.SubElement(element, "geometry")
    if shape.shape == "box":
        assert shape.size is not None
        ET.SubElement(geometry, "box", size=_vec(shape.size))
    elif shape.shape == "sphere":
        ET.SubElement(geometry, "sphere", radius=f"{shape.radius:.9g}")
    else:
        ET.SubElement(
            geometry, "cylinder", radius=f"{shape.radius:.9g}", length=f"{shape.length:.9g}"
        )
    return element


def _tiny_inertial(link: ET.Element) -> None:
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    ET.SubElement(inertial, "mass", value=f"{FRAME_MASS:g}")
    ET.SubElement(
        inertial,
        "inertia",
        ixx=f"{FRAME_INERTIA:g}",
        ixy="0",
        ixz="0",
        iyy=f"{FRAME_INERTIA:g}",
        iyz="0",
        izz=f"{FRAME_INERTIA:g}",
    )


class _Preparer:
    """Applies the robot file's additions to a parsed URDF, collecting problems."""

    def __init__(self, robot: RobotSpec, source: Path, root: ET.Element, src: YamlSource):
        self.robot, self.source, self.root, self.src = robot, source, root, src
        self.problems: list[Problem] = []
        self.links = {link.get("name", ""): link for link in root.findall("link")}

    def meshes(self) -> None:
        own = self.robot.urdf if isinstance(self.robot.urdf, UrdfPackageSpec) else None
        for mesh in self.root.iter("mesh"):
            path, error = _resolve_mesh(mesh.get("filename", ""), self.source, own)
            if error is not None:
                self.problems.append(self.src.problem(("urdf",), error))
            mesh.set("filename", path)

    def weld(self) -> None:
        joints = self.root.findall("joint")
        welded: set[str] = set()
        for i, pattern in enumerate(self.robot.fixed_joints):
            try:
                regex = re.compile(pattern)
            except re.error as exc:
                self.problems.append(
                    self.src.problem(("fixed_joints", i), f"invalid regular expression: {exc}")
                )
                continue
            matched = [
                j for j in joints if regex.fullmatch(j.get("name", "")) and j.get("type") != "fixed"
            ]
            if not matched:
                self.problems.append(
                    self.src.problem(
                        ("fixed_joints", i), f"'{pattern}' matches no movable joint of the URDF"
                    )
                )
            for joint in matched:
                welded.add(joint.get("name", ""))
                joint.set("type", "fixed")
                for child in [
                    *joint.findall("mimic"),
                    *joint.findall("limit"),
                    *joint.findall("axis"),
                    *joint.findall("dynamics"),
                ]:
                    joint.remove(child)
        for joint in joints:
            mimic = joint.find("mimic")
            if mimic is not None and mimic.get("joint") in welded:
                self.problems.append(
                    self.src.problem(
                        ("fixed_joints",),
                        f"joint '{joint.get('name')}' mimics the welded joint "
                        f"'{mimic.get('joint')}': weld it too",
                    )
                )

    def frames(self) -> None:
        for name, frame in self.robot.frames.items():
            if name in self.links:
                self.problems.append(
                    self.src.problem(("frames", name), f"the URDF already has a link '{name}'")
                )
                continue
            if frame.parent not in self.links:
                self.problems.append(
                    self.src.problem(
                        ("frames", name, "parent"),
                        f"unknown URDF link '{frame.parent}'",
                        closest(frame.parent, self.links),
                    )
                )
                continue
            link = ET.SubElement(self.root, "link", name=name)
            self.links[name] = link
            joint = ET.SubElement(self.root, "joint", name=f"{name}_frame", type="fixed")
            _origin(joint, frame.xyz, frame.rpy)
            ET.SubElement(joint, "parent", link=frame.parent)
            ET.SubElement(joint, "child", link=name)

    def collisions(self) -> None:
        spec = self.robot.collision
        if spec is None:
            return
        for name in spec.links:
            if name not in self.links:
                self.problems.append(
                    self.src.problem(
                        ("collision", "links", name),
                        f"unknown URDF link '{name}'",
                        closest(name, self.links),
                    )
                )
        for name, link in self.links.items():
            if spec.replace == "all" or name in spec.links:
                for element in link.findall("collision"):
                    link.remove(element)
            for k, shape in enumerate(spec.links.get(name, [])):
                link.append(_collision_element(shape, f"{name}_collision_{k}"))

    def inertials(self) -> None:
        for link in self.links.values():
            if link.find("inertial") is None:
                _tiny_inertial(link)


def prepare_urdf(robot: RobotSpec, source: Path, src: YamlSource) -> Path:
    """The URDF the engines load: `source` itself, or its prepared copy in the cache."""
    try:
        root = ET.parse(source).getroot()
    except ET.ParseError as exc:
        raise SpecError([src.problem(("urdf",), f"{source}: malformed URDF XML: {exc}")]) from None
    if root.tag != "robot":
        raise SpecError([src.problem(("urdf",), f"{source}: not a URDF (root is not <robot>)")])
    if not _needs_preparing(robot, root):
        return source
    preparer = _Preparer(robot, source, root, src)
    preparer.meshes()
    preparer.weld()
    preparer.frames()
    preparer.collisions()
    preparer.inertials()
    if preparer.problems:
        raise SpecError(preparer.problems)
    ET.indent(root)
    text = ET.tostring(root, encoding="unicode")
    note = (
        f"<!-- {PREPARED_FORMAT}: written by contactplan from {source} and the robot file "
        f"{src.path}; do not edit -->\n"
    )
    data = ('<?xml version="1.0" encoding="utf-8"?>\n' + note + text + "\n").encode()
    digest = hashlib.sha256(data).hexdigest()[:16]
    target = cache_dir() / digest / source.name
    if not target.is_file() or target.read_bytes() != data:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        tmp.replace(target)  # atomic: planner processes may prepare the same file at once
    return target.resolve()
