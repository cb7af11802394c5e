"""The load balance on the emulator: a robot whose torso is heavier on one side than its model
says stands with its centre of mass off the plan's; with the balance on, the feet's measured
centre of pressure brings it back.

Atlas stands on flat ground (the first phase of tests/data/squat_task.yaml, held 5 s) with
the torso's centre of mass 6 cm to the left of the URDF's (a fault only the emulator knows).
The oracle is the real centre of mass: pinocchio on the perturbed URDF at the logged ground
truth, against the plan's standing pose. About 25 s of CPU.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from squat_stand import standing_squat

from contactplan.emulator.faults import Faults, InertiaError, write_perturbed_urdf
from contactplan.log.reader import read_messages
from contactplan.run import execute
from contactplan.spec.project import LoadedTask
from contactplan.spec.task import LoadBalanceSpec

ERROR = {"utorso": InertiaError(com_offset=(0.0, 0.06, 0.0))}
HOLD = 5.0  # s the standing phase is held (after the 1 s settle)


@pytest.fixture(scope="module")
def standing() -> tuple[LoadedTask, dict]:
    return standing_squat(HOLD)


def _com_error(standing: tuple[LoadedTask, dict], balance: LoadBalanceSpec | None,
               out: Path) -> float:
    """Mean horizontal distance of the real centre of mass from the plan's over the last
    1.5 s of the hold [m]."""
    loaded, plan = standing
    controller = loaded.task.controller.model_copy(update={"load_balance": balance})
    task = loaded.task.model_copy(update={"controller": controller})
    execute(dataclasses.replace(loaded, task=task), plan, out, max_time=1.0 + HOLD,
            faults=Faults(inertia=ERROR))
    model = pin.buildModelFromUrdf(str(write_perturbed_urdf(loaded.urdf_path, ERROR,
                                                            out / "real.urdf")),
                                   pin.JointModelFreeFlyer())
    data = model.createData()
    nominal = pin.buildModelFromUrdf(str(loaded.urdf_path), pin.JointModelFreeFlyer())
    planned = pin.centerOfMass(nominal, nominal.createData(),
                               np.array(plan["phases"][0]["candidates"][0]["q"]))
    last: dict[str, dict] = {}
    errors = []
    start = 1.0 + HOLD - 1.5
    for topic, t, message in read_messages(out / "run.mcap",
                                           topics=["/truth/base", "/joint_states"]):
        last[topic] = message
        if t < start or len(last) < 2:
            continue
        q = pin.neutral(model)
        q[:3] = last["/truth/base"]["position"]
        q[3:7] = last["/truth/base"]["orientation"]
        joints = dict(zip(last["/joint_states"]["name"], last["/joint_states"]["position"],
                          strict=True))
        for j in range(2, model.njoints):
            q[model.joints[j].idx_q] = joints[model.names[j]]
        errors.append(np.linalg.norm(pin.centerOfMass(model, data, q)[:2] - planned[:2]))
    return float(np.mean(errors))


def test_the_balance_brings_the_real_centre_of_mass_over_the_planned_one(
        standing: tuple[LoadedTask, dict], tmp_path: Path) -> None:
    off = _com_error(standing, None, tmp_path / "off")
    on = _com_error(standing, LoadBalanceSpec(gain=1.0), tmp_path / "on")
    assert off > 0.025  # the heavy side pulls the body 3 cm off the plan, and it stays
    assert on < 0.4 * off  # the sensors' centre of pressure brings it back
