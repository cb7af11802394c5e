"""Pose optimization (the paper's Eq. 1): a statically stable pose for one contact sample.

A sequence of QPs over (dq, f) built with `placo.Problem`. With the contact points held on
their targets, static equilibrium of the floating base is linear in the CoM c and the contact
forces f:  sum f_k = m g e_z  and  sum p_k x f_k = m g c x e_z,  so each QP keeps the
equilibrium rows exact in f and linear in dq through the CoM Jacobian. Planar contacts
constrain the sole frame (at most 6 independent rows, never the 12 rows of pinned corners)
and carry their forces at the corners. Costs (orientation, nominal, hand force, hinge keep-out,
sphere-environment collision) are Gauss-Newton soft terms.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import placo

from contactplan.model.collision_spheres import SphereSet, sphere_jacobians, sphere_positions
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.plan.problem import ContactTarget, PoseProblem

GRAVITY = 9.81
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class PostureSettings:
    """Numerical settings of the sequential QP."""

    max_iterations: int = 60
    step_joint: float = 0.25  # rad per iteration
    step_base: float = 0.08  # m per iteration
    damping: float = 1e-3  # Levenberg-Marquardt weight on ||dq||^2
    tolerance: float = 1e-5  # stop when the step is this small (inf-norm)
    contact_tolerance: float = 1e-3


@dataclass
class PostureResult:
    """The optimized pose and how well it satisfies the contact constraints."""

    q: np.ndarray
    forces: np.ndarray  # (n_force_points, 3) from the last QP (not the torque-optimal ones)
    iterations: int
    converged: bool
    contact_error: float  # worst contact error [m] (planar: worst corner off the plane/target)
    solve_time: float
    qp_failures: int = 0
    history: list[float] = field(default_factory=list)


def _expr(a: np.ndarray, b: np.ndarray) -> placo.Expression:
    e = placo.Expression()
    e.A = np.atleast_2d(a)
    e.b = np.atleast_1d(b)
    return e


class _Blocks:
    """Rows over the stacked QP variables x = [dq (nv), f (3 m)]."""

    def __init__(self, nv: int, m: int) -> None:
        self.nv = nv
        self.n = nv + 3 * m

    def on_dq(self, a: np.ndarray) -> np.ndarray:
        a = np.atleast_2d(a)
        out = np.zeros((a.shape[0], self.n))
        out[:, : self.nv] = a
        return out

    def on_f(self, k: int, a: np.ndarray) -> np.ndarray:
        a = np.atleast_2d(a)
        out = np.zeros((a.shape[0], self.n))
        out[:, self.nv + 3 * k : self.nv + 3 * k + 3] = a
        return out


def contact_errors(robot: RobotModel, contacts: list[ContactTarget]) -> list[float]:
    """Per contact: distance of the point (planar: of every corner) to its target/surface."""
    errors = []
    for c in contacts:
        if c.kind == "point":
            p = robot.position(c.frame)
            if c.position is not None:
                errors.append(float(np.linalg.norm(p - c.position)))
            else:
                errors.append(abs(float(c.surface.normal @ (p - c.surface.origin))))
            continue
        worst = 0.0
        for corner in c.force_frames:
            p = robot.position(corner)
            worst = max(worst, abs(float(c.surface.normal @ (p - c.surface.origin))))
        if c.position is not None:
            anchor = robot.position(c.anchor)
            offset = anchor - c.position
            offset -= c.surface.normal * float(c.surface.normal @ offset)  # in-plane error
            worst = max(worst, float(np.linalg.norm(offset)))
        if c.yaw is not None:
            x = robot.rotation(c.frame)[:, 0]
            side = float(x @ np.cross(c.surface.normal, c.yaw_direction))
            worst = max(worst, abs(side) * 0.1)  # 0.1 m lever: yaw error as a corner shift
        errors.append(worst)
    return errors


class PostureOptimizer:
    """Solves pose problems for one robot in one environment (reusable across problems)."""

    def __init__(self, robot: RobotModel, env: Environment, spheres: SphereSet | None,
                 settings: PostureSettings | None = None) -> None:
        self.robot = robot
        self.env = env
        self.spheres = spheres
        self.settings = settings or PostureSettings()
        self.weight = robot.mass * GRAVITY
        self._scale = 1.0

    # --- one QP --------------------------------------------------------------------------

    def _qp(self, problem: PoseProblem, q: np.ndarray, soft_equalities: bool
            ) -> tuple[np.ndarray, np.ndarray]:
        robot, s = self.robot, self.settings
        robot.update(q)
        contacts = problem.contacts
        force_frames = [(c, f) for c in contacts for f in c.force_frames]
        m = len(force_frames)
        blocks = _Blocks(robot.nv, m)
        qp = placo.Problem()
        qp.regularization = 1e-12  # placo's default (1e-8) on forces in newtons biases poses
        x = qp.add_variable(blocks.n)
        hard = "soft" if soft_equalities else "hard"
        hard_weight = 1e4

        def equality(a: np.ndarray, b: np.ndarray, scale: float = 1.0) -> None:
            constraint = qp.add_constraint(_expr(a, b) == 0)
            if soft_equalities:
                constraint.configure(hard, hard_weight * scale)

        def soft(a: np.ndarray, b: np.ndarray, weight: float) -> None:
            if weight > 0:
                qp.add_constraint(_expr(a, b) == 0).configure("soft", weight)

        # contact constraints
        for c in contacts:
            jac = robot.jacobian(c.frame)
            p = robot.position(c.frame)
            n = c.surface.normal
            if c.position is not None:
                anchor_jac = robot.jacobian(c.anchor)[:3] if c.anchor != c.frame else jac[:3]
                anchor = robot.position(c.anchor)
                if c.kind == "planar":
                    # the sole plane is fixed by the rows below: pin the anchor's (u, v) only,
                    # plus the sole's height, so no row is redundant
                    for axis in (c.surface.u_axis, c.surface.v_axis):
                        equality(blocks.on_dq(axis @ anchor_jac),
                                 np.array([axis @ (anchor - c.position)]))
                    equality(blocks.on_dq(n @ jac[:3]), np.array([n @ (p - c.surface.origin)]))
                else:
                    equality(blocks.on_dq(anchor_jac), anchor - c.position)
            else:
                equality(blocks.on_dq(n @ jac[:3]), np.array([n @ (p - c.surface.origin)]))
                local = p - c.surface.origin
                for axis, half in ((c.surface.u_axis, c.surface.half_extents[0]),
                                   (c.surface.v_axis, c.surface.half_extents[1])):
                    row = blocks.on_dq(axis @ jac[:3])
                    coordinate = float(axis @ local)
                    if abs(coordinate) <= half:  # stay on the surface
                        qp.add_constraint(_expr(row, np.array([coordinate - half])) <= 0)
                        qp.add_constraint(_expr(-row, np.array([-coordinate - half])) <= 0)
                    else:  # off its edge: pull it back on (a hard bound could be out of reach)
                        edge = np.sign(coordinate) * half * 0.9
                        soft(row, np.array([coordinate - edge]), hard_weight)
            if c.kind == "planar":
                rot = robot.rotation(c.frame)
                z_axis, x_axis = rot[:, 2], rot[:, 0]
                dz = -pin.skew(z_axis) @ jac[3:]
                for t in (c.surface.u_axis, c.surface.v_axis):
                    equality(blocks.on_dq(t @ dz), np.array([t @ z_axis]))
                if c.yaw is not None:
                    side = np.cross(n, c.yaw_direction)
                    dx = -pin.skew(x_axis) @ jac[3:]
                    equality(blocks.on_dq(side @ dx), np.array([side @ x_axis]))

        # static equilibrium, linear in (c, f) with the force points where they are now
        com, jcom = robot.com(), robot.com_jacobian()
        w = self.weight
        force_rows = np.zeros((3, blocks.n))
        moment_rows = np.zeros((3, blocks.n))
        for k, (_, frame) in enumerate(force_frames):
            force_rows += blocks.on_f(k, np.eye(3))
            moment_rows += blocks.on_f(k, pin.skew(robot.position(frame)))
        perp = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # c -> c x e_z
        moment_rows -= w * blocks.on_dq(perp @ jcom)
        equality(force_rows / w, -np.array([0.0, 0.0, 1.0]))
        equality(moment_rows / w, -perp @ com)

        # force boxes (the paper's box friction model), per force point
        for k, (c, _) in enumerate(force_frames):
            n, t1, t2 = c.surface.normal, c.surface.u_axis, c.surface.v_axis
            qp.add_constraint(_expr(blocks.on_f(k, -n), np.array([c.force_min])) <= 0)
            qp.add_constraint(_expr(blocks.on_f(k, n), np.array([-c.force_max])) <= 0)
            for t in (t1, t2):
                qp.add_constraint(_expr(blocks.on_f(k, t - c.mu * n), np.zeros(1)) <= 0)
                qp.add_constraint(_expr(blocks.on_f(k, -t - c.mu * n), np.zeros(1)) <= 0)

        # joint limits and step bounds
        joints = blocks.on_dq(np.hstack([np.zeros((robot.nj, 6)), np.eye(robot.nj)]))
        qj = q[7:]
        qp.add_constraint(_expr(joints, qj - robot.q_max) <= 0)
        qp.add_constraint(_expr(-joints, robot.q_min - qj) <= 0)
        step = np.full(robot.nv, s.step_joint * self._scale)
        step[:3] = s.step_base * self._scale
        eye = blocks.on_dq(np.eye(robot.nv))
        qp.add_constraint(_expr(eye, -step) <= 0)
        qp.add_constraint(_expr(-eye, -step) <= 0)

        # costs
        self._costs(problem, q, blocks, soft)
        soft(blocks.on_dq(np.eye(robot.nv)), np.zeros(robot.nv), s.damping)
        reg = np.zeros((3 * m, blocks.n))
        reg[:, robot.nv:] = np.eye(3 * m)
        soft(reg, np.zeros(3 * m), 1e-10)
        qp.solve()
        value = np.asarray(x.value)
        return value[: robot.nv], value[robot.nv:].reshape(m, 3)

    def _costs(self, problem: PoseProblem, q: np.ndarray, blocks: _Blocks, soft) -> None:
        robot, costs = self.robot, problem.costs
        # orientation of named frames towards their nominal orientation
        for frame, weight in costs.orientation.items():
            target = self._nominal_rotation(problem, frame)
            rot = robot.rotation(frame)
            error = pin.log3(rot @ target.T)
            soft(blocks.on_dq(robot.jacobian(frame)[3:]), error, weight)
        # joints towards the nominal pose
        sel = np.hstack([np.zeros((robot.nj, 6)), np.eye(robot.nj)])
        soft(blocks.on_dq(sel), q[7:] - problem.q_nominal[7:], costs.nominal)
        # external force on named contacts (e.g. the hands)
        k = 0
        for c in problem.contacts:
            weight = costs.contact_force.get(c.name, 0.0)
            for _ in c.force_frames:
                if weight > 0:
                    soft(blocks.on_f(k, np.eye(3)), np.zeros(3), weight)
                k += 1
        # hinge keep-out costs r(x) = min(x, 0)^2, Gauss-Newton on the active ones
        for hinge in costs.keep_out:
            axis = AXES[hinge.axis]
            p = robot.position(hinge.point)[axis]
            row = robot.jacobian(hinge.point)[axis]
            if hinge.min is not None and p < hinge.min:
                soft(blocks.on_dq(row), np.array([p - hinge.min]), hinge.weight)
            if hinge.max is not None and p > hinge.max:
                soft(blocks.on_dq(-row), np.array([hinge.max - p]), hinge.weight)
        # collision: hinge on the signed distance of robot spheres to the environment
        if self.spheres is not None and costs.collision_weight > 0:
            distance, grad, rows = self._collisions(problem, costs.collision_margin)
            if len(rows):
                positions = sphere_positions(robot, self.spheres)
                jac = sphere_jacobians(robot, self.spheres, positions, rows)
                a = np.einsum("ni,niv->nv", grad, jac)
                soft(blocks.on_dq(a), distance - costs.collision_margin, costs.collision_weight)

    def _collisions(self, problem: PoseProblem, margin: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Spheres closer than `margin` to a body they are not meant to touch."""
        assert self.spheres is not None
        positions = sphere_positions(self.robot, self.spheres)
        result = self.env.query(positions, self.spheres.radius,
                                exclude_per_point=self._exclusions(problem))
        rows = np.flatnonzero(result.distance < margin)
        return result.distance[rows], result.gradient[rows], rows

    def _exclusions(self, problem: PoseProblem) -> list[set[str]]:
        """Each sphere ignores the bodies its own joint (or a neighbour) is in contact with."""
        assert self.spheres is not None
        model = self.robot.model
        touching: dict[int, set[str]] = {}
        for c in problem.contacts:
            joint = self.robot.parent_joint(c.frame)
            body = c.surface.body
            for j in {joint, int(model.parents[joint])} | {
                i for i in range(model.njoints) if model.parents[i] == joint
            }:
                touching.setdefault(j, set()).add(body)
        return [touching.get(int(j), set()) for j in self.spheres.joint]

    def worst_penetration(self, problem: PoseProblem) -> tuple[float, str | None]:
        """Smallest signed distance [m] of any robot sphere to a body it must not touch."""
        if self.spheres is None:
            return float("inf"), None
        positions = sphere_positions(self.robot, self.spheres)
        result = self.env.query(positions, self.spheres.radius,
                                exclude_per_point=self._exclusions(problem))
        if not len(result.distance):
            return float("inf"), None
        i = int(np.argmin(result.distance))
        return float(result.distance[i]), f"{self.spheres.link[i]}/{result.body[i]}"

    def _nominal_rotation(self, problem: PoseProblem, frame: str) -> np.ndarray:
        cache = problem.__dict__.setdefault("_nominal_rotations", {})
        if frame not in cache:
            keep = self.robot.q.copy()
            self.robot.update(problem.q_nominal)
            cache.update({f: self.robot.rotation(f) for f in problem.costs.orientation})
            self.robot.update(keep)
        return cache[frame]

    # --- the loop --------------------------------------------------------------------------

    def solve(self, problem: PoseProblem, q0: np.ndarray | None = None) -> PostureResult:
        """Iterate QPs from the nominal pose (or q0) until the step vanishes."""
        s = self.settings
        started = time.perf_counter()
        q = (problem.q_nominal if q0 is None else q0).copy()
        q[7:] = np.clip(q[7:], self.robot.q_min, self.robot.q_max)
        forces = np.zeros((sum(len(c.force_frames) for c in problem.contacts), 3))
        failures = 0
        history: list[float] = []
        converged = False
        iterations = 0
        scale = 1.0  # trust-region factor on the step bounds
        stalled = 0
        for _ in range(s.max_iterations):
            iterations += 1
            self._scale = scale
            try:
                dq, forces = self._qp(problem, q, soft_equalities=False)
            except RuntimeError:
                failures += 1
                try:
                    dq, forces = self._qp(problem, q, soft_equalities=True)
                except RuntimeError:
                    break  # no step exists from here: the verdict on this pose says why
            q = self.robot.integrate(q, dq)
            size = float(np.max(np.abs(dq)))
            # hinge costs switch on and off between iterations and can make the steps cycle:
            # when the step stops shrinking, shrink the trust region so the iterates settle
            stalled = stalled + 1 if history and size > 0.7 * history[-1] else 0
            if stalled >= 3:
                scale = max(scale * 0.5, 1e-3)
                stalled = 0
            history.append(size)
            if size < s.tolerance:
                converged = True
                break
        self.robot.update(q)
        error = max(contact_errors(self.robot, problem.contacts), default=0.0)
        return PostureResult(q, forces, iterations, converged, error,
                             time.perf_counter() - started, failures, history)


