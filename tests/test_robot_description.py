"""The Atlas description: figures copied exactly, PlaCo and PyBullet agree, frames sit right.

Oracles: the figures file (numbers), two independent URDF consumers (pinocchio via PlaCo and
PyBullet) for mass and kinematics, and an analytic signed distance to the URDF's collision
primitives for the placement of the named contact frames.
"""

from __future__ import annotations

import importlib.util
import re
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import placo
import pybullet
import pytest
import yaml
from scipy.spatial.transform import Rotation

from contactplan.spec.robot import RobotSpec

ROOT = Path(__file__).resolve().parents[1]
ROBOT_DIR = ROOT / "robots" / "atlas"
URDF = ROBOT_DIR / "atlas.urdf"
# the shared reference folder sits beside the repository (developers and CI)
FIGURES = ROOT.parent / "shared" / "reference" / "atlas_v5_figures.yaml"
TOTAL_MASS = 174.05
needs_figures = pytest.mark.skipif(
    not FIGURES.exists(), reason=f"figures file {FIGURES} (outside the repository) not present"
)

SEATED = {"l_leg_hpy": -1.57, "r_leg_hpy": -1.57, "l_leg_kny": 1.57, "r_leg_kny": 1.57}
# Upper arms hanging, elbows flexed 90 deg, forearms pointing forward.
ARMS_HANGING = {
    "l_arm_shx": -1.5708,
    "r_arm_shx": 1.5708,
    "l_arm_ely": 1.57,
    "r_arm_ely": 1.57,
    "l_arm_elx": 1.57,
    "r_arm_elx": -1.57,
}


@pytest.fixture(scope="module")
def spec() -> RobotSpec:
    return RobotSpec.model_validate(yaml.safe_load((ROBOT_DIR / "robot.yaml").read_text()))


@pytest.fixture(scope="module")
def urdf() -> ET.Element:
    return ET.parse(URDF).getroot()


@pytest.fixture(scope="module")
def placo_robot() -> placo.RobotWrapper:
    return placo.RobotWrapper(str(URDF), placo.Flags.ignore_collisions)


@pytest.fixture(scope="module")
def bullet() -> Iterator[tuple[int, int]]:
    client = pybullet.connect(pybullet.DIRECT)
    body = pybullet.loadURDF(
        str(URDF), flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
    )
    yield client, body
    pybullet.disconnect(client)


def spec_frames(spec: RobotSpec) -> list[str]:
    """Every URDF frame robot.yaml refers to."""
    names = list(spec.points.values()) + list(spec.hands.values())
    for foot in spec.feet.values():
        names += [foot.link, foot.sole, foot.toe, *foot.corners]
    return sorted(set(names))


def _vec(text: str | None) -> list[float]:
    return [float(x) for x in (text or "0 0 0").split()]


# ------------------------------------------------------------------------------------ (a) mass
def test_total_mass_placo(placo_robot: placo.RobotWrapper) -> None:
    assert placo_robot.total_mass() == pytest.approx(TOTAL_MASS, abs=0.01)


def test_total_mass_pybullet(bullet: tuple[int, int]) -> None:
    client, body = bullet
    n = pybullet.getNumJoints(body, physicsClientId=client)
    masses = [pybullet.getDynamicsInfo(body, i, physicsClientId=client)[0] for i in range(-1, n)]
    assert sum(masses) == pytest.approx(TOTAL_MASS, abs=0.01)
    assert max(masses[1:]) < 90.0  # no link defaulted to 1 kg and no inertia went missing
    assert min(masses) > 0.0


