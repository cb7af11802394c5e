"""Planner output checked by an independent oracle: pinocchio alone, from plan.json + URDF."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from contactplan.plan.planfile import write_plan
from contactplan.plan.planner import plan_task
from contactplan.spec.project import load_task

TASK = Path(__file__).parent / "data" / "squat_task.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    loaded = load_task(TASK)
    serial, _ = plan_task(loaded, workers=1)
    parallel, _ = plan_task(loaded, workers=2)
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    write_plan(serial, path)
    return json.loads(path.read_text()), parallel


def _strip_timing(document: dict) -> dict:
    clean = json.loads(json.dumps(document))
    clean.pop("planning_time", None)
    for phase in clean["phases"]:
        for c in phase["candidates"]:
            c.pop("solve_time")
    return clean


def test_parallel_plan_equals_serial(planned: tuple[dict, dict]) -> None:
    serial, parallel = planned
    assert _strip_timing(serial) == _strip_timing(parallel)


def test_every_feasible_pose_is_in_static_equilibrium(planned: tuple[dict, dict]) -> None:
    plan, _ = planned
    urdf = Path(plan["robot_urdf"])
    if not urdf.is_absolute():
        urdf = Path.cwd() / urdf
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    names = [model.names[j] for j in range(2, model.njoints)]
    assert names == plan["joint_names"]
    effort = model.effortLimit[6:]
    checked = 0
    for phase in plan["phases"]:
        for cand in phase["candidates"]:
            if not cand["feasible"]:
                continue
            q = np.array(cand["q"])
            assert np.all(q[7:] >= model.lowerPositionLimit[7:] - 1e-9)
            assert np.all(q[7:] <= model.upperPositionLimit[7:] + 1e-9)
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            gravity = pin.computeGeneralizedGravity(model, data, q)
            jtf = np.zeros(model.nv)
            for contact in cand["contacts"]:
                fid = model.getFrameId(contact["frame"])
                position = data.oMf[fid].translation
                assert np.linalg.norm(position - contact["target"]) < 1e-3
                f = np.array(contact["force"])
                n = np.array(contact["normal"])
                t1, t2 = (np.array(t) for t in contact["tangents"])
                fn = f @ n
                assert contact["force_min"] - 1e-6 <= fn <= contact["force_max"] + 1e-6
                assert abs(f @ t1) <= contact["mu"] * fn + 1e-6
                assert abs(f @ t2) <= contact["mu"] * fn + 1e-6
                jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
                jtf += jac.T @ f
            residual = gravity - jtf
            assert np.max(np.abs(residual[:6])) < 1.0, residual[:6]
            tau = residual[6:]
            assert np.all(np.abs(tau) <= effort + 1e-6)
            reported = np.array([cand["torques"][n] for n in plan["joint_names"]])
            assert np.allclose(reported, tau, atol=1e-3)
            checked += 1
    assert checked >= 3


def test_sequence_visits_one_feasible_pose_per_phase(planned: tuple[dict, dict]) -> None:
    plan, _ = planned
    assert len(plan["sequence"]) == len(plan["phases"])
    for node, phase in zip(plan["sequence"], plan["phases"], strict=True):
        cand = next(c for c in phase["candidates"] if c["id"] == node)
        assert cand["feasible"]
