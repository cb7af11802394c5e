"""PyBullet hardware emulator: physics checked against analytical and independent oracles.

Small robots are generated as URDF in a tmpdir: a box body (the "foot", with a sole frame at
its bottom face) carrying a chain of rod links that have no collision geometry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from contactplan.control.hardware import Hardware
from contactplan.emulator import Camera, Emulator, SensorNoise, render_configuration
from contactplan.emulator.render import render_configurations
from contactplan.spec.environment import BodySpec, EnvironmentSpec, GroundSpec
from contactplan.spec.robot import FootSpec, RobotSpec, ServoGroupSpec

G = 9.81
BOX = (0.4, 0.3, 0.2)  # body extents [m]
COM = (0.02, -0.015, 0.01)  # body centre of mass in its link frame [m]
COM_RPY = (0.1, -0.2, 0.3)  # body inertial frame orientation
ROD_LENGTH = 0.3
ROD_MASS = 1.5
EFFORT = 20.0

_TINY = (
    '<inertial><origin xyz="0 0 0"/><mass value="0.0001"/>'
    '<inertia ixx="1e-8" ixy="0" ixz="0" iyy="1e-8" iyz="0" izz="1e-8"/></inertial>'
)


def _frame(name: str, parent: str, xyz: tuple[float, float, float]) -> str:
    x, y, z = xyz
    return (
        f'<link name="{name}">{_TINY}</link>'
        f'<joint name="{name}_fixed" type="fixed"><parent link="{parent}"/>'
        f'<child link="{name}"/><origin xyz="{x} {y} {z}"/></joint>'
    )


def rod_inertia(mass: float, length: float) -> float:
    """Inertia of a thin rod about its centre, perpendicular to it."""
    return mass * length**2 / 12.0


def make_urdf(tmp: Path, body_mass: float, rods: int) -> Path:
    """A box body with `rods` revolute (about y) rods hanging from its +y side."""
    sx, sy, sz = BOX
    i_box = [body_mass / 12.0 * (b**2 + c**2) for b, c in ((sy, sz), (sx, sz), (sx, sy))]
    parts = [
        '<?xml version="1.0"?><robot name="testbot">',
        '<link name="body"><inertial>'
        f'<origin xyz="{COM[0]} {COM[1]} {COM[2]}" rpy="{COM_RPY[0]} {COM_RPY[1]} {COM_RPY[2]}"/>'
        f'<mass value="{body_mass}"/><inertia ixx="{i_box[0]}" ixy="0" ixz="0" '
        f'iyy="{i_box[1]}" iyz="0" izz="{i_box[2]}"/></inertial>'
        f'<visual><geometry><box size="{sx} {sy} {sz}"/></geometry></visual>'
        f'<collision><geometry><box size="{sx} {sy} {sz}"/></geometry></collision></link>',
        _frame("body_sole", "body", (0.0, 0.0, -sz / 2)),
        _frame("body_toe", "body", (sx / 2, 0.0, -sz / 2)),
    ]
    for i, (cx, cy) in enumerate([(1, 1), (1, -1), (-1, -1), (-1, 1)]):
        parts.append(_frame(f"body_c{i}", "body", (cx * sx / 2, cy * sy / 2, -sz / 2)))
    parent, origin = "body", (0.0, sy / 2 + 0.05, sz / 2)
    i_rod = rod_inertia(ROD_MASS, ROD_LENGTH)
    for k in range(rods):
        name = f"rod{k}"
        parts.append(
            f'<link name="{name}"><inertial><origin xyz="0 0 {-ROD_LENGTH / 2}"/>'
            f'<mass value="{ROD_MASS}"/><inertia ixx="{i_rod}" ixy="0" ixz="0" iyy="{i_rod}" '
            f'iyz="0" izz="1e-4"/></inertial>'
            f'<visual><origin xyz="0 0 {-ROD_LENGTH / 2}"/><geometry>'
            f'<cylinder radius="0.02" length="{ROD_LENGTH}"/></geometry></visual></link>'
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="{name}"/>'
            f'<origin xyz="{origin[0]} {origin[1]} {origin[2]}"/><axis xyz="0 1 0"/>'
            f'<limit lower="-3.0" upper="3.0" effort="{EFFORT}" velocity="50"/></joint>'
        )
        parent, origin = name, (0.0, 0.0, -ROD_LENGTH)
    parts.append("</robot>")
    path = tmp / f"testbot_{rods}.urdf"
    path.write_text("\n".join(parts))
    return path


def box_spec() -> RobotSpec:
    return RobotSpec(
        name="testbot",
        urdf="testbot.urdf",
        base_link="body",
        torso_link="body",
        points={"sole": "body_sole"},
        feet={
            "box": FootSpec(
                link="body",
                sole="body_sole",
                toe="body_toe",
                corners=[f"body_c{i}" for i in range(4)],
            )
        },
        servo=[ServoGroupSpec(joints=".*", kp=0.0, kd=0.0)],
    )


def resting_q(rods: int, z: float = BOX[2] / 2, yaw: float = 0.0) -> np.ndarray:
    quat = Rotation.from_euler("z", yaw).as_quat()
    return np.concatenate([[0.1, -0.2, z], quat, np.zeros(rods)])


FLAT = EnvironmentSpec(name="flat", ground=GroundSpec(height=0.0, friction=0.8))


def run(emu: Emulator, seconds: float, torques: np.ndarray | None = None) -> None:
    tau = np.zeros(len(emu.joint_names)) if torques is None else torques
    for _ in range(round(seconds / emu.dt)):
        emu.write(tau)
        emu.step()


# -- placement, frames and joint order ----------------------------------------------------------


def test_emulator_is_a_hardware(tmp_path: Path) -> None:
    with Emulator(box_spec(), FLAT, resting_q(2), urdf=make_urdf(tmp_path, 10.0, 2)) as emu:
        hw: Hardware = emu
        assert hw.dt == 0.001 and hw.joint_names == ["j0", "j1"]
        data = hw.read()
        assert data.q.shape == (2,) and set(data.foot_wrench) == {"box"}


def _pinocchio_poses(urdf: Path, q: np.ndarray) -> dict[str, pin.SE3]:
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return {f.name: data.oMf[i] for i, f in enumerate(model.frames) if f.type == pin.BODY}


def _check_poses_against_pinocchio(emu: Emulator, urdf: Path, q: np.ndarray) -> None:
    # PyBullet's link kinematics carry ~1e-7 single-precision round-off.
    oracle = _pinocchio_poses(urdf, q)
    poses = emu.link_poses()
    assert set(oracle) <= set(poses)
    for name, placement in oracle.items():
        pos, quat = poses[name]
        np.testing.assert_allclose(pos, placement.translation, atol=1e-6, err_msg=name)
        rot = Rotation.from_quat(quat).as_matrix()
        np.testing.assert_allclose(rot, placement.rotation, atol=1e-6, err_msg=name)


def test_placement_matches_pinocchio_kinematics(tmp_path: Path) -> None:
    """The base's inertial offset and the joint mapping are right if every link agrees."""
    urdf = make_urdf(tmp_path, 10.0, 2)
    quat = Rotation.from_euler("xyz", [0.3, -0.4, 1.2]).as_quat()
    q0 = np.concatenate([[0.5, -0.3, 2.0], quat, [0.7, -1.1]])
    with Emulator(box_spec(), EnvironmentSpec(name="void", ground=None), q0, urdf=urdf) as emu:
        truth = emu.truth()
        np.testing.assert_allclose(truth.q, q0, atol=1e-12)
        np.testing.assert_allclose(emu.read().q, [0.7, -1.1], atol=1e-12)
        _check_poses_against_pinocchio(emu, urdf, q0)
        np.testing.assert_allclose(emu.read().imu_orientation, quat, atol=1e-12)


