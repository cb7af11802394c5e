"""General-NLP baseline for one pose problem: scipy SLSQP on the same `PoseProblem`.

The sequential QP in `contactplan.plan.posture` exploits the structure of the problem
(equilibrium linear in the forces, Gauss-Newton costs). This baseline does not: it hands the
whole problem to SLSQP as a smooth NLP and so tells how much that structure is worth.

Variables x = [base position (3), base rotation vector (3), joints (nj), forces / (m g) (3 m)]
(forces scaled by the robot weight so that every variable is O(1)). Equalities mirror the
rows of `posture.py`: contact targets on the contact's anchor frame (point: 3 rows; planar:
the anchor's 2 in-plane rows plus the sole's height; without a target: 1 row onto the surface
plus in-rectangle inequalities), sole z axis along the surface normal (2 rows) and the sole
yaw (1 row) for planar contacts, and the 6 base rows of
g(q) = sum_k J_k^T f_k (divided by m g, as `posture.py` scales them). Inequalities: the
force boxes; joint limits are bounds. The objective is the pose cost C_p of
`pose_cost_terms`. Every constraint Jacobian and the objective gradient are analytic
(`check_derivatives` compares them with finite differences); `gradient="fd"` switches the
objective gradient to finite differences of `pose_cost_terms` itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from contactplan.model.collision_spheres import sphere_jacobians, sphere_positions
from contactplan.plan.posture import (
    AXES,
    GRAVITY,
    PostureOptimizer,
    contact_errors,
    joint_limit_intrusion,
)
from contactplan.plan.posture import pose_cost_terms as _pose_cost_terms
from contactplan.plan.problem import PoseProblem

E_Z = np.array([0.0, 0.0, 1.0])


@dataclass
class BaselineResult:
    """Final pose and forces of one SLSQP solve, with SLSQP's own report."""

    q: np.ndarray
    forces: np.ndarray  # (n_force_points, 3) world forces [N]
    iterations: int
    success: bool  # SLSQP's own flag
    message: str
    solve_time: float  # wall time of the whole solve [s]
    cpu_time: float  # process CPU time of the same span [s]
    contact_error: float  # worst contact error [m], by forward kinematics
    base_residual: float  # max |g(q)[:6] - sum J^T f| of these forces [N, N m], the oracle's
    cost: float
    evaluations: int  # objective evaluations (including finite differences)


def independent_base_residual(
    urdf: str | Path, q: np.ndarray, frames: list[str], forces: np.ndarray
) -> float:
    """max |g(q)[:6] - sum_k J_k^T f_k| [N, N m] from a fresh pinocchio model (an oracle).

    Built from the URDF alone, as `tests/test_plan_equilibrium.py` does, so it shares no
    state or code path with either optimizer.
    """
    model = _oracle_model(str(urdf))
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    residual = np.array(pin.computeGeneralizedGravity(model, data, q))
    for frame, f in zip(frames, forces, strict=True):
        jac = pin.getFrameJacobian(model, data, model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)[
            :3
        ]
        residual -= jac.T @ f
    return float(np.max(np.abs(residual[:6])))


_ORACLES: dict[str, pin.Model] = {}


def _oracle_model(urdf: str) -> pin.Model:
    if urdf not in _ORACLES:
        _ORACLES[urdf] = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
    return _ORACLES[urdf]


@dataclass
class _Point:
    """Everything evaluated at one x, shared by objective, constraints and Jacobians."""

    q: np.ndarray
    forces: np.ndarray  # (m, 3) [N]
    to_v: np.ndarray  # (nv, 6 + nj): dv = to_v dx_q (tangent map of q(x))


