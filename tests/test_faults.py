"""Fault injection in the emulator, each fault checked with an independent oracle: PyBullet's
own dynamics info, momentum balance, a shifted command sequence, contact reports."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from test_emulator import BOX, FLAT, box_spec, make_urdf, resting_q, run

from contactplan.emulator import (
    ContactLoss,
    Emulator,
    Faults,
    FrictionPatch,
    InertiaError,
    Placement,
    Push,
)
from contactplan.spec.environment import BodySpec, EnvironmentSpec, GroundSpec

VOID = EnvironmentSpec(name="void", ground=None)


def _urdf_inertial(urdf: Path, link: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, inertial origin xyz, inertia diagonal) as the URDF file states them."""
    node = ET.parse(urdf).getroot().find(f"link[@name='{link}']/inertial")
    assert node is not None
    xyz = np.array([float(v) for v in node.find("origin").get("xyz").split()])  # type: ignore[union-attr]
    inertia = node.find("inertia")
    assert inertia is not None
    diag = np.array([float(inertia.get(k)) for k in ("ixx", "iyy", "izz")])  # type: ignore[arg-type]
    return float(node.find("mass").get("value")), xyz, diag  # type: ignore[union-attr]


def test_inertia_errors_reach_pybullet(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 2)
    errors = {
        "body": InertiaError(1.05, (0.01, -0.02, 0.005)),
        "rod1": InertiaError(0.95, (0.0, 0.015, -0.01)),
    }
    with (
        Emulator(box_spec(), VOID, resting_q(2, z=3.0), urdf=urdf) as nominal,
        Emulator(box_spec(), VOID, resting_q(2, z=3.0), urdf=urdf,
                 faults=Faults(inertia=errors)) as faulty,
    ):
        for link in ("body", "rod1"):
            index = faulty.robot.link_index[link]
            mass, xyz, _ = _urdf_inertial(urdf, link)
            before = p.getDynamicsInfo(nominal.robot.body, index,
                                       physicsClientId=nominal.physics_client)
            after = p.getDynamicsInfo(faulty.robot.body, index,
                                      physicsClientId=faulty.physics_client)
            e = errors[link]
            assert before[0] == pytest.approx(mass)
            assert after[0] == pytest.approx(mass * e.mass_scale, rel=1e-9)
            np.testing.assert_allclose(after[2], np.asarray(before[2]) * e.mass_scale, rtol=1e-6)
            if index >= 0:  # a link's inertial position is in its joint frame: URDF + offset
                np.testing.assert_allclose(after[3], xyz + e.com_offset, atol=1e-9)
        # the base: PyBullet's base frame is its inertial frame, so the link frame must still
        # be placed where q0 puts it, with the inertial frame moved by the offset
        np.testing.assert_allclose(faulty.truth().q, resting_q(2, z=3.0), atol=1e-9)
        offset = np.asarray(faulty.robot.base_inertial[0]) - nominal.robot.base_inertial[0]
        np.testing.assert_allclose(offset, errors["body"].com_offset, atol=1e-9)
        assert faulty.robot.joint_names == nominal.robot.joint_names


def test_unknown_link_in_inertia_errors_is_refused(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 1)
    with pytest.raises(ValueError, match="not in"):
        Emulator(box_spec(), VOID, resting_q(1), urdf=urdf,
                 faults=Faults(inertia={"nope": InertiaError()}))


def _momentum(emu: Emulator) -> np.ndarray:
    """Total linear momentum from every link's mass and centre-of-mass velocity."""
    body, cid = emu.robot.body, emu.physics_client
    total = p.getDynamicsInfo(body, -1, physicsClientId=cid)[0] * np.asarray(
        p.getBaseVelocity(body, physicsClientId=cid)[0])
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        mass = p.getDynamicsInfo(body, j, physicsClientId=cid)[0]
        state = p.getLinkState(body, j, computeLinkVelocity=1, physicsClientId=cid)
        total = total + mass * np.asarray(state[6])
    return total