ATLAS_URDF = Path(__file__).resolve().parents[1] / "robots" / "atlas" / "atlas.urdf"
ATLAS_YAML = ATLAS_URDF.parent / "robot.yaml"
needs_atlas = pytest.mark.skipif(
    not ATLAS_YAML.is_file(), reason="robots/atlas/robot.yaml not written yet"
)


@needs_atlas
def test_atlas_placement_and_joint_order_match_pinocchio() -> None:
    model = pin.buildModelFromUrdf(str(ATLAS_URDF), pin.JointModelFreeFlyer())
    rng = np.random.default_rng(4)
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    q[:3] = rng.normal(size=3)
    q[7:] = rng.uniform(model.lowerPositionLimit[7:], model.upperPositionLimit[7:])
    # pinocchio's random quaternion comes from its own (unseeded) generator, with either
    # sign; q and -q are the same orientation
    if q[6] < 0:
        q[3:7] = -q[3:7]
    void = EnvironmentSpec(name="void", ground=None)
    with Emulator.from_files(ATLAS_YAML, _write_env(void), q) as emu:
        assert emu.joint_names == list(model.names[2:])
        truth = emu.truth().q.copy()
        if truth[6] < 0:
            truth[3:7] = -truth[3:7]
        np.testing.assert_allclose(truth, q, atol=1e-9)
        _check_poses_against_pinocchio(emu, ATLAS_URDF, q)


