"""Environment model: face frames, regions, signed distances (vs brute force) and the Ranger file.

Oracles are independent of the code under test: rotations from scipy, inside/outside from the
primitive's defining inequalities, distances from dense surface samples and a k-d tree,
gradients from central finite differences.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from contactplan.model.environment import Body, Environment, box_face, rpy_matrix
from contactplan.spec.environment import FACES, BodySpec, EnvironmentSpec

ROOT = Path(__file__).resolve().parents[1]
RANGER = ROOT / "environments" / "polaris_ranger.yaml"

BOX = BodySpec(
    name="box", shape="box", size=(0.4, 0.3, 0.2), position=(0.3, -0.2, 0.5), rpy=(0.3, -0.5, 1.1)
)
CYLINDER = BodySpec(
    name="cyl", shape="cylinder", radius=0.12, length=0.5, position=(-0.4, 0.3, 0.6),
    rpy=(1.2, 0.4, -0.7),
)  # fmt: skip
SPHERE = BodySpec(name="ball", shape="sphere", radius=0.15, position=(0.1, 0.5, 0.9))


def local(spec: BodySpec, points: np.ndarray) -> np.ndarray:
    """Points in the primitive's frame, with scipy's rotation (independent of rpy_matrix)."""
    rot = Rotation.from_euler("xyz", spec.rpy).as_matrix()
    return (points - np.asarray(spec.position)) @ rot


def inside(spec: BodySpec, points: np.ndarray) -> np.ndarray:
    """The primitive's defining inequalities."""
    p = local(spec, points)
    if spec.shape == "box":
        return np.all(np.abs(p) <= 0.5 * np.asarray(spec.size), axis=1)
    if spec.shape == "cylinder":
        return (np.hypot(p[:, 0], p[:, 1]) <= spec.radius) & (np.abs(p[:, 2]) <= spec.length / 2)
    return np.linalg.norm(p, axis=1) <= spec.radius


def surface_samples(spec: BodySpec, step: float) -> np.ndarray:
    """Dense points on the primitive's boundary, in the world frame."""
    rot = Rotation.from_euler("xyz", spec.rpy).as_matrix()
    pts: list[np.ndarray] = []
    if spec.shape == "box":
        h = 0.5 * np.asarray(spec.size)
        for axis in range(3):
            a, b = [i for i in range(3) if i != axis]
            ga = np.linspace(-h[a], h[a], int(2 * h[a] / step) + 1)
            gb = np.linspace(-h[b], h[b], int(2 * h[b] / step) + 1)
            ua, ub = (g.ravel() for g in np.meshgrid(ga, gb))
            for sign in (-1.0, 1.0):
                face = np.zeros((ua.size, 3))
                face[:, a], face[:, b], face[:, axis] = ua, ub, sign * h[axis]
                pts.append(face)
    elif spec.shape == "cylinder":
        r, hl = spec.radius, spec.length / 2
        ang = np.linspace(0, 2 * np.pi, int(2 * np.pi * r / step) + 1)
        zs = np.linspace(-hl, hl, int(2 * hl / step) + 1)
        aa, zz = (g.ravel() for g in np.meshgrid(ang, zs))
        pts.append(np.column_stack([r * np.cos(aa), r * np.sin(aa), zz]))
        g = np.linspace(-r, r, int(2 * r / step) + 1)
        gx, gy = (c.ravel() for c in np.meshgrid(g, g))
        disk = np.hypot(gx, gy) <= r
        for sign in (-1.0, 1.0):
            pts.append(np.column_stack([gx[disk], gy[disk], np.full(disk.sum(), sign * hl)]))
    else:
        n = int(4 * np.pi * spec.radius**2 / step**2)
        i = np.arange(n) + 0.5
        phi, theta = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i  # Fibonacci sphere
        unit = np.column_stack(
            [np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]
        )
        pts.append(spec.radius * unit)
    return np.concatenate(pts) @ rot.T + np.asarray(spec.position)