def test_a_push_changes_momentum_by_its_impulse(tmp_path: Path) -> None:
    """In free fall only gravity and the push act: dp = m g t + F T (momentum balance)."""
    urdf = make_urdf(tmp_path, 10.0, 2)
    force, start, duration = (120.0, -45.0, 0.0), 0.05, 0.1
    faults = Faults(pushes=[Push(start, duration, force, link="rod0")])
    with (
        Emulator(box_spec(), VOID, resting_q(2, z=5.0), urdf=urdf, faults=faults) as pushed,
        Emulator(box_spec(), VOID, resting_q(2, z=5.0), urdf=urdf) as calm,
    ):
        mass = sum(p.getDynamicsInfo(pushed.robot.body, j, physicsClientId=pushed.physics_client)[0]
                   for j in range(-1, p.getNumJoints(pushed.robot.body,
                                                    physicsClientId=pushed.physics_client)))
        run(pushed, 0.3)
        run(calm, 0.3)
        expected = np.array(force) * duration + mass * np.array([0.0, 0.0, -9.81]) * 0.3
        np.testing.assert_allclose(_momentum(pushed), expected, atol=1e-3 * np.abs(expected).max())
        # the base itself moved: the push is not lost in the joints
        dv = pushed.truth().linear_velocity - calm.truth().linear_velocity
        assert abs(dv[0]) > 0.1 and dv[0] * force[0] > 0


def test_latency_delays_commands_by_k_ticks(tmp_path: Path) -> None:
    """Physics with k ticks of latency equals physics without, fed the same commands k ticks
    later (the first k steps hold the initial zero command)."""
    urdf, k, n = make_urdf(tmp_path, 10.0, 2), 3, 40
    commands = np.random.default_rng(1).uniform(-5.0, 5.0, (n, 2))
    late = np.vstack([np.zeros((k, 2)), commands])[:n]
    q0 = resting_q(2, z=2.0)
    with (
        Emulator(box_spec(), VOID, q0, urdf=urdf, faults=Faults(latency_ticks=k)) as delayed,
        Emulator(box_spec(), VOID, q0, urdf=urdf) as direct,
    ):
        for i in range(n):
            delayed.write(commands[i])
            direct.write(late[i])
            delayed.step()
            direct.step()
            np.testing.assert_array_equal(delayed.actuators.applied, late[i])
            np.testing.assert_array_equal(delayed.read().q, direct.read().q)
        assert np.abs(delayed.read().dq).max() > 0.1  # the commands really moved the joints


def test_joint_friction_holds_below_and_yields_above_its_bound(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 1)
    q0 = resting_q(1, z=3.0)
    friction = 4.0
    faults = Faults(joint_friction={"j0": friction})
    with Emulator(box_spec(), VOID, q0, urdf=urdf, faults=faults) as emu:
        run(emu, 0.2, np.array([0.8 * friction]))  # free fall: no gravity torque on the joint
        assert abs(emu.read().q[0]) < 1e-6
    with (
        Emulator(box_spec(), VOID, q0, urdf=urdf, faults=faults) as rubbing,
        Emulator(box_spec(), VOID, q0, urdf=urdf) as free,
    ):
        run(rubbing, 0.2, np.array([friction + 2.0]))
        run(free, 0.2, np.array([2.0]))
        # sliding friction takes exactly its bound off the drive torque
        assert rubbing.read().q[0] == pytest.approx(free.read().q[0], rel=0.02)
        assert abs(free.read().q[0]) > 0.01


STEP = BodySpec(name="step", shape="box", size=(0.6, 0.5, 0.1), position=(0.1, -0.2, 0.05),
                friction=0.8)
STEP_ENV = EnvironmentSpec(name="step", ground=GroundSpec(height=0.0), bodies=[STEP])


def _body_id(emu: Emulator, name: str) -> int:
    return next(i for i, n in emu.environment.items() if n == name)