def _write_env(env: EnvironmentSpec) -> Path:
    import tempfile

    import yaml

    path = Path(tempfile.mkdtemp()) / "env.yaml"
    path.write_text(yaml.safe_dump(env.model_dump(mode="json")))
    return path


def test_environment_primitives_are_where_the_spec_puts_them(tmp_path: Path) -> None:
    import pybullet as p

    env = EnvironmentSpec(
        name="props",
        ground=GroundSpec(height=-0.5, friction=0.8),
        bodies=[
            BodySpec(
                name="crate",
                shape="box",
                size=(1.0, 0.6, 0.4),
                position=(3, 0, 0.2),
                rpy=(0.0, 0.0, 0.7),
            ),
            BodySpec(
                name="tilted",
                shape="box",
                size=(1.0, 1.0, 0.2),
                position=(6, 0, 0),
                rpy=(0.3, 0.0, 0.0),
            ),
            BodySpec(name="post", shape="cylinder", radius=0.1, length=0.8, position=(0, 3, 0.4)),
            BodySpec(name="ball", shape="sphere", radius=0.25, position=(3, 3, 1.0)),
        ],
    )
    q0 = resting_q(1, z=5.0)
    with Emulator(box_spec(), env, q0, urdf=make_urdf(tmp_path, 10.0, 1)) as emu:
        assert sorted(emu.environment.values()) == ["ball", "crate", "ground", "post", "tilted"]
        probes = {  # (x, y) -> (expected body, expected top height)
            (3.0, 0.0): ("crate", 0.4),
            (3 + 0.48 * np.cos(0.7), 0.48 * np.sin(0.7)): ("crate", 0.4),  # along the yawed x
            (3.45, -0.25): ("ground", -0.5),  # inside the crate's extents were it not yawed
            (6.0, 0.0): ("tilted", 0.1 / np.cos(0.3)),
            (6.0, 0.3): ("tilted", 0.1 / np.cos(0.3) + 0.3 * np.tan(0.3)),
            (0.0, 3.0): ("post", 0.8),
            (3.0, 3.0): ("ball", 1.25),
            (3.0, 3.2): ("ball", 1.0 + np.sqrt(0.25**2 - 0.2**2)),
            (0.0, -3.0): ("ground", -0.5),
        }
        for (x, y), (name, z) in probes.items():
            hit = p.rayTest([x, y, 3.0], [x, y, -3.0], physicsClientId=emu.physics_client)[0]
            assert emu.environment.get(hit[0]) == name, (x, y)
            assert hit[3][2] == pytest.approx(z, abs=1e-3), (x, y)  # rays are single precision


# -- contact forces -------------------------------------------------------------------------------


def _total_mass(urdf: Path) -> tuple[float, np.ndarray]:
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    pin.centerOfMass(model, data, q)
    return float(sum(i.mass for i in model.inertias)), data.com[0].copy()