def env_of(*bodies: BodySpec, ground: bool = False, **extra) -> Environment:
    spec = EnvironmentSpec(
        name="test", ground={"height": -0.1} if ground else None, bodies=list(bodies), **extra
    )
    return Environment.from_spec(spec)


# ----------------------------------------------------------------------------- rotations, faces


def test_rpy_matrix_matches_scipy_extrinsic_xyz() -> None:
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-np.pi, np.pi, (20, 3)):
        expected = Rotation.from_euler("xyz", rpy).as_matrix()
        np.testing.assert_allclose(rpy_matrix(rpy), expected, atol=1e-12)


# (u, v, n) of each face of an unrotated box, written out from the convention table.
EXPECTED_AXES = {
    "top": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "bottom": ((1, 0, 0), (0, -1, 0), (0, 0, -1)),
    "front": ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
    "back": ((0, -1, 0), (0, 0, 1), (-1, 0, 0)),
    "left": ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
    "right": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
}


def test_face_axes_of_an_axis_aligned_box_follow_the_documented_table() -> None:
    spec = BodySpec(name="b", shape="box", size=(0.4, 0.6, 0.2), position=(1.0, 2.0, 3.0))
    env = env_of(spec)
    half = {"top": 0.1, "bottom": 0.1, "front": 0.2, "back": 0.2, "left": 0.3, "right": 0.3}
    for face, (u, v, n) in EXPECTED_AXES.items():
        s = env.surfaces[f"b.{face}"]
        np.testing.assert_allclose(s.rotation, np.column_stack([u, v, n]), atol=1e-15)
        np.testing.assert_allclose(s.origin, np.array([1.0, 2.0, 3.0]) + half[face] * np.array(n))
        extents = np.abs(np.array([u, v])) @ np.array([0.2, 0.3, 0.1])
        np.testing.assert_allclose(s.half_extents, extents)


@pytest.mark.parametrize("face", FACES)
def test_face_frames_are_right_handed_and_lie_on_the_box(face: str) -> None:
    env = env_of(BOX)
    s = env.surfaces[f"box.{face}"]
    R = s.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(np.cross(s.u_axis, s.v_axis), s.normal, atol=1e-12)
    rng = np.random.default_rng(1)
    uv = rng.uniform(-1, 1, (200, 2)) * (np.asarray(s.half_extents) - 1e-3)
    on_face = s.point(uv)
    eps = 1e-4
    # Independent inside test: a step along +n leaves the box, along -n enters it.
    assert not inside(BOX, on_face + eps * s.normal).any()
    assert inside(BOX, on_face - eps * s.normal).all()
    np.testing.assert_allclose(env.signed_distance(on_face), 0.0, atol=1e-12)
    np.testing.assert_allclose(env.signed_distance(on_face + eps * s.normal), eps, atol=1e-12)
    np.testing.assert_allclose(env.signed_distance(on_face - eps * s.normal), -eps, atol=1e-12)
    # Just past the face edges is off the face and outside the box.
    beyond = s.point(np.column_stack([np.full(50, s.half_extents[0] + 0.01), uv[:50, 1]]))
    assert not np.any(s.contains(s.to_uv(beyond)))
    assert not inside(BOX, beyond - eps * s.normal).any()


def test_surface_coordinates_round_trip() -> None:
    s = env_of(BOX).surfaces["box.left"]
    rng = np.random.default_rng(2)
    uv = rng.uniform(-0.2, 0.2, (30, 2))
    np.testing.assert_allclose(s.to_uv(s.point(uv)), uv, atol=1e-12)
    off = s.point(uv) + 0.07 * s.normal
    np.testing.assert_allclose(s.to_uv(off), uv, atol=1e-12)
    np.testing.assert_allclose(s.height(off), 0.07, atol=1e-12)
    assert s.contains((0.0, 0.0))
    assert s.contains((0.19, 0.09)) and not s.contains((0.19, 0.09), margin=0.02)
    assert not s.contains((0.21, 0.0))