# ------------------------------------------------------------------- (b) kinematics agreement
def _link_indices(client: int, body: int) -> dict[str, int]:
    out = {pybullet.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
        out[pybullet.getJointInfo(body, i, physicsClientId=client)[12].decode()] = i
    return out


def _joint_indices(client: int, body: int) -> dict[str, int]:
    out = {}
    for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
        info = pybullet.getJointInfo(body, i, physicsClientId=client)
        if info[2] == pybullet.JOINT_REVOLUTE:
            out[info[1].decode()] = i
    return out


def test_forward_kinematics_placo_matches_pybullet(
    spec: RobotSpec, placo_robot: placo.RobotWrapper, bullet: tuple[int, int]
) -> None:
    client, body = bullet
    links, joints = _link_indices(client, body), _joint_indices(client, body)
    assert set(joints) == set(placo_robot.joint_names())
    # PyBullet's base pose is the pelvis inertial frame; the URDF pelvis frame is offset.
    inertial_pos, inertial_orn = pybullet.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    rng = np.random.default_rng(7)
    frames = spec_frames(spec) + [spec.base_link, spec.torso_link]
    for _ in range(5):
        base_pos = rng.uniform(-1.0, 1.0, 3)
        base_rot = Rotation.random(random_state=rng)
        T_base = np.eye(4)
        T_base[:3, :3], T_base[:3, 3] = base_rot.as_matrix(), base_pos
        placo_robot.set_T_world_fbase(T_base)
        for name, index in joints.items():
            lo, hi = pybullet.getJointInfo(body, index, physicsClientId=client)[8:10]
            q = float(rng.uniform(lo, hi))
            placo_robot.set_joint(name, q)
            pybullet.resetJointState(body, index, q, physicsClientId=client)
        placo_robot.update_kinematics()
        com_pos, com_orn = pybullet.multiplyTransforms(
            base_pos.tolist(), base_rot.as_quat().tolist(), inertial_pos, inertial_orn
        )
        pybullet.resetBasePositionAndOrientation(body, com_pos, com_orn, physicsClientId=client)
        for frame in frames:
            T = placo_robot.get_T_world_frame(frame)
            if links[frame] == -1:
                pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
                inv = pybullet.invertTransform(inertial_pos, inertial_orn)
                pos, orn = pybullet.multiplyTransforms(pos, orn, *inv)
            else:
                state = pybullet.getLinkState(
                    body, links[frame], computeForwardKinematics=True, physicsClientId=client
                )
                pos, orn = state[4], state[5]
            np.testing.assert_allclose(pos, T[:3, 3], atol=1e-6, err_msg=frame)
            R = Rotation.from_quat(orn).as_matrix()
            np.testing.assert_allclose(R, T[:3, :3], atol=1e-6, err_msg=frame)


# ---------------------------------------------------------------- (c) frames, joints, figures
def test_spec_frames_exist_in_urdf(spec: RobotSpec, urdf: ET.Element) -> None:
    links = {link.get("name") for link in urdf.iter("link")}
    assert urdf.get("name") == "atlas"
    missing = [f for f in spec_frames(spec) + [spec.base_link, spec.torso_link] if f not in links]
    assert not missing
    children = {j.find("child").get("link") for j in urdf.iter("joint")}  # type: ignore[union-attr]
    assert links - children == {"pelvis"}  # one tree, rooted at the pelvis


@needs_figures
def test_figures_copied_exactly(urdf: ET.Element) -> None:
    figures = yaml.safe_load(FIGURES.read_text())
    joints = {j.get("name"): j for j in urdf.iter("joint")}
    for name, fj in figures["joints"].items():
        j = joints[name]
        assert j.get("type") == "revolute"
        assert j.find("parent").get("link") == fj["parent"]  # type: ignore[union-attr]
        assert j.find("child").get("link") == fj["child"]  # type: ignore[union-attr]
        origin = j.find("origin")
        assert _vec(origin.get("xyz")) == fj["xyz"]  # type: ignore[union-attr]
        assert _vec(origin.get("rpy")) == fj["rpy"]  # type: ignore[union-attr]
        assert _vec(j.find("axis").get("xyz")) == fj["axis"]  # type: ignore[union-attr]
        limit = j.find("limit")
        for key in ("lower", "upper", "effort", "velocity"):
            assert float(limit.get(key)) == fj[key], (name, key)  # type: ignore[union-attr]
    revolute = {n for n, j in joints.items() if j.get("type") != "fixed"}
    assert revolute == set(figures["joints"])
    links = {link.get("name"): link for link in urdf.iter("link")}
    for name, fl in figures["links"].items():
        inertial = links[name].find("inertial")
        assert float(inertial.find("mass").get("value")) == fl["mass"]  # type: ignore[union-attr]
        assert _vec(inertial.find("origin").get("xyz")) == fl["com"]  # type: ignore[union-attr]
        inertia = inertial.find("inertia").attrib  # type: ignore[union-attr]
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        assert [float(inertia[k]) for k in keys] == fl["inertia"]
    for name, ff in figures["frames"].items():
        origin = joints[f"{name}_fixed"].find("origin")
        assert _vec(origin.get("xyz")) == ff["xyz"]  # type: ignore[union-attr]
        assert _vec(origin.get("rpy")) == ff.get("rpy", [0, 0, 0])  # type: ignore[union-attr]


@needs_figures
def test_committed_urdf_is_the_generator_output() -> None:
    """atlas.urdf is generated: a hand edit would drift from the documented design."""
    path = ROOT / "tools" / "make_atlas_urdf.py"
    module_spec = importlib.util.spec_from_file_location("make_atlas_urdf", path)
    assert module_spec is not None and module_spec.loader is not None
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_spec.name] = module  # dataclasses look their module up
    module_spec.loader.exec_module(module)
    assert module.urdf_text(yaml.safe_load(FIGURES.read_text())) == URDF.read_text()