def test_box_resting_on_ground_weighs_m_g(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 12.5, 1)
    mass, com = _total_mass(urdf)  # com in the body frame at the neutral configuration
    with Emulator(box_spec(), FLAT, resting_q(1, yaw=0.4), urdf=urdf) as emu:
        run(emu, 1.0)
        for _ in range(100):
            emu.step()
            w = emu.read().foot_wrench["box"]
            np.testing.assert_allclose(w[2], mass * G, rtol=0.01)
            assert np.linalg.norm(w[:2]) < 0.01 * mass * G
            # Centre of pressure under the centre of mass: tau = (com - sole) x f.
            lever = com - np.array([0.0, 0.0, -BOX[2] / 2])
            expected = np.cross(lever, [0.0, 0.0, mass * G])
            np.testing.assert_allclose(w[3:5], expected[:2], atol=0.01 * mass * G * 0.05)
        truth = emu.truth()
        assert [(c.link, c.body) for c in truth.contacts] == [("body", "ground")]
        np.testing.assert_allclose(truth.contacts[0].normal_force, mass * G, rtol=0.01)
        np.testing.assert_allclose(truth.position[2], BOX[2] / 2, atol=2e-3)
        accel = emu.read().imu_linear_acceleration
        np.testing.assert_allclose(accel, [0.0, 0.0, G], atol=0.05)


def _slope(angle: float, friction: float) -> EnvironmentSpec:
    return EnvironmentSpec(
        name="slope",
        ground=None,
        bodies=[
            BodySpec(
                name="ramp",
                shape="box",
                size=(4.0, 2.0, 0.2),
                position=(0.0, 0.0, -0.1),
                rpy=(0.0, -angle, 0.0),  # rises along +x
                friction=friction,
            )
        ],
    )


def _on_slope(angle: float, rods: int) -> np.ndarray:
    quat = Rotation.from_euler("y", -angle).as_quat()
    # The ramp's top face passes through its centre (0, 0, -0.1) + R (0, 0, 0.1).
    up = [0.0, 0.0, -0.1] + Rotation.from_euler("y", -angle).apply([0.0, 0.0, 0.1 + BOX[2] / 2])
    hanging = np.zeros(rods)
    hanging[:1] = angle  # the rod hangs plumb (at rest) on the tilted body
    return np.concatenate([up, quat, hanging])


def test_static_friction_on_a_slope_balances_gravity(tmp_path: Path) -> None:
    """Friction holds a box on a 25 deg slope (mu 0.8): contact force = weight, upwards."""
    angle = np.radians(25.0)
    urdf = make_urdf(tmp_path, 12.5, 1)
    mass, _ = _total_mass(urdf)
    with Emulator(box_spec(), _slope(angle, 0.8), _on_slope(angle, 1), urdf=urdf) as emu:
        run(emu, 1.0, np.zeros(1))
        start = emu.truth().position
        run(emu, 0.5, np.zeros(1))
        assert np.linalg.norm(emu.truth().position - start) < 1e-3
        data = emu.read()
        # Sole frame is tilted with the slope: the weight appears with a downhill component.
        expected = Rotation.from_euler("y", -angle).inv().apply([0.0, 0.0, mass * G])
        np.testing.assert_allclose(data.foot_wrench["box"][:3], expected, atol=0.01 * mass * G)
        world = sum(c.force for c in emu.contacts())
        np.testing.assert_allclose(world, [0.0, 0.0, mass * G], atol=0.01 * mass * G)
        gravity_in_body = Rotation.from_euler("y", -angle).inv().apply([0.0, 0.0, G])
        np.testing.assert_allclose(data.imu_linear_acceleration, gravity_in_body, atol=0.05)


def test_sliding_box_follows_coulomb_friction(tmp_path: Path) -> None:
    """On a 30 deg slope with mu 0.3 the box slides at a = g (sin - mu cos)."""
    angle, mu = np.radians(30.0), 0.3
    urdf = make_urdf(tmp_path, 12.5, 0)  # a bare box: no swinging rod to disturb it
    with Emulator(box_spec(), _slope(angle, mu), _on_slope(angle, 0), urdf=urdf) as emu:
        run(emu, 0.2)
        v0, t0 = emu.truth().linear_velocity, emu.time
        run(emu, 0.5)
        accel = (emu.truth().linear_velocity - v0) / (emu.time - t0)
        downhill = np.array([-np.cos(angle), 0.0, -np.sin(angle)])
        expected = G * (np.sin(angle) - mu * np.cos(angle))
        np.testing.assert_allclose(accel @ downhill, expected, rtol=0.03)


