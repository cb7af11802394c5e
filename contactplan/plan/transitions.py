"""Support poses for transitions: where the body must be before a contact leaves.

A phase's pose is balanced on all of its contacts; a swing or a release takes one away. So
for every transition that lifts a contact, the planner solves one more pose: the contacts of
the phase it leaves (at the locations the chosen sequence uses) without the moving ones,
starting from the chosen pose, with a minimum normal force on every remaining force point so
the centre of mass keeps a margin inside the support instead of sitting on its edge.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from contactplan.plan import evaluate as _evaluate
from contactplan.plan.candidates import CandidateDescriptor
from contactplan.plan.evaluate import Context, build_problem, judge
from contactplan.plan.posture import pose_cost_terms
from contactplan.spec.task import ReleaseMotion, SwingMotion

SUPPORT_MARGIN = 0.08  # share of the robot's weight each remaining force point must carry


def moving_points(transition: Any) -> list[str]:
    """Contacts a transition lifts off (swings and releases)."""
    names = []
    for motion in transition.motions:
        if isinstance(motion, SwingMotion):
            names.append(motion.swing)
        elif isinstance(motion, ReleaseMotion):
            names.append(motion.release)
    return names


def pinned_contacts(ctx: Context, contacts: list[Any], q_of: list[np.ndarray]) -> list[Any]:
    """The contacts fixed where the poses `q_of` put them (their mean location and yaw): free
    contacts get a location, so the pose reached is the one these poses imply."""
    pinned = []
    for c in contacts:
        if c.position is None:
            anchors = []
            for q in q_of:
                ctx.robot.update(np.asarray(q))
                anchors.append(ctx.robot.position(c.anchor))
            anchor = np.mean(anchors, axis=0)
            normal = c.surface.normal
            c = dataclasses.replace(
                c, position=anchor - normal * float(normal @ (anchor - c.surface.origin)))
        if c.kind == "planar" and c.yaw is None:
            yaws = []
            for q in q_of:
                ctx.robot.update(np.asarray(q))
                x_axis = ctx.robot.rotation(c.frame)[:, 0]
                yaws.append(np.arctan2(x_axis @ c.surface.v_axis, x_axis @ c.surface.u_axis))
            yaw = float(np.arctan2(np.mean(np.sin(yaws)), np.mean(np.cos(yaws))))
            c = dataclasses.replace(c, yaw=yaw)
        pinned.append(c)
    return pinned


def pose_record(ctx: Context, problem: Any, q: np.ndarray, verdict: dict[str, Any],
                extra: dict[str, Any]) -> dict[str, Any]:
    """A solved pose as a plan.json record (the fields of a candidate that matter here)."""
    solution = verdict["solution"]
    terms = pose_cost_terms(ctx.optimizer, problem, q, solution.forces)
    robot = ctx.robot
    robot.update(q)
    records = []
    k = 0
    for c in problem.contacts:
        for frame in c.force_frames:
            normal = c.surface.normal
            position = robot.position(frame)
            target = c.position if (c.kind == "point" and c.position is not None) else (
                position - normal * float(normal @ (position - c.surface.origin)))
            records.append({
                "contact": c.name, "frame": frame, "surface": c.surface.name,
                "target": target.tolist(), "normal": normal.tolist(),
                "tangents": [c.surface.u_axis.tolist(), c.surface.v_axis.tolist()],
                "mu": c.mu, "force_min": c.force_min, "force_max": c.force_max,
                "force": solution.forces[k].tolist(),
            })
            k += 1
    return {
        "id": problem.candidate_id,
        "q": q.tolist(),
        "pose_cost": float(sum(terms.values())),
        "feasible": not verdict["violations"],
        "contacts": records,
        "torques": dict(zip(robot.joint_names, map(float, solution.torques), strict=True)),
        "torque_ratio": float(solution.ratio),
        "violations": verdict["violations"],
        **extra,
        "contact_error": float(max(verdict["errors"], default=0.0)),
        "equilibrium_residual": float(solution.residual),
        "penetration": float(verdict["penetration"]),
        "exact_clearance": verdict["exact"].distance,
        "exact_pair": verdict["exact"].pair,
        "obstacle_clearance": verdict["obstacle"].distance,
        "obstacle_pair": verdict["obstacle"].pair,
    }


def with_margin(ctx: Context, contacts: list[Any]) -> list[Any]:
    """`contacts` with the support margin on every corner of a planar contact (a share of
    the weight, at most half of it spread over all force points): the centre of mass then
    stays inside the feet's support, not on its edge. Point contacts keep their own bounds
    (a hand on a bar need not push)."""
    points = sum(len(c.force_frames) for c in contacts)
    weight = ctx.robot.mass * 9.81
    margin = min(SUPPORT_MARGIN * weight, 0.5 * weight / max(points, 1))
    return [dataclasses.replace(c, force_min=min(max(margin, c.force_min), c.force_max))
            if c.kind == "planar" else c for c in contacts]


def support_pose(ctx: Context, descriptor: CandidateDescriptor, q_start: list[float],
                 moving: list[str]) -> dict[str, Any]:
    """The pose balanced on the phase's contacts minus `moving`, as a plan record.

    The moving contacts stay where they are, unloaded (force box [0, 0]): the body shifts its
    weight onto the others while they still touch, and only then do they lift. Left free,
    the optimizer would also move them, to a pose the controller cannot reach while they are
    still planted (a loaded hip does not slide on its seat).
    """
    problem = build_problem(ctx, descriptor, {})
    # every contact stays exactly where the chosen pose put it (free ones included): the
    # support pose must be reachable without sliding anything
    problem = dataclasses.replace(problem, contacts=pinned_contacts(ctx, problem.contacts,
                                                                    [np.asarray(q_start)]))
    remaining = [c for c in problem.contacts if c.name not in moving]
    unloaded = [dataclasses.replace(c, force_min=0.0, force_max=0.0)
                for c in problem.contacts if c.name in moving]
    problem = dataclasses.replace(problem, contacts=with_margin(ctx, remaining) + unloaded,
                                  candidate_id=f"{problem.candidate_id}/support")
    q0 = np.asarray(q_start)
    problem = dataclasses.replace(problem, q_nominal=q0)
    result = ctx.optimizer.solve(problem, q0=q0)
    verdict = judge(ctx, problem, result.q)
    held = not verdict["violations"]
    margin_violations = list(verdict["violations"])  # why the margin could not be kept
    if not held:
        # retry without the margin: a feasible pose on the support's edge beats none
        problem = dataclasses.replace(
            problem, contacts=[dataclasses.replace(c, force_min=0.0) for c in remaining]
            + unloaded)
        result = ctx.optimizer.solve(problem, q0=result.q)
        verdict = judge(ctx, problem, result.q)
    return pose_record(ctx, problem, result.q, verdict,
                       {"without": moving, "margin": held,
                        "margin_violations": margin_violations})


def support_in_worker(job: tuple[CandidateDescriptor, list[float], list[str]]
                      ) -> dict[str, Any]:
    """Process-pool entry: one candidate's support pose, with the worker's models."""
    ctx = _evaluate._CONTEXT
    assert ctx is not None, "the pool initializer did not set the models"
    descriptor, q_start, moving = job
    return support_pose(ctx, descriptor, q_start, moving)
