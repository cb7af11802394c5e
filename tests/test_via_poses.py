"""Via poses: a collision-free waypoint half way along a body move, in the plan and the timeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contactplan.control.reference import VIA, segments
from contactplan.plan.candidates import nominal_configurations, phase_candidates
from contactplan.plan.evaluate import Context, build_problem, evaluate
from contactplan.plan.via import blend, pose_gap, via_pose
from contactplan.spec.project import load_task

DATA = Path(__file__).parent / "data"


def test_blend_interpolates_joints_and_keeps_a_unit_quaternion() -> None:
    qa = np.zeros(10)
    qb = np.zeros(10)
    qa[6] = 1.0  # identity
    half = np.sin(0.5 * np.pi / 2)  # 90 degrees about z
    qb[5], qb[6] = half, np.cos(0.5 * np.pi / 2)
    qa[7:], qb[7:] = [0.0, 1.0, -1.0], [1.0, 3.0, 1.0]
    qb[:3] = [1.0, 2.0, 3.0]
    q = blend(qa, qb, 0.5)
    assert np.allclose(q[:3], [0.5, 1.0, 1.5])
    assert np.allclose(q[7:], [0.5, 2.0, 0.0])
    assert np.isclose(np.linalg.norm(q[3:7]), 1.0)
    assert np.isclose(2 * np.arctan2(q[5], q[6]), np.pi / 4)  # half the turn
    assert np.allclose(blend(qa, qb, 0.0), qa) and np.allclose(blend(qa, qb, 1.0), qb)


def test_timeline_passes_through_a_via_half_way_through_its_move() -> None:
    task = load_task(DATA / "seated_foot_out.yaml").task
    plain = segments(task, [True])
    with_via = segments(task, [True], [{f"{VIA}support>b@0.5": object()}])
    keys, via_keys = plain[1].keyframes, with_via[1].keyframes
    assert len(via_keys) == len(keys) + 1
    (t_via, label), = [(t, k) for t, k in via_keys if k.startswith(VIA)]
    assert label == f"{VIA}support>b@0.5"
    before = [t for t, k in keys if k == "support"][-1]
    end = keys[-1][0]
    assert np.isclose(t_via, 0.5 * (before + end))
    # the body move, the shift and the durations are those of the plain timeline
    assert with_via[1].body == plain[1].body
    assert with_via[1].shift_end == plain[1].shift_end
    assert with_via[1].duration == plain[1].duration


def test_several_vias_are_placed_in_order_at_their_shares() -> None:
    task = load_task(DATA / "seated_foot_out.yaml").task
    labels = {f"{VIA}support>b@{s}": object() for s in (0.75, 0.25, 0.5)}
    keys = segments(task, [True], [labels])[1].keyframes
    vias = [(t, k) for t, k in keys if k.startswith(VIA)]
    assert [k for _, k in vias] == [f"{VIA}support>b@{s}" for s in (0.25, 0.5, 0.75)]
    times = [t for t, _ in keys]
    assert times == sorted(times)


def test_a_move_as_clear_as_its_ends_gets_no_via_pose() -> None:
    """A via pose is a stop the body makes on the way, worth it only where the way comes
    closer to the environment than its ends already are: a body resting against a surface at
    both ends (or leaving one it touches) would otherwise be backed away from it half way,
    a lurch the controller then executes (as the path check, plan/paths.py, judges moves)."""
    loaded = load_task(DATA / "seated_foot_out.yaml")
    ctx = Context.from_task(loaded)
    k = 1  # right_foot_out: the seated body is within the collision margin of the seat
    nominals = nominal_configurations(loaded, ctx.robot)
    descriptor = phase_candidates(loaded, ctx.env, k, nominals[k])[0]
    q = np.asarray(evaluate(ctx, descriptor)["q"])
    problem = build_problem(ctx, descriptor, {})
    held = [c.name for c in problem.contacts]
    ends = pose_gap(ctx, problem, q).any
    assert ends < 0.5 * problem.costs.collision_margin  # the case the rule is about
    entry = via_pose(ctx, descriptor, descriptor, q, q.copy(), held, "a>b")
    assert entry["blend_clearance"] == pytest.approx(ends)
    assert entry["pose"] is None and entry["poses"] == []


def _arm_raise_near_an_obstacle(tmp_path: Path, offset: float):
    """The standing pose of the squat task (with a 5 cm collision margin) and the same with
    the right arm raised sideways, with an obstacle sphere `offset` beyond the hand's
    half-way position (radially, from the shoulder): a planner context with it, a candidate,
    and the two configurations."""
    import dataclasses

    from contactplan.spec.environment import EnvironmentSpec

    text = (DATA / "squat_task.yaml").read_text()
    text = text.replace("../../robots", str(DATA.parents[1] / "robots"))
    text = text.replace("environment: flat_ground.yaml",
                        f"environment: {DATA / 'flat_ground.yaml'}")
    text = text.replace("      orientation: {utorso: 10.0, pelvis: 10.0}\n  - name: foot_on_step",
                        "      orientation: {utorso: 10.0, pelvis: 10.0}\n"
                        "      collision: {weight: 1.0e4, margin: 0.05}\n  - name: foot_on_step")
    (tmp_path / "task.yaml").write_text(text)
    loaded = load_task(tmp_path / "task.yaml")
    plain = Context.from_task(loaded)
    q = nominal_configurations(loaded, plain.robot)[0][0]
    model = plain.robot.model
    qb = q.copy()
    for joint, value in (("r_arm_shz", 0.0), ("r_arm_shx", -0.3)):
        qb[model.joints[model.getJointId(joint)].idx_q] = value
    plain.robot.update(q)
    shoulder = plain.robot.position("r_uarm")
    plain.robot.update(blend(q, qb, 0.5))
    out = plain.robot.position("r_hand") - shoulder
    at = plain.robot.position("r_hand") + offset * out / np.linalg.norm(out)
    env = loaded.environment.model_dump()
    env["bodies"] = [*env["bodies"], {"name": "post", "shape": "sphere", "radius": 0.05,
                                      "position": [float(x) for x in at], "obstacle": True}]
    ctx = Context.from_task(dataclasses.replace(
        loaded, environment=EnvironmentSpec.model_validate(env)))
    descriptor = phase_candidates(loaded, ctx.env, 0, [q])[0]
    return ctx, descriptor, q, qb


@pytest.mark.parametrize(("offset", "collides"), [(0.26, True), (0.28, False)])
def test_resting_near_a_body_does_not_excuse_grazing_an_obstacle(tmp_path: Path, offset: float,
                                                                 collides: bool) -> None:
    """A move's ends excuse closeness to what they are near (a chest leaving a bar starts on
    it), but not to an obstacle they keep well clear of: the car egress planned a torso
    leaving the bar under the roof rail, 1 mm from it half way, and the robot hit it. Here
    both ends are 6 mm from a body (the sphere model's), 25 cm from an obstacle sphere, and
    the raised arm passes 1 cm (3 cm) from it half way: a collision by half the collision
    margin (2.5 cm), which the 6 mm of the ends would have excused."""
    from contactplan.plan.paths import PathChecker
    from contactplan.plan.via import blend_gap

    ctx, descriptor, qa, qb = _arm_raise_near_an_obstacle(tmp_path, offset)
    problem = build_problem(ctx, descriptor, {})
    half = 0.5 * problem.costs.collision_margin
    assert half == 0.025
    ends = [pose_gap(ctx, problem, q) for q in (qa, qb)]
    found = blend_gap(ctx, problem, qa, qb)
    # the case: the ends are as near a body as the way is, and far from the obstacle
    assert max(e.any for e in ends) <= found.any < half
    assert min(e.obstacle for e in ends) > 2 * half
    assert (found.obstacle < half) is collides
    held = [c.name for c in problem.contacts]
    entry = via_pose(ctx, descriptor, descriptor, qa, qb, held, "a>b")
    assert entry["blend_obstacle_clearance"] == pytest.approx(found.obstacle)
    assert bool(entry["poses"]) is collides
    checker = PathChecker(ctx, {"a": descriptor, "b": descriptor}, {})
    penalty = checker.penalty({"id": "a", "q": list(qa)}, {"id": "b", "q": list(qb)})
    assert (penalty > 0.0) is collides
    if collides:  # the missing clearance, squared and weighted (plan/paths.py)
        assert penalty == pytest.approx(1e6 * (half - found.obstacle) ** 2)