# -- actuation ------------------------------------------------------------------------------------


def _pendulum_rhs(_t: float, y: np.ndarray) -> list[float]:
    c = ROD_LENGTH / 2
    inertia = rod_inertia(ROD_MASS, ROD_LENGTH) + ROD_MASS * c**2
    return [y[1], -ROD_MASS * G * c * np.sin(y[0]) / inertia]


def test_unactuated_joint_swings_like_a_pendulum(tmp_path: Path) -> None:
    """Zero torque: the rod swings freely (velocity motors are off) at the analytic rate."""
    urdf = make_urdf(tmp_path, 1000.0, 1)  # a heavy body resting on the ground as the pivot
    q0 = resting_q(1)
    q0[7] = 1.0
    times = np.arange(1, 1001) * 1e-3
    oracle = solve_ivp(_pendulum_rhs, (0, 1.0), [1.0, 0.0], t_eval=times, rtol=1e-10, atol=1e-12)
    with Emulator(box_spec(), FLAT, q0, urdf=urdf) as emu:
        angles = []
        for _ in times:
            emu.write(np.zeros(1))
            emu.step()
            angles.append(emu.read().q[0])
    assert np.ptp(angles) > 1.9  # it really swung
    np.testing.assert_allclose(angles, oracle.y[0], atol=5e-3)


def test_torque_is_clipped_at_the_effort_limit(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 1000.0, 1)
    c = ROD_LENGTH / 2
    inertia = rod_inertia(ROD_MASS, ROD_LENGTH) + ROD_MASS * c**2
    with Emulator(box_spec(), FLAT, resting_q(1), urdf=urdf) as emu:
        emu.write(np.array([10.0 * EFFORT]))
        emu.step()
        data = emu.read()
        np.testing.assert_allclose(data.tau, [EFFORT])
        # The physics got the clipped torque: hanging rod, no gravity moment at q = 0.
        np.testing.assert_allclose(data.dq[0], EFFORT / inertia * emu.dt, rtol=0.01)
        emu.write(np.array([-0.5 * EFFORT]))
        emu.step()
        np.testing.assert_allclose(emu.read().tau, [-0.5 * EFFORT])
        info = emu.info()
        assert info["clip_count"] == 1 and info["clip_ratio"] == pytest.approx(0.5)
        assert info["clip_count_per_joint"] == {"j0": 1}
        with pytest.raises(ValueError):
            emu.write(np.array([np.nan]))
        with pytest.raises(ValueError):
            emu.write(np.zeros(2))


# -- IMU ------------------------------------------------------------------------------------------


def test_free_fall_accelerates_at_g_and_imu_reads_zero(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 2)
    quat = Rotation.from_euler("xyz", [0.5, 0.3, -0.8]).as_quat()
    q0 = np.concatenate([[0.0, 0.0, 10.0], quat, [0.4, -0.6]])
    with Emulator(box_spec(), EnvironmentSpec(name="void", ground=None), q0, urdf=urdf) as emu:
        for _ in range(500):
            emu.write(np.zeros(2))
            emu.step()
            imu = emu.read()
            assert np.linalg.norm(imu.imu_linear_acceleration) < 1e-6
            assert np.linalg.norm(imu.imu_angular_velocity) < 1e-9
        truth = emu.truth()
        np.testing.assert_allclose(truth.linear_velocity, [0, 0, -G * emu.time], atol=1e-9)
        np.testing.assert_allclose(truth.position[2], 10.0 - 0.5 * G * emu.time**2, atol=5e-3)
        np.testing.assert_allclose(truth.q[7:], [0.4, -0.6], atol=1e-9)
        assert truth.contacts == []