def test_servo_groups_cover_every_joint(spec: RobotSpec, urdf: ET.Element) -> None:
    joints = [j.get("name") for j in urdf.iter("joint") if j.get("type") == "revolute"]
    gains = {}
    for name in joints:
        group = next(g for g in spec.servo if re.fullmatch(g.joints, name))  # StopIteration: none
        gains[name] = group.kp
    assert gains["l_leg_kny"] == 3000.0 and gains["back_bkx"] == 3000.0
    assert gains["r_arm_elx"] == 300.0 and gains["l_arm_shz"] == 300.0
    assert gains["neck_ay"] == 30.0 and gains["r_arm_lwy"] == 30.0


# ------------------------------------------------------------ collision shapes and frame sites
Primitive = tuple[str, np.ndarray, np.ndarray, dict[str, float | np.ndarray]]


def _collision_primitives(urdf: ET.Element) -> dict[str, list[Primitive]]:
    """link -> [(kind, xyz, rotation, dims)] parsed from the URDF collision elements."""
    out: dict[str, list[Primitive]] = {}
    for link in urdf.iter("link"):
        for col in link.findall("collision"):
            origin = col.find("origin")
            xyz = np.array(_vec(origin.get("xyz")))  # type: ignore[union-attr]
            rot = Rotation.from_euler("xyz", _vec(origin.get("rpy"))).as_matrix()  # type: ignore[union-attr]
            geom = col.find("geometry")[0]  # type: ignore[index]
            dims: dict[str, float | np.ndarray] = {
                k: np.array(_vec(v)) if k == "size" else float(v) for k, v in geom.attrib.items()
            }
            out.setdefault(link.get("name"), []).append((geom.tag, xyz, rot, dims))  # type: ignore[arg-type]
    return out


def _sdf(kind: str, p: np.ndarray, dims: dict[str, float | np.ndarray]) -> float:
    """Signed distance from p (in the primitive's frame) to the primitive."""
    if kind == "sphere":
        return float(np.linalg.norm(p)) - float(dims["radius"])  # type: ignore[arg-type]
    if kind == "box":
        q = np.abs(p) - 0.5 * np.asarray(dims["size"])
    else:  # cylinder along z
        q = np.array(
            [np.hypot(p[0], p[1]) - dims["radius"], abs(p[2]) - 0.5 * dims["length"]]  # type: ignore[operator]
        )
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(float(q.max()), 0.0))


def _robot_sdf(
    robot: placo.RobotWrapper, prims: dict[str, list[Primitive]], x: np.ndarray
) -> float:
    best = np.inf
    for link, items in prims.items():
        T = robot.get_T_world_frame(link)
        p_link = T[:3, :3].T @ (x - T[:3, 3])
        for kind, xyz, rot, dims in items:
            best = min(best, _sdf(kind, rot.T @ (p_link - xyz), dims))
    return best


def _outward_normal(
    robot: placo.RobotWrapper, prims: dict[str, list[Primitive]], x: np.ndarray
) -> np.ndarray:
    h = 1e-5
    g = np.array(
        [_robot_sdf(robot, prims, x + d) - _robot_sdf(robot, prims, x - d) for d in np.eye(3) * h]
    )
    return g / np.linalg.norm(g)


