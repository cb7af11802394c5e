"""`--plan FILE` is checked against the task's robot before anything runs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from contactplan.plan.planfile import PLAN_FORMAT, start_configuration

DATA = Path(__file__).parent / "data"


def test_a_plan_for_another_robot_is_refused_by_run_and_campaign(tmp_path: Path) -> None:
    """`--plan FILE` made for other joints: exit 2 with one line, from both commands."""
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": PLAN_FORMAT, "joint_names": ["not_a_joint"]}))
    for command in (["run"], ["campaign", "--trials", "1"]):
        done = subprocess.run(
            [sys.executable, "-c", "from contactplan.cli import app; app()", *command,
             str(DATA / "seated_foot_out.yaml"), "--plan", str(plan), "-o", str(tmp_path / "o")],
            capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, (command, done.stderr)
        assert "the plan is for another robot" in done.stderr
        assert "Traceback" not in done.stderr


def test_a_failed_or_foreign_plan_is_refused_before_running(tmp_path: Path) -> None:
    """A plan whose planning failed (no sequence) or made for other phases: exit 2, one
    line naming the problem, no traceback."""
    from contactplan.spec.project import load_task

    loaded = load_task(DATA / "seated_foot_out.yaml")
    joints = [j.name for j in loaded.urdf.actuated]
    cases = {
        "no pose sequence": {"format": PLAN_FORMAT, "joint_names": joints, "sequence": []},
        "does not match the task's phases": {
            "format": PLAN_FORMAT, "joint_names": joints, "sequence": ["elsewhere/0"]},
    }
    for message, document in cases.items():
        plan = tmp_path / "plan.json"
        plan.write_text(json.dumps(document))
        done = subprocess.run(
            [sys.executable, "-c", "from contactplan.cli import app; app()", "run",
             str(DATA / "seated_foot_out.yaml"), "--plan", str(plan), "-o", str(tmp_path / "o")],
            capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, done.stderr
        assert message in done.stderr
        assert "Traceback" not in done.stderr


def test_an_output_path_that_is_a_file_is_refused(tmp_path: Path) -> None:
    """`-o FILE` for plan, run and campaign: exit 2 with one line, nothing planned."""
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    for command in (["plan"], ["run"], ["campaign", "--trials", "1"]):
        done = subprocess.run(
            [sys.executable, "-c", "from contactplan.cli import app; app()", *command,
             str(DATA / "seated_foot_out.yaml"), "-o", str(taken)],
            capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, (command, done.stderr)
        assert "exists and is not a folder" in done.stderr
        assert "Traceback" not in done.stderr


def test_swings_the_limb_cannot_follow_are_reported() -> None:
    from contactplan.plan.planfile import unreachable_swings

    check = {"swing": "r_foot", "frame": "r_foot_sole", "at": 0.8,
             "joints_at_limit": ["r_leg_hpx"]}
    document = {"transitions": [
        {"from": "a", "to": "b", "swing_checks": [dict(check, reach_error=0.07)]},
        {"from": "b", "to": "c", "swing_checks": [dict(check, reach_error=0.004)]},
        {"from": "c", "to": "d"}]}  # a plan written before the check, or no swing
    assert unreachable_swings(document) == [{"from": "a", "to": "b", **check,
                                             "reach_error": 0.07}]


def test_swings_passing_deeper_than_their_ends_are_reported() -> None:
    """Judged against the limb's own clearance at lift-off and landing: a thigh 1.8 cm into
    a seat frame in the landing pose that ends its swing 2.4 cm in is reported, one 2.1 cm
    in is not (within 5 mm), nor a swing clear of everything, nor a plan without clearances."""
    from contactplan.plan.planfile import colliding_swings

    check = {"swing": "r_foot", "frame": "r_foot_sole", "reach_error": 0.07, "at": 0.8,
             "joints_at_limit": [], "clearance_at": 1.0, "clearance_pair": "r_uleg/seat_frame",
             "clearance_ends": -0.018, "clearance_q": [0.0]}
    document = {"transitions": [
        {"from": "a", "to": "b", "swing_checks": [dict(check, clearance=-0.024)]},
        {"from": "b", "to": "c", "swing_checks": [dict(check, clearance=-0.021)]},
        {"from": "c", "to": "d", "swing_checks": [dict(check, clearance=0.015,
                                                       clearance_ends=0.02)]},
        {"from": "d", "to": "e", "swing_checks": [{"swing": "l_foot", "reach_error": 0.0}]}]}
    assert colliding_swings(document) == [{"from": "a", "to": "b", **check,
                                           "clearance": -0.024}]


def test_poses_inside_half_their_margin_from_an_obstacle_are_reported() -> None:
    """Every pose the controller passes through (chosen, feasible support and via poses;
    not an infeasible one) is held to half its phase's collision margin from obstacles."""
    from contactplan.plan.planfile import close_to_obstacles

    def pose(pid: str, clearance: float | None, feasible: bool = True) -> dict:
        return {"id": pid, "feasible": feasible, "obstacle_clearance": clearance,
                "obstacle_pair": "head/post"}

    document = {
        "phases": [{"name": "a", "candidates": [pose("a/0", 0.2)]},
                   {"name": "b", "candidates": [pose("b/0", 0.001), pose("b/1", 0.0)]}],
        "sequence": ["a/0", "b/0"],
        "transitions": [{"from": "a", "to": "b", "support_pose": pose("a/0/support", 0.004),
                         "via_poses": [{"move": "a>b", "poses": [
                             {"at": 0.5, "pose": pose("b/0/a>b@0.5", 0.014)},
                             {"at": 0.25, "pose": pose("b/0/a>b@0.25", -0.1, False)}]}]}]}
    found = close_to_obstacles(document, {"a": 0.01, "b": 0.05})
    assert [(p["pose"], p["clearance"], p["margin"]) for p in found] == [
        ("a/0/support", 0.004, 0.01), ("b/0/a>b@0.5", 0.014, 0.05), ("b/0", 0.001, 0.05)]
    assert close_to_obstacles(document, {}) == []  # no collision cost: no margin to keep