def test_truth_velocity_follows_the_pinocchio_convention(tmp_path: Path) -> None:
    """Driving a rod spins the free-floating body: v integrates q the way pinocchio does."""
    urdf = make_urdf(tmp_path, 10.0, 2)
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    quat = Rotation.from_euler("xyz", [0.2, -0.5, 0.9]).as_quat()
    q0 = np.concatenate([[0.0, 0.0, 5.0], quat, [0.3, 0.2]])
    with Emulator(box_spec(), EnvironmentSpec(name="void", ground=None), q0, urdf=urdf) as emu:
        states = []
        for _ in range(300):
            emu.write(np.array([EFFORT, -0.5 * EFFORT]))
            emu.step()
            states.append(emu.truth())
    errors, scale = [], 0.0
    for before, after in zip(states[:-1], states[1:], strict=True):
        twist = pin.difference(model, before.q, after.q) / emu.dt
        errors.append(np.abs(twist - after.v).max())
        scale = max(scale, np.abs(after.v[:6]).max())
        rot = Rotation.from_quat(after.orientation).as_matrix()
        np.testing.assert_allclose(after.v[:3], rot.T @ after.linear_velocity, atol=1e-12)
    assert scale > 0.5  # the body really moved (reaction to the rod torques)
    assert max(errors) < 1e-2 * scale


def test_imu_noise_matches_the_configured_statistics(tmp_path: Path) -> None:
    noise = SensorNoise(
        imu_orientation_sigma=0.01,
        imu_gyro_sigma=0.02,
        imu_gyro_bias=(0.01, -0.02, 0.03),
        imu_accel_sigma=0.1,
        imu_accel_bias=(0.2, 0.0, -0.1),
    )
    urdf = make_urdf(tmp_path, 10.0, 1)
    n = 4000
    with Emulator(box_spec(), FLAT, resting_q(1), urdf=urdf, noise=noise, seed=7) as emu:
        run(emu, 0.5)
        true_quat = emu.truth().orientation
        reads = [emu.read() for _ in range(n)]
    gyro = np.array([r.imu_angular_velocity for r in reads])
    accel = np.array([r.imu_linear_acceleration for r in reads])
    err = Rotation.from_quat(true_quat).inv() * Rotation.from_quat(
        [r.imu_orientation for r in reads]
    )
    rotvec = err.as_rotvec()
    tol = 4.0 / np.sqrt(n)  # 4 standard errors
    np.testing.assert_allclose(gyro.mean(axis=0), noise.imu_gyro_bias, atol=tol * 0.02 + 1e-6)
    np.testing.assert_allclose(
        accel.mean(axis=0), np.add(noise.imu_accel_bias, [0, 0, G]), atol=tol * 0.1 + 1e-3
    )
    np.testing.assert_allclose(gyro.std(axis=0), 0.02, rtol=0.05)
    np.testing.assert_allclose(accel.std(axis=0), 0.1, rtol=0.05)
    np.testing.assert_allclose(rotvec.std(axis=0), 0.01, rtol=0.05)
    np.testing.assert_allclose(rotvec.mean(axis=0), 0.0, atol=tol * 0.01)


def test_noise_is_reproducible_from_the_seed(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 1)
    noise = SensorNoise(imu_gyro_sigma=0.1, joint_position_sigma=0.01)

    def sample(seed: int) -> np.ndarray:
        with Emulator(box_spec(), FLAT, resting_q(1), urdf=urdf, noise=noise, seed=seed) as emu:
            data = emu.read()
            return np.concatenate([data.imu_angular_velocity, data.q])

    np.testing.assert_array_equal(sample(3), sample(3))
    assert not np.allclose(sample(3), sample(4))


# -- rendering ------------------------------------------------------------------------------------


def test_offscreen_rendering_shows_the_robot(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 1)
    camera = Camera(target=(0.1, -0.2, 0.1), distance=0.9, yaw=30.0, pitch=-30.0)
    q = resting_q(1)
    with Emulator(box_spec(), FLAT, q, urdf=urdf) as emu:
        live = emu.render(80, 60, camera)
    assert live.shape == (60, 80, 3) and live.dtype == np.uint8
    offline = render_configuration(urdf, FLAT, q, camera, 80, 60)
    np.testing.assert_array_equal(live, offline)
    far = q.copy()
    far[0] += 20.0  # the robot leaves the picture
    empty = render_configuration(urdf, FLAT, far, camera, 80, 60)
    assert np.abs(live.astype(int) - empty.astype(int)).sum(axis=2).astype(bool).mean() > 0.05
    # several snapshots in one client (the robot loaded once): the same pictures, in order
    batch = render_configurations(urdf, FLAT, [far, q, far], [camera] * 3, 80, 60)
    for image, alone in zip(batch, [empty, offline, empty], strict=True):
        np.testing.assert_array_equal(image, alone)