class SlsqpBaseline:
    """SLSQP on pose problems, with the robot, environment and spheres of an optimizer."""

    def __init__(
        self,
        optimizer: PostureOptimizer,
        ftol: float = 1e-6,
        max_iterations: int = 500,
        gradient: str = "analytic",
    ) -> None:
        if gradient not in ("analytic", "fd"):
            raise ValueError("gradient must be 'analytic' or 'fd'")
        self.optimizer = optimizer
        self.robot = optimizer.robot
        self.ftol = ftol
        self.max_iterations = max_iterations
        self.gradient = gradient
        self.weight = self.robot.mass * GRAVITY
        self._key: bytes | None = None
        self._point: _Point | None = None
        self._memo: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.evaluations = 0

    # --- variables -----------------------------------------------------------------------

    def n_q(self) -> int:
        return 6 + self.robot.nj

    def initial(self, problem: PoseProblem) -> np.ndarray:
        """The nominal pose; each force point carries an equal share of the weight."""
        q = problem.q_nominal
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()
        normals = [c.surface.normal for c in problem.contacts for _ in c.force_frames]
        forces = np.array(normals) / len(normals)
        return np.concatenate([q[:3], pin.log3(rotation), q[7:], forces.ravel()])

    def _at(self, x: np.ndarray) -> _Point:
        """Update the robot at x once; every callback at the same x reuses it."""
        key = x.tobytes()
        if key == self._key and self._point is not None:
            return self._point
        robot, nj = self.robot, self.robot.nj
        rotation = pin.exp3(x[3:6])
        q = np.concatenate([x[:3], pin.Quaternion(rotation).coeffs(), x[6 : 6 + nj]])
        robot.update(q)
        to_v = np.zeros((robot.nv, 6 + nj))
        to_v[:3, :3] = rotation.T  # pinocchio's base linear velocity is in the base frame
        to_v[3:6, 3:6] = pin.Jexp3(x[3:6])  # right Jacobian: local angular velocity
        to_v[6:, 6:] = np.eye(nj)
        forces = x[6 + nj :].reshape(-1, 3) * self.weight
        self._key, self._point = key, _Point(q, forces, to_v)
        self._memo = {}
        return self._point

    def _memoized(
        self, name: str, x: np.ndarray, fun: Callable[[], tuple[np.ndarray, np.ndarray]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """SLSQP asks for a constraint's value and Jacobian separately: compute both once."""
        self._at(x)
        if name not in self._memo:
            self._memo[name] = fun()
        return self._memo[name]

    # --- objective -----------------------------------------------------------------------

    def _cost(self, problem: PoseProblem, x: np.ndarray) -> float:
        point = self._at(x)
        self.evaluations += 1
        terms = _pose_cost_terms(self.optimizer, problem, point.q, point.forces)
        self.robot.update(point.q)
        return float(sum(terms.values()))

    def _cost_gradient(self, problem: PoseProblem, x: np.ndarray) -> np.ndarray:
        if self.gradient == "fd":
            return self._fd(lambda y: np.array([self._cost(problem, y)]), x)[0]
        point = self._at(x)
        robot, costs, opt = self.robot, problem.costs, self.optimizer
        grad_v = np.zeros(robot.nv)
        for frame, weight in costs.orientation.items():
            error_rotation = robot.rotation(frame) @ opt._nominal_rotation(problem, frame).T
            error = pin.log3(error_rotation)
            # world angular velocity w: log3(exp(w) M) = log3(M) + Jlog3(M) M^T w
            grad_v += (
                2
                * weight
                * (error @ pin.Jlog3(error_rotation) @ error_rotation.T @ robot.jacobian(frame)[3:])
            )
        grad_v[6:] += 2 * costs.nominal * (point.q[7:] - problem.q_nominal[7:])
        for hinge in costs.keep_out:
            value = robot.position(hinge.point)[AXES[hinge.axis]]
            row = robot.jacobian(hinge.point)[AXES[hinge.axis]]
            if hinge.min is not None:
                grad_v += 2 * hinge.weight * min(value - hinge.min, 0.0) * row
            if hinge.max is not None:
                grad_v -= 2 * hinge.weight * min(hinge.max - value, 0.0) * row
        if costs.joint_margin_weight > 0:  # d(intrusion)/dq = -1 where it is active
            intrusion = joint_limit_intrusion(robot, point.q, costs.joint_margin)
            grad_v[6:] -= 2 * costs.joint_margin_weight * intrusion
        if opt.spheres is not None and costs.collision_weight > 0:
            # the optimizer's deficits (distance minus the margin, or minus the resting
            # margin for a link resting on its contact's body), as the cost squares them
            deficit, normal, rows = opt._collisions(problem, costs.collision_margin)
            if len(rows):
                positions = sphere_positions(robot, opt.spheres)
                jac = sphere_jacobians(robot, opt.spheres, positions, rows)
                slope = 2 * costs.collision_weight * deficit
                grad_v += np.einsum("n,ni,niv->v", slope, normal, jac)
        grad_f = np.zeros_like(point.forces)
        k = 0
        for c in problem.contacts:
            count = len(c.force_frames)
            weight = costs.contact_force.get(c.name, 0.0)
            grad_f[k : k + count] = 2 * weight * point.forces[k : k + count]
            k += count
        return np.concatenate([grad_v @ point.to_v, grad_f.ravel() * self.weight])

    # --- constraints ---------------------------------------------------------------------

    def _equalities(self, problem: PoseProblem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contact rows (as in posture.py) and the 6 base rows / (m g), with Jacobians."""
        return self._memoized("eq", x, lambda: self._equalities_at(problem, x))

    def _equalities_at(self, problem: PoseProblem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        point = self._at(x)
        robot = self.robot
        values: list[np.ndarray] = []
        rows: list[np.ndarray] = []  # over v
        for c in problem.contacts:
            jac = robot.jacobian(c.frame)
            p = robot.position(c.frame)
            n = c.surface.normal
            if c.position is not None:
                # the target fixes the anchor frame (default: the contact frame itself)
                anchor_jac = robot.jacobian(c.anchor)[:3]
                anchor = robot.position(c.anchor)
                if c.kind == "planar":  # anchor (u, v) and sole height, as posture.py does
                    for axis in (c.surface.u_axis, c.surface.v_axis):
                        values.append(np.array([axis @ (anchor - c.position)]))
                        rows.append((axis @ anchor_jac)[None])
                    values.append(np.array([n @ (p - c.surface.origin)]))
                    rows.append((n @ jac[:3])[None])
                else:
                    values.append(anchor - c.position)
                    rows.append(anchor_jac)
            else:
                values.append(np.array([n @ (p - c.surface.origin)]))
                rows.append((n @ jac[:3])[None])
            if c.kind == "planar":
                rot = robot.rotation(c.frame)
                z_axis, x_axis = rot[:, 2], rot[:, 0]
                dz = -pin.skew(z_axis) @ jac[3:]
                for t in (c.surface.u_axis, c.surface.v_axis):
                    values.append(np.array([t @ z_axis]))
                    rows.append((t @ dz)[None])
                if c.yaw is not None:
                    side = np.cross(n, c.yaw_direction)
                    values.append(np.array([side @ x_axis]))
                    rows.append((side @ (-pin.skew(x_axis) @ jac[3:]))[None])
        contact_value = np.concatenate(values)
        contact_jac = np.hstack(
            [np.vstack(rows) @ point.to_v, np.zeros((len(contact_value), x.size - self.n_q()))]
        )
        base_value, base_jac = self._base_rows(problem, point)
        return (np.concatenate([contact_value, base_value]), np.vstack([contact_jac, base_jac]))

    def _base_rows(self, problem: PoseProblem, point: _Point) -> tuple[np.ndarray, np.ndarray]:
        """r = (g(q)[:6] - sum_k J_k[:, :6]^T f_k) / (m g) and its Jacobian over x.

        Value from pinocchio's g(q). Jacobian from the identity r = R^T W / (m g) with W the
        world wrench about the base origin of the contact forces minus the weight:
        dW/dv is linear in the point and CoM Jacobians, and d(R^T) W = skew(R^T W) w_local.
        """
        robot, w = self.robot, self.weight
        frames = [f for c in problem.contacts for f in c.force_frames]
        value = robot.gravity(point.q)[:6].copy()
        jac_f = np.zeros((6, 3 * len(frames)))
        rotation = robot.data.oMi[1].rotation
        origin = robot.data.oMi[1].translation
        origin_jac = pin.getJointJacobian(robot.model, robot.data, 1, pin.LOCAL_WORLD_ALIGNED)[:3]
        weight_force = w * E_Z
        # W = contact wrench - weight wrench (world, about the base origin); r = -R^T W / (m g)
        wrench = np.concatenate([-weight_force, -pin.skew(robot.com() - origin) @ weight_force])
        d_moment = pin.skew(weight_force) @ (robot.com_jacobian() - origin_jac)
        for k, (frame, f) in enumerate(zip(frames, point.forces, strict=True)):
            jac = robot.jacobian(frame)[:3]
            value -= jac[:, :6].T @ f
            jac_f[:, 3 * k : 3 * k + 3] = -jac[:, :6].T
            wrench += np.concatenate([f, pin.skew(robot.position(frame) - origin) @ f])
            d_moment -= pin.skew(f) @ (jac - origin_jac)
        local = rotation.T @ wrench.reshape(2, 3).T  # columns: force, moment in the base frame
        jac_v = np.zeros((6, robot.nv))  # the summed force does not depend on q
        jac_v[3:] = -rotation.T @ d_moment
        jac_v[:3, 3:6] -= pin.skew(local[:, 0])
        jac_v[3:, 3:6] -= pin.skew(local[:, 1])
        jac_x = np.hstack([jac_v @ point.to_v, jac_f * w])
        return value / w, jac_x / w

    def _inequalities(self, problem: PoseProblem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Force boxes (scaled by m g), then in-rectangle rows of untargeted contacts, >= 0."""
        return self._memoized("ineq", x, lambda: self._inequalities_at(problem, x))

    def _inequalities_at(
        self, problem: PoseProblem, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.force_box(problem)
        values, rows = self._rectangles(problem, x)
        return np.concatenate([a @ x + b, values]), np.vstack([a, rows])

    def force_box(self, problem: PoseProblem) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) with A x + b >= 0: friction pyramids and normal-force bounds per force point.

        Linear in the scaled forces and independent of x, which is why a solver that takes
        linear constraints apart (SNOPT) can be handed them as such.
        """
        w, n_q = self.weight, self.n_q()
        n_x = n_q + 3 * sum(len(c.force_frames) for c in problem.contacts)
        rows: list[np.ndarray] = []
        offsets: list[float] = []
        k = 0
        for c in problem.contacts:
            n, t1, t2 = c.surface.normal, c.surface.u_axis, c.surface.v_axis
            for _ in c.force_frames:
                candidates = [
                    (n, -c.force_min / w),
                    (c.mu * n - t1, 0.0),
                    (c.mu * n + t1, 0.0),
                    (c.mu * n - t2, 0.0),
                    (c.mu * n + t2, 0.0),
                ]
                if np.isfinite(c.force_max):
                    candidates.append((-n, c.force_max / w))
                for a, b in candidates:
                    row = np.zeros(n_x)
                    row[n_q + 3 * k : n_q + 3 * k + 3] = a
                    rows.append(row)
                    offsets.append(b)
                k += 1
        return np.vstack(rows), np.array(offsets)

    def rectangles(self, problem: PoseProblem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """In-rectangle rows (>= 0) of the contacts without a target, with their Jacobian."""
        return self._memoized("rect", x, lambda: self._rectangles(problem, x))

    def _rectangles(self, problem: PoseProblem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        point = self._at(x)
        robot, n_q = self.robot, self.n_q()
        values: list[float] = []
        rows: list[np.ndarray] = []
        for c in problem.contacts:
            if c.position is not None:
                continue
            jac = robot.jacobian(c.frame)[:3]
            local = robot.position(c.frame) - c.surface.origin
            for axis, half in (
                (c.surface.u_axis, c.surface.half_extents[0]),
                (c.surface.v_axis, c.surface.half_extents[1]),
            ):
                for sign in (1.0, -1.0):
                    row = np.zeros(x.size)
                    row[:n_q] = -sign * (axis @ jac) @ point.to_v
                    rows.append(row)
                    values.append(half - sign * float(axis @ local))
        return np.array(values), np.array(rows).reshape(len(values), x.size)

    # --- helpers ---------------------------------------------------------------------------

    def _fd(
        self, fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, step: float = 1e-7
    ) -> np.ndarray:
        """Forward-difference Jacobian of fun at x."""
        f0 = fun(x)
        out = np.zeros((f0.size, x.size))
        for i in range(x.size):
            y = x.copy()
            y[i] += step
            out[:, i] = (fun(y) - f0) / step
        return out

    def check_derivatives(
        self, problem: PoseProblem, x: np.ndarray | None = None
    ) -> dict[str, float]:
        """Worst |analytic - finite difference| of each derivative, scaled by its size."""
        x = self.initial(problem) if x is None else x
        gradient, self.gradient = self.gradient, "analytic"
        out = {}
        try:
            pairs = {
                "objective": (
                    lambda y: np.array([self._cost(problem, y)]),
                    lambda y: self._cost_gradient(problem, y)[None],
                ),
                "equalities": (
                    lambda y: self._equalities(problem, y)[0],
                    lambda y: self._equalities(problem, y)[1],
                ),
                "inequalities": (
                    lambda y: self._inequalities(problem, y)[0],
                    lambda y: self._inequalities(problem, y)[1],
                ),
            }
            for name, (fun, jac) in pairs.items():
                numeric = self._fd(fun, x, 1e-6)
                analytic = jac(x)
                out[name] = float(
                    np.max(np.abs(numeric - analytic)) / max(1.0, float(np.max(np.abs(analytic))))
                )
        finally:
            self.gradient = gradient
        return out

    # --- solve -----------------------------------------------------------------------------

    def solve(self, problem: PoseProblem) -> BaselineResult:
        started, cpu = time.perf_counter(), time.process_time()
        self.evaluations = 0
        robot, n_q = self.robot, self.n_q()
        x0 = self.initial(problem)
        n_forces = x0.size - n_q
        bounds = (
            [(None, None)] * 6
            + list(zip(robot.q_min, robot.q_max, strict=True))
            + [(None, None)] * n_forces
        )
        constraints = [
            {
                "type": "eq",
                "fun": lambda x: self._equalities(problem, x)[0],
                "jac": lambda x: self._equalities(problem, x)[1],
            },
            {
                "type": "ineq",
                "fun": lambda x: self._inequalities(problem, x)[0],
                "jac": lambda x: self._inequalities(problem, x)[1],
            },
        ]
        result = minimize(
            lambda x: self._cost(problem, x),
            x0,
            jac=lambda x: self._cost_gradient(problem, x),
            method="SLSQP",
            bounds=bounds,
            constraints=constraints,
            options={"maxiter": self.max_iterations, "ftol": self.ftol},
        )
        return self.result(
            problem,
            np.asarray(result.x),
            int(result.nit),
            bool(result.success),
            str(result.message),
            (time.perf_counter() - started, time.process_time() - cpu),
        )

    def result(
        self,
        problem: PoseProblem,
        x: np.ndarray,
        iterations: int,
        success: bool,
        message: str,
        elapsed: tuple[float, float],
    ) -> BaselineResult:
        """Everything reported about a final x, checked by forward kinematics and the oracle.

        elapsed: wall and CPU seconds of the solve (this check is not part of it).
        """
        point = self._at(x)
        q, forces = point.q.copy(), point.forces.copy()
        cost = float(sum(_pose_cost_terms(self.optimizer, problem, q, forces).values()))
        self.robot.update(q)
        error = max(contact_errors(self.robot, problem.contacts), default=0.0)
        frames = [f for c in problem.contacts for f in c.force_frames]
        residual = independent_base_residual(self.robot.urdf_path, q, frames, forces)
        return BaselineResult(
            q,
            forces,
            iterations,
            success,
            message,
            elapsed[0],
            elapsed[1],
            error,
            residual,
            cost,
            self.evaluations,
        )