def test_moves_still_colliding_are_reported() -> None:
    """A move counts by its path through its via poses when it has feasible ones, else by
    its straight blend; it is reported when it goes deeper into the environment than both of
    its end poses already are (by 5 mm)."""
    from contactplan.plan.planfile import colliding_moves

    def move(name: str, blend: float, via: float | None = None) -> dict:
        entry = {"move": name, "blend_clearance": blend, "blend_pair": "utorso/rail", "poses": []}
        if via is not None:
            entry["via_clearance"] = via
        return entry

    def phase(name: str, penetration: float) -> dict:
        return {"name": name, "candidates": [{"id": f"{name}/0", "penetration": penetration}]}

    document = {
        "phases": [phase("a", 0.02), phase("b", 0.02), phase("c", -0.01), phase("d", 0.02)],
        "sequence": ["a/0", "b/0", "c/0", "d/0"],
        "transitions": [
            {"from": "a", "to": "b", "via_poses": [move("a>b", -0.05, via=0.01)]},  # vias clear
            {"from": "b", "to": "c", "support_pose": {"penetration": 0.03},
             "via_poses": [move("a>support", 0.02), move("support>b", -0.03)]},  # straight
            {"from": "c", "to": "d", "via_poses": [move("a>b", -0.06, via=-0.02),   # deeper
                                                   move("a>b", -0.012)]},   # as deep as its end
        ]}
    assert colliding_moves(document) == [
        {"from": "b", "to": "c", "move": "support>b", "clearance": -0.03, "ends": -0.01,
         "pair": "utorso/rail", "geometry": "spheres"},
        {"from": "c", "to": "d", "move": "a>b", "clearance": -0.02, "ends": -0.01, "pair": None,
         "geometry": "spheres"},
    ]
    assert colliding_moves({"transitions": []}) == []
    # a plan with the exact geometry is judged by it alone: a move clear by the spheres but
    # 4 cm into a tube by the exact primitives is reported, and a sphere-colliding one that
    # is exactly clear is not
    for transition in document["transitions"]:
        for entry in transition["via_poses"]:
            entry["exact_clearance"], entry["exact_pair"] = 0.01, None
    document["transitions"][0]["via_poses"][0].update(exact_clearance=-0.04,
                                                       exact_pair="utorso/rail")
    for phase_doc in document["phases"]:
        phase_doc["candidates"][0]["exact_clearance"] = -0.005
    assert colliding_moves(document) == [
        {"from": "a", "to": "b", "move": "a>b", "clearance": -0.04, "ends": -0.005,
         "pair": "utorso/rail", "geometry": "exact"}]


def test_start_configuration_is_the_first_chosen_pose_and_names_a_broken_sequence() -> None:
    plan = {"sequence": ["b/1", "c/0"], "phases": [
        {"candidates": [{"id": "a/0", "q": [0.0]}, {"id": "b/1", "q": [1.0, 2.0]}]},
        {"candidates": [{"id": "c/0", "q": [3.0]}]}]}
    assert start_configuration(plan) == [1.0, 2.0]
    plan["sequence"][0] = "x/9"
    with pytest.raises(ValueError, match="x/9"):
        start_configuration(plan)