def test_obstacles_have_no_surfaces_and_ground_has_one() -> None:
    pedal = BodySpec(
        name="pedal", shape="box", size=(0.1, 0.1, 0.1), position=(0, 0, 1), obstacle=True
    )
    env = env_of(BOX, pedal, CYLINDER, ground=True)
    assert {n for n in env.surfaces if n.startswith("box.")} == {f"box.{f}" for f in FACES}
    assert not any(n.startswith(("pedal.", "cyl.")) for n in env.surfaces)
    assert set(env.obstacles) == {"pedal"}
    g = env.surfaces["ground.top"]
    np.testing.assert_allclose(g.origin, [0, 0, -0.1])
    np.testing.assert_allclose(g.normal, [0, 0, 1])
    assert g.half_extents[0] >= 100.0 and g.friction == 0.8
    with pytest.raises(KeyError, match="known"):
        env.surface("pedal.top")


def test_bad_environments_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown surface"):
        env_of(BOX, regions={"r": {"surface": "box.roof", "size": (0.1, 0.1)}})
    with pytest.raises(ValueError, match="twice"):
        env_of(BOX, BOX)
    with pytest.raises(ValueError, match="reserved"):
        env_of(BodySpec(name="ground", shape="sphere", radius=1.0, position=(0, 0, 0)))
    with pytest.raises(ValueError, match="not a box"):
        box_face(Body.from_spec(SPHERE), "top")


# ------------------------------------------------------------------------------------ regions


def test_region_containment() -> None:
    env = env_of(
        BOX,
        regions={
            "inside": {"surface": "box.top", "center": (0.05, -0.02), "size": (0.2, 0.1)},
            "edge": {"surface": "box.top", "center": (0.1, 0.0), "size": (0.2, 0.3)},
            "over": {"surface": "box.top", "center": (0.15, 0.0), "size": (0.2, 0.1)},
        },
    )
    r = env.regions["inside"]
    assert r.contains_on_surface()
    assert env.regions["edge"].contains_on_surface()  # touches the face edges exactly
    assert not env.regions["over"].contains_on_surface()
    assert env.problems() == ["region 'over' extends beyond its surface 'box.top'"]
    np.testing.assert_allclose(r.lower, [-0.05, -0.07])
    np.testing.assert_allclose(r.upper, [0.15, 0.03])
    inside_uv = np.array([[0.0, 0.0], [-0.05, -0.07], [0.15, 0.03], [0.1, -0.06]])
    outside_uv = np.array([[-0.051, 0.0], [0.0, 0.031], [0.2, 0.0]])
    assert r.contains(inside_uv).all() and not r.contains(outside_uv).any()
    assert not r.contains((0.14, 0.0), margin=0.02)
    corners = r.corners()
    assert inside(BOX, corners - 1e-6 * r.surface.normal).all()
    n = np.cross(corners[1] - corners[0], corners[2] - corners[1])
    assert n @ r.surface.normal > 0  # counter-clockwise about the normal


# --------------------------------------------------------------------------- signed distances


def random_points(spec: BodySpec, n: int, seed: int) -> np.ndarray:
    """Points in a cube around the primitive, about a third of them inside it."""
    extent = {"box": 0.25, "cylinder": 0.27, "sphere": 0.2}[spec.shape]
    rng = np.random.default_rng(seed)
    return np.asarray(spec.position) + rng.uniform(-extent, extent, (n, 3))


@pytest.mark.parametrize("spec", [BOX, CYLINDER, SPHERE], ids=lambda s: s.shape)
def test_signed_distance_matches_brute_force_sampling(spec: BodySpec) -> None:
    step = 0.002
    samples = surface_samples(spec, step)
    tree = cKDTree(samples)
    points = random_points(spec, 400, seed=3)
    brute = tree.query(points)[0] * np.where(inside(spec, points), -1.0, 1.0)
    env = env_of(spec)
    ours = env.signed_distance(points)
    # Sample distances exceed the true ones in magnitude, by at most about the spacing.
    assert np.all(np.abs(ours) <= np.abs(brute) + 1e-12)
    np.testing.assert_allclose(ours, brute, atol=step)
    assert np.sum(ours < 0) > 50 and np.sum(ours > 0) > 50  # both signs were exercised
    body_d, body_g = Body.from_spec(spec).signed_distance(points)
    np.testing.assert_allclose(body_d, ours, atol=1e-12)