def _pose(robot: placo.RobotWrapper, joints: dict[str, float]) -> None:
    robot.set_T_world_fbase(np.eye(4))
    for name in robot.joint_names():
        robot.set_joint(name, joints.get(name, 0.0))
    robot.update_kinematics()


# (pose, frame, outward surface normal in the world) for the contact sites.
SITES = [
    ({}, "pelvis_bottom", (0, 0, -1)),
    ({}, "chest", (1, 0, 0)),
    ({}, "l_foot_c_fl", (0, 0, -1)),
    ({}, "l_foot_c_br", (0, 0, -1)),
    ({}, "r_foot_c_fr", (0, 0, -1)),
    ({}, "r_foot_c_bl", (0, 0, -1)),
    ({}, "l_hand_mount", (0, 1, 0)),
    ({}, "r_hand_mount", (0, -1, 0)),
    ({}, "l_knee", None),
    (SEATED, "pelvis_bottom", (0, 0, -1)),
    (SEATED, "l_knee", (1, 0, 0)),
    (SEATED, "r_knee", (1, 0, 0)),
    (ARMS_HANGING, "l_wrist", (0, 0, -1)),
    (ARMS_HANGING, "r_wrist", (0, 0, -1)),
    (ARMS_HANGING, "l_forearm", (0, 0, -1)),
    (ARMS_HANGING, "r_forearm", (0, 0, -1)),
    (ARMS_HANGING, "l_elbow", (0, 0, -1)),
    (ARMS_HANGING, "r_elbow", (0, 0, -1)),
]


def test_contact_frames_lie_on_the_collision_surface(
    placo_robot: placo.RobotWrapper, urdf: ET.Element
) -> None:
    prims = _collision_primitives(urdf)
    for joints, frame, normal in SITES:
        _pose(placo_robot, joints)
        x = placo_robot.get_T_world_frame(frame)[:3, 3]
        assert abs(_robot_sdf(placo_robot, prims, x)) < 1e-9, frame
        if normal is not None:
            n = _outward_normal(placo_robot, prims, x)
            assert float(n @ np.asarray(normal)) > 0.99, (frame, n)


@needs_figures
def test_feet_stand_on_sphere_bottoms_only(urdf: ET.Element) -> None:
    figures = yaml.safe_load(FIGURES.read_text())
    prims = _collision_primitives(urdf)
    for side in ("l", "r"):
        z_sole = figures["sole_points"][f"{side}_foot"]["z"]
        spheres = [p for p in prims[f"{side}_foot"] if p[0] == "sphere"]
        boxes = [p for p in prims[f"{side}_foot"] if p[0] == "box"]
        assert len(spheres) == 4 and len(boxes) == 1
        for _, xyz, _, dims in spheres:
            assert dims["radius"] == 0.01
            assert xyz[2] - dims["radius"] == pytest.approx(z_sole, abs=1e-12)
        _, xyz, rot, dims = boxes[0]
        assert np.allclose(rot, np.eye(3))
        assert xyz[2] - 0.5 * dims["size"][2] >= z_sole + 0.005 - 1e-12  # type: ignore[index]
        corners = {(round(x[0], 6), round(x[1], 6)) for _, x, _, _ in spheres}
        sole = figures["sole_points"][f"{side}_foot"]
        xs, ys = (min(sole["x"]), max(sole["x"])), sole["y"]
        assert corners == {(x, y) for x in xs for y in ys}


def test_standing_and_seated_geometry(placo_robot: placo.RobotWrapper) -> None:
    """The numbers the environment designer relies on (docs/robot-atlas.md)."""
    _pose(placo_robot, {})
    z_pelvis = -placo_robot.get_T_world_frame("l_foot_sole")[2, 3]
    assert z_pelvis == pytest.approx(0.066 + 0.374 + 0.422 + 0.07645, abs=1e-9)
    _pose(placo_robot, SEATED)
    sole = placo_robot.get_T_world_frame("r_foot_sole")
    assert np.allclose(sole[:3, 2], [0, 0, 1], atol=1e-5)  # feet flat when seated
    assert placo_robot.get_T_world_frame("l_knee")[0, 3] > 0.45
