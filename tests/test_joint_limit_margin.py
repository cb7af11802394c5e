"""The joint-limit margin cost keeps a pose's joints off their limits.

A standing pose whose nominal puts the left shoulder roll on its limit: without the cost the
solve leaves the joint there, with it (margin 0.1 rad, weight 1e4 against the nominal's 1)
the joint stops at the margin. The limit is read from
the URDF's XML, not from the planner's model.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from contactplan.plan.candidates import phase_candidates
from contactplan.plan.evaluate import Context, build_problem, judge
from contactplan.plan.planner import nominal_configurations
from contactplan.plan.posture import pose_cost_terms
from contactplan.spec.project import load_task

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
JOINT = "l_arm_shx"
MARGIN = 0.1


def _urdf_lower(name: str) -> float:
    joint = ET.parse(ROOT / "robots" / "atlas" / "atlas.urdf").getroot().find(
        f"joint[@name='{name}']")
    assert joint is not None
    return float(joint.find("limit").get("lower"))  # type: ignore[union-attr]


def _task(tmp_path: Path, costs: str) -> Path:
    text = (DATA / "squat_task.yaml").read_text()
    text = text.replace("robot: ../../robots/atlas/robot.yaml",
                        f"robot: {ROOT / 'robots' / 'atlas' / 'robot.yaml'}")
    text = text.replace("environment: flat_ground.yaml",
                        f"environment: {DATA / 'flat_ground.yaml'}")
    lower = _urdf_lower(JOINT)
    old = ("l_arm_shx: -1.2, r_arm_shx: 1.2}\n    costs:\n"
           "      orientation: {utorso: 10.0, pelvis: 10.0}\n")
    assert old in text
    text = text.replace(old, f"l_arm_shx: {lower}, r_arm_shx: 1.2}}\n    costs:\n"
                             f"      orientation: {{utorso: 10.0, pelvis: 10.0}}\n{costs}")
    path = tmp_path / "task.yaml"
    path.write_text(text)
    return path


def _solve(task: Path) -> tuple[float, dict, dict]:
    context = Context.from_task(load_task(task))
    nominal = nominal_configurations(context.loaded, context.robot)[0]
    problem = build_problem(context, phase_candidates(context.loaded, context.env, 0,
                                                      nominal)[0], {})
    result = context.optimizer.solve(problem)
    q = result.q[7 + context.robot.joint_index(JOINT)]
    return (float(q), pose_cost_terms(context.optimizer, problem, result.q, result.forces),
            judge(context, problem, result.q))


def test_without_the_cost_the_joint_rests_on_its_limit(tmp_path: Path) -> None:
    q, terms, verdict = _solve(_task(tmp_path, ""))
    assert q == pytest.approx(_urdf_lower(JOINT), abs=2e-3)
    assert "joint_limit_margin" not in terms
    assert not verdict["violations"]


def test_with_the_cost_the_joint_stops_at_the_margin(tmp_path: Path) -> None:
    costs = f"      joint_limit_margin: {{margin: {MARGIN}, weight: 1.0e4}}\n"
    q, terms, verdict = _solve(_task(tmp_path, costs))
    lower = _urdf_lower(JOINT)
    # the nominal pulls 0.1 rad into the margin with weight 1, the hinge back with 1e4
    assert q == pytest.approx(lower + MARGIN, abs=2e-3)
    intrusion = lower + MARGIN - q
    assert terms["joint_limit_margin"] == pytest.approx(1.0e4 * max(intrusion, 0.0) ** 2,
                                                        abs=1e-3)
    assert not verdict["violations"]