@pytest.mark.parametrize("spec", [BOX, CYLINDER, SPHERE], ids=lambda s: s.shape)
def test_gradient_matches_finite_differences(spec: BodySpec) -> None:
    env = env_of(spec)
    points = random_points(spec, 300, seed=4)
    grad = env.signed_distance_gradient(points, 0.05)
    h = 1e-6
    fd = np.column_stack(
        [
            (env.signed_distance(points + h * e, 0.05) - env.signed_distance(points - h * e, 0.05))
            / (2 * h)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(grad, fd, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-12)


def test_environment_takes_the_nearest_body_and_subtracts_radii() -> None:
    env = env_of(BOX, CYLINDER, SPHERE, ground=True)
    points = np.random.default_rng(5).uniform(-1.0, 1.5, (500, 3))
    radii = np.random.default_rng(6).uniform(0.0, 0.1, 500)
    per_body = np.column_stack(
        [Body.from_spec(s).signed_distance(points)[0] for s in (BOX, CYLINDER, SPHERE)]
        + [points[:, 2] + 0.1]
    )
    names = np.array(["box", "cyl", "ball", "ground"])
    q = env.query(points, radii)
    np.testing.assert_allclose(q.distance, per_body.min(axis=1) - radii, atol=1e-12)
    assert list(q.body) == list(names[per_body.argmin(axis=1)])
    grounded = np.array(q.body) == "ground"
    assert grounded.any()
    np.testing.assert_allclose(q.gradient[grounded], [[0, 0, 1]] * grounded.sum())
    # Excluding bodies, globally or per point.
    q2 = env.query(points, radii, exclude=("ground", "box"))
    np.testing.assert_allclose(q2.distance, per_body[:, 1:3].min(axis=1) - radii, atol=1e-12)
    per_point = [("cyl",) if i % 2 else () for i in range(500)]
    q3 = env.query(points, radii, exclude_per_point=per_point)
    masked = per_body.copy()
    masked[1::2, 1] = np.inf
    np.testing.assert_allclose(q3.distance, masked.min(axis=1) - radii, atol=1e-12)
    with pytest.raises(KeyError, match="unknown"):
        env.query(points, radii, exclude=("dashboard",))


def test_nothing_to_collide_with_is_infinitely_far() -> None:
    env = env_of(SPHERE)
    q = env.query(np.zeros((3, 3)), 0.1, exclude=("ball",))
    assert np.all(np.isinf(q.distance)) and np.all(q.gradient == 0) and q.body == [None] * 3


def test_stepping_along_the_gradient_changes_the_distance_by_the_step() -> None:
    env = env_of(BOX, CYLINDER, SPHERE)
    points = np.random.default_rng(7).uniform(-1.0, 1.5, (300, 3))
    q = env.query(points)
    outside = q.distance > 0.02
    stepped = env.signed_distance(points[outside] - 0.01 * q.gradient[outside])
    np.testing.assert_allclose(stepped, q.distance[outside] - 0.01, atol=1e-9)


def test_surfaces_agree_with_the_spec_checker() -> None:
    """The file checker (spec layer) and this model list the same surfaces and extents."""
    from contactplan.spec.project import surface_names

    pedal = BodySpec(
        name="pedal", shape="box", size=(0.1, 0.2, 0.3), position=(0, 0, 1), obstacle=True
    )
    spec = EnvironmentSpec(name="t", bodies=[BOX, CYLINDER, SPHERE, pedal])
    model = Environment.from_spec(spec)
    checker = surface_names(spec)
    assert set(model.surfaces) == set(checker)
    for name, half in checker.items():
        np.testing.assert_allclose(model.surfaces[name].half_extents, half)


# ---------------------------------------------------------------------------- the Ranger file


@pytest.fixture(scope="module")
def ranger() -> Environment:
    spec = EnvironmentSpec.model_validate(yaml.safe_load(RANGER.read_text()))
    return Environment.from_spec(spec)


def test_ranger_file_validates_and_has_the_task_vocabulary(ranger: Environment) -> None:
    names = {
        "floor_pan", "seat_base", "seat_jig", "seat_back", "dashboard", "dash_bar",
        "rollcage_front_post", "rollcage_rear_post", "accel_pedal", "platform", "seat_frame",
    }  # fmt: skip
    assert names <= set(ranger.bodies)
    assert ranger.bodies["rollcage_front_post"].shape == "cylinder"
    assert ranger.bodies["rollcage_rear_post"].shape == "cylinder"
    assert ranger.bodies["accel_pedal"].obstacle
    assert ranger.ground_friction == 0.8 and ranger.bodies["seat_jig"].friction == 1.0
    for surface in ("floor_pan.top", "seat_jig.top", "dash_bar.top", "dash_bar.back",
                    "platform.top", "seat_frame.top", "ground.top"):  # fmt: skip
        assert surface in ranger.surfaces
    assert ranger.problems() == []


def test_ranger_frame_and_layout(ranger: Environment) -> None:
    s = ranger.surfaces
    # Origin on the ground below the centre of the seat jig top.
    np.testing.assert_allclose(s["seat_jig.top"].origin[:2], 0.0, atol=1e-12)
    assert ranger.ground_height == 0.0
    np.testing.assert_allclose(s["seat_jig.top"].normal, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(s["dash_bar.back"].normal, [-1, 0, 0], atol=1e-12)
    floor, platform = s["floor_pan.top"].origin[2], s["platform.top"].origin[2]
    assert abs(platform - floor) <= 0.03  # egress platform at about floor height
    assert 0.3 < floor < 0.5  # above the ~0.3 m ground clearance
    assert s["dash_bar.back"].origin[0] > 0.3 > s["seat_back.front"].origin[0]
    # Robot exits to -y: platform beside the vehicle on that side.
    jig_edge = s["seat_jig.right"].origin[1]
    assert s["platform.top"].point((0, s["platform.top"].half_extents[1]))[1] < jig_edge


def test_ranger_toe_region_is_on_the_platform_right_of_the_seat(ranger: Environment) -> None:
    region = ranger.regions["platform_toe_area"]
    assert region.surface.name == "platform.top" and region.contains_on_surface()
    np.testing.assert_allclose(region.size, [0.16, 0.12])
    jig_edge = ranger.surfaces["seat_jig.right"].origin[1]
    corners = region.corners()
    lateral = jig_edge - corners[:, 1]
    # 0.37..0.49 m right of the jig edge: the whole sole lands on the platform, and a left
    # sole (13 cm wide) fits beside it on the platform, clear of the floor pan's edge
    assert lateral.min() >= 0.37 - 1e-9 and lateral.max() <= 0.49 + 1e-9
    platform_edge = ranger.surfaces["platform.top"].point(
        (0, ranger.surfaces["platform.top"].half_extents[1]))[1]
    assert corners[:, 1].max() + 0.065 + 0.13 <= platform_edge
    # The region is free space: a toe-sized sphere resting on it touches only the platform.
    uv = np.random.default_rng(8).uniform(region.lower, region.upper, (100, 2))
    centres = region.point(uv) + 0.021 * region.surface.normal
    q = ranger.query(centres, 0.02)
    assert np.all(q.distance == pytest.approx(0.001, abs=1e-9))
    assert set(q.body) == {"platform"}


# The seated nominal pose reported for the task's phase 0 (docs/environment-polaris-ranger.md):
# pelvis level at (0, 0, 1.02), hips and knees at about 89 degrees, soles flat on the floor,
# left wrist on the dash bar's top rear edge, right wrist on the seat frame.
SEATED_BASE = ((0.0, 0.0, 1.02), (0.0, 0.0, 0.0, 1.0))  # xyz, quaternion xyzw
SEATED_JOINTS = {
    "l_leg_hpy": -1.5559, "l_leg_kny": 1.553, "l_leg_aky": 0.003,
    "r_leg_hpy": -1.5559, "r_leg_kny": 1.553, "r_leg_aky": 0.003,
    "l_arm_shz": -0.8794, "l_arm_shx": -0.9613, "l_arm_ely": 0.8316, "l_arm_elx": 2.2358,
    "r_arm_shz": -0.2866, "r_arm_shx": 1.4344, "r_arm_ely": 2.4568, "r_arm_elx": -0.7216,
}  # fmt: skip


def test_atlas_fits_the_ranger_seated(ranger: Environment) -> None:
    """Forward kinematics of the real URDF in the seated pose against the environment."""
    import xml.etree.ElementTree as ET

    placo = pytest.importorskip("placo")
    urdf = ROOT / "robots" / "atlas" / "atlas.urdf"
    if not urdf.exists():
        pytest.skip("robots/atlas/atlas.urdf is not there")
    robot = placo.RobotWrapper(str(urdf))
    base = np.eye(4)
    base[:3, 3] = SEATED_BASE[0]
    base[:3, :3] = Rotation.from_quat(SEATED_BASE[1]).as_matrix()
    robot.set_T_world_frame("pelvis", base)
    for joint, value in SEATED_JOINTS.items():
        robot.set_joint(joint, value)
    robot.update_kinematics()

    def at(frame: str) -> np.ndarray:
        return robot.get_T_world_frame(frame)[:3, 3]

    s = ranger.surfaces
    seat, floor = s["seat_jig.top"], s["floor_pan.top"]
    assert seat.height(at("pelvis_bottom")) == pytest.approx(0.0, abs=1e-3)
    assert seat.contains(seat.to_uv(at("pelvis_bottom")), margin=0.05)
    for side in "lr":
        for corner in ("c_fl", "c_fr", "c_bl", "c_br"):
            p = at(f"{side}_foot_{corner}")
            assert floor.height(p) == pytest.approx(0.0, abs=0.01)
            assert floor.contains(floor.to_uv(p))
        assert at(f"{side}_knee")[0] < s["dashboard.back"].origin[0] - 0.03
    assert at("chest")[0] < s["dash_bar.back"].origin[0]
    assert s["dash_bar.top"].height(at("l_wrist")) == pytest.approx(0.0, abs=0.01)
    assert s["seat_frame.top"].height(at("r_wrist")) == pytest.approx(0.0, abs=0.01)
    # Every collision sphere of the URDF clears the car, except where it is meant to touch.
    touching = {
        "l_foot": "floor_pan", "r_foot": "floor_pan", "pelvis": "seat_jig",
        "l_ufarm": "dash_bar", "r_ufarm": "seat_frame",
    }  # fmt: skip
    centres, radii, exclude = [], [], []
    for link in ET.parse(urdf).getroot().iter("link"):
        for collision in link.iterfind("collision/geometry/sphere/../.."):
            origin = collision.find("origin")
            xyz = np.array(origin.get("xyz").split(), float) if origin is not None else np.zeros(3)
            T = robot.get_T_world_frame(link.get("name"))
            centres.append(T[:3, :3] @ xyz + T[:3, 3])
            radii.append(float(collision.find("geometry/sphere").get("radius")))
            exclude.append((touching[link.get("name")],) if link.get("name") in touching else ())
    assert len(centres) > 30  # shoulders, elbows, wrists, hips, knees, ankles, sole corners
    clearance = ranger.signed_distance(
        np.array(centres), np.array(radii), exclude_per_point=exclude
    )
    assert clearance.min() > -1e-3