def pose_cost_terms(optimizer: PostureOptimizer, problem: PoseProblem, q: np.ndarray,
                    forces: np.ndarray) -> dict[str, float]:
    """The pose cost C_p at (q, f), term by term (the sum is the node cost of the graph)."""
    robot, costs = optimizer.robot, problem.costs
    robot.update(q)
    terms: dict[str, float] = {}
    for frame, weight in costs.orientation.items():
        error = pin.log3(robot.rotation(frame) @ optimizer._nominal_rotation(problem, frame).T)
        terms[f"orientation.{frame}"] = weight * float(error @ error)
    deviation = q[7:] - problem.q_nominal[7:]
    terms["nominal"] = costs.nominal * float(deviation @ deviation)
    k = 0
    for c in problem.contacts:
        count = len(c.force_frames)
        weight = costs.contact_force.get(c.name, 0.0)
        if weight > 0:
            terms[f"contact_force.{c.name}"] = weight * float(np.sum(forces[k:k + count] ** 2))
        k += count
    hinge = 0.0
    for h in costs.keep_out:
        value = robot.position(h.point)[AXES[h.axis]]
        if h.min is not None:
            hinge += h.weight * min(value - h.min, 0.0) ** 2
        if h.max is not None:
            hinge += h.weight * min(h.max - value, 0.0) ** 2
    terms["keep_out"] = hinge
    if optimizer.spheres is not None and costs.collision_weight > 0:
        distance, _, _ = optimizer._collisions(problem, costs.collision_margin)
        terms["collision"] = costs.collision_weight * float(
            np.sum((distance - costs.collision_margin) ** 2))
    return terms
