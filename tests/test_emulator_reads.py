"""The emulator's per-step caches return what PyBullet reports at that instant.

`Emulator` asks PyBullet for the joint states once per physics step (the sensor read and the
ground truth share them) and groups `Truth.contacts` only when read. The oracle is PyBullet
queried directly at the same instant, and the eager grouping (`Emulator.contacts()`).
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pybullet as p
from test_emulator import FLAT, box_spec, make_urdf, resting_q

from contactplan.emulator import Emulator


def _pybullet_joints(emu: Emulator) -> tuple[np.ndarray, np.ndarray]:
    states = p.getJointStates(
        emu.robot.body, emu.actuators.indices, physicsClientId=emu.physics_client
    )
    return np.array([s[0] for s in states]), np.array([s[1] for s in states])


def test_joint_reads_are_fresh_after_every_step(tmp_path: Path) -> None:
    q0 = resting_q(2, z=0.5)  # falling and swinging: joints change every step
    with Emulator(box_spec(), FLAT, q0, urdf=make_urdf(tmp_path, 10.0, 2)) as emu:
        emu.write(np.array([3.0, -2.0]))
        previous = None
        for _ in range(50):
            emu.step()
            data, truth = emu.read(), emu.truth()
            q, dq = _pybullet_joints(emu)
            np.testing.assert_array_equal(data.q, q)
            np.testing.assert_array_equal(data.dq, dq)
            np.testing.assert_array_equal(truth.q[7:], q)
            np.testing.assert_array_equal(truth.v[6:], dq)
            if previous is not None:
                assert not np.array_equal(previous, dq)
            previous = dq
            data.q[:] = 99.0  # a caller scribbling on its reading changes nothing else
            np.testing.assert_array_equal(emu.truth().q[7:], q)


def test_truth_contacts_are_those_of_the_instant_the_truth_was_taken(tmp_path: Path) -> None:
    with Emulator(box_spec(), FLAT, resting_q(2), urdf=make_urdf(tmp_path, 10.0, 2)) as emu:
        for _ in range(200):
            emu.step()
        emu.write(np.array([20.0, -20.0]))  # the rods kick: contacts change
        truth = emu.truth()
        eager = emu.contacts()
        for _ in range(30):
            emu.step()
        later = emu.contacts()
        got = truth.contacts  # grouped now, from the points of the truth's instant
        assert [(c.link, c.body, c.normal_force, c.points) for c in got] == [
            (c.link, c.body, c.normal_force, c.points) for c in eager
        ]
        for a, b in zip(got, eager, strict=True):
            np.testing.assert_array_equal(a.force, b.force)
            np.testing.assert_array_equal(a.position, b.position)
        assert [c.normal_force for c in later] != [c.normal_force for c in eager]
        assert truth.contacts is got  # grouped once


def test_a_truth_pickles_with_its_contacts(tmp_path: Path) -> None:
    with Emulator(box_spec(), FLAT, resting_q(2), urdf=make_urdf(tmp_path, 10.0, 2)) as emu:
        for _ in range(100):
            emu.step()
        truth = emu.truth()
        copy = pickle.loads(pickle.dumps(truth))  # e.g. a campaign trial's result
        assert [(c.link, c.body, c.normal_force) for c in copy.contacts] == [
            (c.link, c.body, c.normal_force) for c in truth.contacts
        ]
        assert copy.contacts and copy.contacts[0].normal_force > 0.0
