"""An independent check of plan.json poses: pinocchio alone, from the record and the URDF."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin


def urdf_model(plan: dict[str, Any]) -> tuple[pin.Model, pin.Data]:
    """The plan's robot, loaded straight from its URDF (floating base)."""
    urdf = Path(plan["robot_urdf"])
    if not urdf.is_absolute():
        urdf = Path.cwd() / urdf
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    assert [model.names[j] for j in range(2, model.njoints)] == plan["joint_names"]
    return model, model.createData()


def assert_static_equilibrium(model: pin.Model, data: pin.Data, record: dict[str, Any],
                              joint_names: list[str]) -> None:
    """Joint limits, contacts on target, forces in their boxes, the six base rows of
    g(q) = sum J^T f balanced, and the reported joint torques equal the remaining rows and
    within the effort limits."""
    q = np.array(record["q"])
    assert np.all(q[7:] >= model.lowerPositionLimit[7:] - 1e-9)
    assert np.all(q[7:] <= model.upperPositionLimit[7:] + 1e-9)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    gravity = pin.computeGeneralizedGravity(model, data, q)
    jtf = np.zeros(model.nv)
    for contact in record["contacts"]:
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
    assert np.all(np.abs(tau) <= model.effortLimit[6:] + 1e-6)
    reported = np.array([record["torques"][n] for n in joint_names])
    assert np.allclose(reported, tau, atol=1e-3)


def transition_records(plan: dict[str, Any]) -> list[dict[str, Any]]:
    """Support and via poses of every transition (those the plan has)."""
    out = []
    for t in plan.get("transitions", []):
        if t.get("support_pose") is not None:
            out.append(t["support_pose"])
        out.extend(via["pose"] for v in t.get("via_poses", []) for via in v.get("poses", []))
    return out
