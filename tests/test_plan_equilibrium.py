"""Planner output checked by an independent oracle: pinocchio alone, from plan.json + URDF."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from plan_oracle import assert_static_equilibrium, transition_records, urdf_model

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
    model, data = urdf_model(plan)
    records = [c for phase in plan["phases"] for c in phase["candidates"]]
    records += transition_records(plan)
    checked = 0
    for record in records:
        if record["feasible"]:
            assert_static_equilibrium(model, data, record, plan["joint_names"])
            checked += 1
    assert checked >= 3


def test_sequence_visits_one_feasible_pose_per_phase(planned: tuple[dict, dict]) -> None:
    plan, _ = planned
    assert len(plan["sequence"]) == len(plan["phases"])
    for node, phase in zip(plan["sequence"], plan["phases"], strict=True):
        cand = next(c for c in phase["candidates"] if c["id"] == node)
        assert cand["feasible"]


def test_kept_feet_do_not_slide_along_the_sequence(planned: tuple[dict, dict]) -> None:
    """Oracle: pinocchio FK of the chosen poses; every sole corner of a foot in both phases of
    a transition that does not swing it stays within the task's kept-contact tolerance."""
    plan, _ = planned
    loaded = load_task(TASK)
    urdf = Path(plan["robot_urdf"])
    if not urdf.is_absolute():
        urdf = Path.cwd() / urdf
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
    tolerance = loaded.task.connectivity.kept_contact_tolerance
    swung = {t.from_: {getattr(m, "swing", None) for m in t.motions}
             for t in loaded.task.transitions}

    def corners(node: str, foot: str) -> np.ndarray:
        record = by_id[node]
        pin.framesForwardKinematics(model, data, np.array(record["q"]))
        frames = [c["frame"] for c in record["contacts"] if c["contact"] == foot]
        assert len(frames) >= 3
        return np.array([data.oMf[model.getFrameId(f)].translation for f in frames])

    kept_checked = 0
    phases = loaded.task.phases
    for k in range(len(phases) - 1):
        feet_a = {c.point for c in phases[k].contacts if c.kind == "planar"}
        feet_b = {c.point for c in phases[k + 1].contacts if c.kind == "planar"}
        for foot in (feet_a & feet_b) - swung.get(phases[k].name, set()):
            a, b = plan["sequence"][k], plan["sequence"][k + 1]
            moved = np.linalg.norm(corners(a, foot) - corners(b, foot), axis=1)
            assert moved.max() <= tolerance + 1e-3  # corners sit on their targets within 1 mm
            kept_checked += 1
    assert kept_checked >= 1
