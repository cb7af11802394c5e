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


def test_kept_feet_do_not_slide_along_the_sequence(planned: tuple[dict, dict]) -> None:
    """Oracle: pinocchio FK of the chosen poses; a foot in both phases of a transition that
    does not swing it stays within the task's kept-contact tolerance."""
    plan, _ = planned
    loaded = load_task(TASK)
    urdf = Path(plan["robot_urdf"])
    if not urdf.is_absolute():
        urdf = Path.cwd() / urdf
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
    soles = {name: foot.sole for name, foot in loaded.robot.feet.items()}
    tolerance = loaded.task.connectivity.kept_contact_tolerance
    swung = {t.from_: {getattr(m, "swing", None) for m in t.motions} for t in loaded.task.transitions}

    def sole_position(node: str, foot: str) -> np.ndarray:
        pin.framesForwardKinematics(model, data, np.array(by_id[node]["q"]))
        return data.oMf[model.getFrameId(soles[foot])].translation.copy()

    kept_checked = 0
    phases = loaded.task.phases
    for k in range(len(phases) - 1):
        feet_a = {c.point for c in phases[k].contacts if c.kind == "planar"}
        feet_b = {c.point for c in phases[k + 1].contacts if c.kind == "planar"}
        for foot in (feet_a & feet_b) - swung.get(phases[k].name, set()):
            a, b = plan["sequence"][k], plan["sequence"][k + 1]
            assert np.linalg.norm(sole_position(a, foot) - sole_position(b, foot)) <= tolerance
            kept_checked += 1
    assert kept_checked >= 1