# -- Atlas standing -------------------------------------------------------------------------------


class StandingPD:
    """PD about a pose plus its static torques (the CoM's weight spread over the sole corners).

    The corner forces are the least-norm vertical forces with the centre of pressure under the
    centre of mass, so the feed-forward alone balances the pose: tau = (g - sum J^T f)[6:].
    """

    def __init__(self, spec: RobotSpec, urdf: Path, q: np.ndarray) -> None:
        import re

        model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        data = model.createData()
        self.q_ref = q[7:].copy()
        names = list(model.names[2:])
        gains = [next(g for g in spec.servo if re.fullmatch(g.joints, n)) for n in names]
        self.kp = np.array([g.kp for g in gains])
        self.kd = np.array([g.kd for g in gains])
        corners = [model.getFrameId(c) for f in spec.feet.values() for c in f.corners]
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        self.weight = float(sum(i.mass for i in model.inertias)) * G
        com = pin.centerOfMass(model, data, q)
        xy = np.array([data.oMf[c].translation[:2] for c in corners])
        balance = np.vstack([np.ones(len(corners)), xy.T])  # sum f, sum f x, sum f y
        fz = np.linalg.lstsq(balance, self.weight * np.array([1.0, *com[:2]]), rcond=None)[0]
        assert np.all(fz > 0.0), "centre of mass outside the support polygon"
        tau = pin.computeGeneralizedGravity(model, data, q).copy()
        for c, f in zip(corners, fz, strict=True):
            jac = pin.getFrameJacobian(model, data, c, pin.LOCAL_WORLD_ALIGNED)[:3]
            tau -= jac.T @ np.array([0.0, 0.0, f])
        assert np.abs(tau[:6]).max() < 1e-6 * self.weight  # the forces balance the pose
        self.tau_ff = tau[6:]

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.tau_ff + self.kp * (self.q_ref - q) - self.kd * dq


def standing_pose(urdf: Path, spec: RobotSpec, clearance: float = 0.0) -> np.ndarray:
    """Zero joints, upright, soles `clearance` above the ground, sole centres about the origin.

    With robot.yaml's ankle Kd (30 N m s/rad) the explicit 1 kHz PD is unstable on an
    unloaded foot (kd dt / I_foot > 2 about the ankle roll axis): a drop of 1 mm already
    sets the ankles ringing, so the stand starts with the sole spheres touching the ground.
    """
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    soles = np.array([data.oMf[model.getFrameId(f.sole)].translation for f in spec.feet.values()])
    q[:2] = -soles[:, :2].mean(axis=0)
    q[2] = clearance - soles[:, 2].min()
    return q


@needs_atlas
def test_atlas_stands_on_its_foot_sensors() -> None:
    from contactplan.emulator.emulator import load_spec

    spec: RobotSpec = load_spec(ATLAS_YAML, RobotSpec)
    q0 = standing_pose(ATLAS_URDF, spec)
    control = StandingPD(spec, ATLAS_URDF, q0)
    with Emulator(spec, FLAT, q0, urdf=ATLAS_URDF) as emu:
        assert control.weight == pytest.approx(174.05 * G, rel=1e-3)
        forces, heights = [], []
        for _ in range(2000):
            data = emu.read()
            emu.write(control(data.q, data.dq))
            emu.step()
            forces.append(sum(w[2] for w in emu.read().foot_wrench.values()))
            heights.append(emu.truth().position[2])
        truth = emu.truth()
        last = np.array(forces[1000:])
        np.testing.assert_allclose(last, control.weight, rtol=0.02)
        assert np.abs(emu.read().q - control.q_ref).max() < 1e-3
        assert abs(heights[-1] - heights[100]) < 0.005  # no sinking, no falling
        assert np.linalg.norm(truth.linear_velocity) < 0.01
        assert np.linalg.norm(truth.position[:2] - q0[:2]) < 0.01  # no sliding
        assert {(c.link, c.body) for c in truth.contacts} == {
            ("l_foot", "ground"),
            ("r_foot", "ground"),
        }
        assert emu.info()["clip_count"] == 0
