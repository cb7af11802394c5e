"""Solve and judge one candidate: pose optimization, best force distribution, torque check.

The verdict is computed from the final pose alone: contact errors by forward kinematics,
equilibrium and torques from the force distribution that minimises the worst torque-to-limit
ratio (the optimizer's own forces are arbitrary among many, so they prove nothing), joint
limits, and the worst penetration of the robot's collision spheres into the scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contactplan.model.collision_spheres import robot_spheres
from contactplan.model.environment import Environment
from contactplan.model.exact_collision import Clearance, ExactCollision
from contactplan.model.robot import RobotModel
from contactplan.plan.candidates import CandidateDescriptor
from contactplan.plan.forces import BORDERLINE_SHARE, min_torque_ratio
from contactplan.plan.posture import (
    PostureOptimizer,
    PostureSettings,
    contact_errors,
    pose_cost_terms,
)
from contactplan.plan.problem import PoseProblem, contact_targets, resolve_costs
from contactplan.plan.statics import force_boxes, statics_matrices
from contactplan.spec.project import LoadedTask, load_task

PENETRATION_LIMIT = -0.02  # m: sphere approximations of boxes may graze this much
# m: what the exact primitives may overlap an obstacle: nothing (a body nothing may touch,
# like a roof tube); the spheres, judged above, miss a box's edges by up to 3.3 cm and its
# corners by up to 5.9 cm, so the exact geometry decides
OBSTACLE_PENETRATION_LIMIT = 0.0


@dataclass
class Context:
    """Per-process planning state: the task, the robot model and the optimizer."""

    loaded: LoadedTask
    robot: RobotModel
    env: Environment
    optimizer: PostureOptimizer
    _exact: ExactCollision | None = field(default=None, repr=False)

    @property
    def exact(self) -> ExactCollision:
        """The exact primitive-to-body distances (built on first use)."""
        if self._exact is None:
            self._exact = ExactCollision(self.robot, self.env)
        return self._exact

    def exact_clearance(self, problem: PoseProblem) -> Clearance:
        """Exact clearance of the robot at its last `update`, `problem`'s contacts allowed
        (`ExactCollision.contact_skip`)."""
        return self.exact_clearances(problem)[0]

    def exact_clearances(self, problem: PoseProblem) -> tuple[Clearance, Clearance]:
        """`exact_clearance`, and the same to obstacles only."""
        contacts = [(c.frame, c.kind, c.surface.body) for c in problem.contacts]
        return self.exact.clearances(self.exact.contact_skip(contacts))

    @classmethod
    def from_task(cls, loaded: LoadedTask) -> Context:
        robot = RobotModel(loaded.urdf_path, loaded.robot)
        env = Environment.from_spec(loaded.environment)
        settings = PostureSettings.from_spec(loaded.task.planner)
        optimizer = PostureOptimizer(robot, env, robot_spheres(robot), settings)
        return cls(loaded, robot, env, optimizer)


_CONTEXT: Context | None = None


def init_worker(task_path: str) -> None:
    """Process-pool initializer: load the task and build the models once per worker."""
    global _CONTEXT
    _CONTEXT = Context.from_task(load_task(Path(task_path)))


# where a solve starts: None (the nominal pose) or (candidate id, its solved q)
Start = tuple[str, list[float]] | None


def adopt_context(ctx: Context) -> None:
    """Process-pool initializer for forked workers: use the parent's models as they are.

    With the fork start method the initializer's arguments are inherited, not pickled, so a
    worker starts with the models the parent already built (building them takes longer than
    a hundred candidates' worth of forking).
    """
    global _CONTEXT
    _CONTEXT = ctx


def evaluate_in_worker(job: tuple[CandidateDescriptor, Start]) -> dict[str, Any]:
    assert _CONTEXT is not None, "init_worker was not called"
    return evaluate(_CONTEXT, *job)


def build_problem(ctx: Context, d: CandidateDescriptor, factors: dict[str, float]) -> PoseProblem:
    phase = ctx.loaded.task.phases[d.phase]
    locations = {k: np.asarray(uv) for k, uv in d.locations}
    return PoseProblem(
        phase=phase.name,
        candidate_id=f"{phase.name}/{d.index}",
        contacts=contact_targets(ctx.robot, ctx.env, phase, locations),
        q_nominal=np.asarray(d.q_nominal),
        costs=resolve_costs(ctx.robot, phase.costs, factors),
        sample=[v for _, uv in d.locations for v in uv],
    )


def judge(ctx: Context, problem: PoseProblem, q: np.ndarray) -> dict[str, Any]:
    """Every check of a final pose, from the pose alone."""
    robot = ctx.robot
    tol = ctx.loaded.task.planner
    statics = statics_matrices(robot, q, problem.contacts)
    boxes = force_boxes(problem.contacts)
    solution = min_torque_ratio(statics.base_map, statics.base_gravity, statics.joint_map,
                                statics.joint_gravity, robot.effort, boxes,
                                equilibrium_slack=BORDERLINE_SHARE * tol.equilibrium_tolerance)
    robot.update(q)
    errors = contact_errors(robot, problem.contacts)
    below = np.maximum(robot.q_min - q[7:], 0.0)
    above = np.maximum(q[7:] - robot.q_max, 0.0)
    limit_excess = float(np.max(np.maximum(below, above), initial=0.0))
    penetration, pair = ctx.optimizer.worst_penetration(problem)
    exact, obstacle = ctx.exact_clearances(problem)
    violations = []
    worst_contact = max(errors, default=0.0)
    if worst_contact > tol.contact_tolerance:
        k = int(np.argmax(errors))
        violations.append(f"contact: {problem.contacts[k].name} is {worst_contact * 1e3:.1f} mm "
                          "off its target (out of reach?)")
    if not solution.ok or solution.residual > tol.equilibrium_tolerance:
        violations.append(f"equilibrium: no force distribution within the boxes balances the "
                          f"robot (residual {solution.residual:.2f} N, N m)")
    elif solution.ratio > 1.0:
        j = int(np.argmax(np.abs(solution.torques) / robot.effort))
        violations.append(f"torque: {robot.joint_names[j]} needs {abs(solution.torques[j]):.0f} "
                          f"N m > {robot.effort[j]:.0f} N m (ratio {solution.ratio:.2f})")
    if limit_excess > 1e-6:
        violations.append(f"joint_limits: exceeded by {limit_excess:.4f} rad")
    if penetration < PENETRATION_LIMIT:
        violations.append(f"collision: {pair} penetrates {-penetration * 1e3:.0f} mm")
    elif obstacle.distance < OBSTACLE_PENETRATION_LIMIT:
        violations.append(f"collision: {obstacle.pair} penetrates {-obstacle.distance * 1e3:.0f}"
                          " mm (exact geometry)")
    return {"solution": solution, "statics": statics, "errors": errors,
            "penetration": penetration, "penetration_pair": pair, "exact": exact,
            "obstacle": obstacle, "violations": violations}


def _target(contact, position: np.ndarray) -> np.ndarray:
    """Where a force point should be: its target, or the nearest point of its surface (a
    free point contact's face; a sole corner's plane)."""
    if contact.kind == "point":
        return contact.position if contact.position is not None else \
            contact.surface.closest(position)
    normal = contact.surface.normal
    return position - normal * float(normal @ (position - contact.surface.origin))


def evaluate(ctx: Context, d: CandidateDescriptor, start: Start = None) -> dict[str, Any]:
    """Solve one candidate, re-optimizing with the torque-limit policy when needed.

    From the nominal pose, or with `start` = (candidate id, q) from that candidate's solved
    pose (the planner's warm start)."""
    phase = ctx.loaded.task.phases[d.phase]
    policy = phase.on_torque_limit
    problem = build_problem(ctx, d, {})
    result = ctx.optimizer.solve(problem, None if start is None else np.asarray(start[1]))
    verdict = judge(ctx, problem, result.q)
    attempts = 0
    total_time, iterations = result.solve_time, result.iterations
    while (verdict["solution"].ok and verdict["solution"].ratio > 1.0 and policy.raise_
           and attempts < policy.attempts):
        attempts += 1
        factors = {path: factor ** attempts for path, factor in policy.raise_.items()}
        problem = build_problem(ctx, d, factors)
        result = ctx.optimizer.solve(problem, q0=result.q)
        total_time += result.solve_time
        iterations += result.iterations
        verdict = judge(ctx, problem, result.q)
    solution = verdict["solution"]
    terms = pose_cost_terms(ctx.optimizer, problem, result.q, solution.forces)
    robot = ctx.robot
    robot.update(result.q)
    frames = verdict["statics"].frames
    contacts = []
    k = 0
    for c in problem.contacts:
        for frame in c.force_frames:
            contacts.append({
                "contact": c.name, "frame": frame,
                "surface": c.surface.name,
                "target": _target(c, robot.position(frame)).tolist(),
                "normal": c.surface.normal.tolist(),
                "tangents": [c.surface.u_axis.tolist(), c.surface.v_axis.tolist()],
                "mu": c.mu, "force_min": c.force_min, "force_max": c.force_max,
                "force": solution.forces[k].tolist(),
            })
            k += 1
    assert k == len(frames)
    points = {name: robot.position(robot.frame_of(name)).tolist()
              for name in list(robot.spec.points) + list(robot.spec.feet) +
              list(robot.spec.hands)} if robot.spec else {}
    return {
        "id": problem.candidate_id,
        "q": result.q.tolist(),
        "pose_cost": float(sum(terms.values())),
        "cost_terms": terms,
        "feasible": not verdict["violations"],
        "contacts": contacts,
        "torques": dict(zip(robot.joint_names, map(float, solution.torques), strict=True)),
        "torque_ratio": float(solution.ratio),
        "violations": verdict["violations"],
        "sample": problem.sample,
        "nominal": d.nominal,
        "started_from": None if start is None else start[0],
        "contact_error": float(max(verdict["errors"], default=0.0)),
        "equilibrium_residual": float(solution.residual),
        "penetration": float(verdict["penetration"]),
        "penetration_pair": verdict["penetration_pair"],
        "exact_clearance": verdict["exact"].distance,
        "exact_pair": verdict["exact"].pair,
        "obstacle_clearance": verdict["obstacle"].distance,
        "obstacle_pair": verdict["obstacle"].pair,
        "iterations": iterations,
        "torque_policy_attempts": attempts,
        "solve_time": total_time,
        "points": points,
    }