def test_misplaced_body_moves_and_lifts_the_start_pose_clear(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 1)
    q0 = resting_q(1, z=STEP.size[2] + BOX[2] / 2)  # type: ignore[index]  # on the step
    error = Placement(offset=(0.01, -0.015, 0.02), yaw=0.05)
    faults = Faults(placement={"step": error}, body_friction={"step": 0.55})
    with Emulator(box_spec(), STEP_ENV, q0, urdf=urdf, faults=faults) as emu:
        cid, step = emu.physics_client, _body_id(emu, "step")
        position, orientation = p.getBasePositionAndOrientation(step, physicsClientId=cid)
        np.testing.assert_allclose(position, np.add(STEP.position, error.offset), atol=1e-9)
        assert p.getEulerFromQuaternion(orientation)[2] == pytest.approx(0.05, abs=1e-9)
        assert p.getDynamicsInfo(step, -1, physicsClientId=cid)[1] == pytest.approx(0.55)
        # the step rose 2 cm into the box: the start is lifted by that, and nothing overlaps
        assert emu.start_lift == pytest.approx(0.02, abs=1.5e-3)
        closest = p.getClosestPoints(emu.robot.body, step, 0.05, physicsClientId=cid)
        assert min(cp[8] for cp in closest) > -1e-3
        run(emu, 0.5)
        contacts = {c.body: c.normal_force for c in emu.contacts()}
        assert contacts.get("step", 0.0) > 0.9 * 10.0 * 9.81  # it settled back onto the step


def _slide(emu: Emulator, seconds: float) -> float:
    """Push the box sideways with a constant force; return how far it slid [m]."""
    start = emu.truth().position.copy()
    for _ in range(round(seconds / emu.dt)):
        p.applyExternalForce(emu.robot.body, -1, (60.0, 0.0, 0.0),
                             emu.truth().position.tolist(), p.WORLD_FRAME,
                             physicsClientId=emu.physics_client)
        emu.write(np.zeros(1))
        emu.step()
    return float(emu.truth().position[0] - start[0])


def test_a_friction_patch_is_slippery_and_counts_as_its_host(tmp_path: Path) -> None:
    """60 N on a ~11.5 kg box: friction 0.8 holds it (90 N), a 0.2 patch (23 N) does not."""
    urdf = make_urdf(tmp_path, 10.0, 1)
    q0 = resting_q(1, z=STEP.size[2] + BOX[2] / 2 + 0.001)  # type: ignore[index]
    local = (q0[0] - STEP.position[0], q0[1] - STEP.position[1])
    patch = FrictionPatch("step", local, (0.5, 0.4), 0.2)
    with (
        Emulator(box_spec(), STEP_ENV, q0, urdf=urdf) as grippy,
        Emulator(box_spec(), STEP_ENV, q0, urdf=urdf, faults=Faults(patches=[patch])) as slippery,
    ):
        run(grippy, 0.2)
        run(slippery, 0.2)
        assert {c.body for c in slippery.contacts()} == {"step"}  # the pad reports as its host
        assert abs(_slide(grippy, 0.3)) < 2e-3
        assert _slide(slippery, 0.3) > 0.05


def test_contact_loss_drops_the_contact_then_restores_it(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 1)
    loss = ContactLoss(point="box", body="ground", time=0.2, duration=0.03)
    with Emulator(box_spec(), FLAT, resting_q(1), urdf=urdf,
                  faults=Faults(contact_losses=[loss])) as emu:
        forces = []
        for _ in range(600):
            emu.write(np.zeros(1))
            emu.step()
            forces.append(sum(c.normal_force for c in emu.contacts()))
        forces = np.asarray(forces)
        weight = 11.5 * 9.81
        assert forces[150:195].mean() == pytest.approx(weight, rel=0.1)
        assert forces[201:229].max() == 0.0  # gone for the whole window
        assert forces[400:].mean() == pytest.approx(weight, rel=0.1)  # back, and holding


def test_no_faults_is_the_nominal_emulator(tmp_path: Path) -> None:
    urdf = make_urdf(tmp_path, 10.0, 2)
    tau = np.array([3.0, -2.0])
    with (
        Emulator(box_spec(), FLAT, resting_q(2), urdf=urdf, faults=Faults()) as a,
        Emulator(box_spec(), FLAT, resting_q(2), urdf=urdf) as b,
    ):
        run(a, 0.2, tau)
        run(b, 0.2, tau)
        np.testing.assert_array_equal(a.truth().q, b.truth().q)
